"""What ``folifarm solve`` tells a script and a person when things go wrong (issue 15):
JSON errors on stdout under ``--json`` (item 3), the whole-solve limit flag and the per-task
one in ``--help`` (item 5), ``--plot`` on a failed solve (item 8), ``total_seconds`` next to
``wall_seconds`` (item 9), the fixed joints in the plan (item 10), the seed's help (item 11).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from folifarm.cli import main


def _last_json(out: str) -> dict:
    lines = out.strip().splitlines()
    assert lines, "nothing on stdout"
    return json.loads(lines[-1])


@pytest.mark.parametrize("argv, code, words", [
    (["solve", "nowhere", "--local", "--json"], "bad_input", "unknown problem 'nowhere'"),
    (["solve", "simple", "--local", "--json", "--max-loops", "0"], "bad_input", "--max-loops"),
    (["solve", "simple", "--local", "--json", "--solve-time-limit", "-1"], "bad_input",
     "--solve-time-limit must be positive"),
    (["problems", "show", "nowhere", "--json"], "bad_input", "unknown problem"),
])
def test_json_error_on_stdout(argv: list[str], code: str, words: str, capsys) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = _last_json(captured.out)
    assert err == {"success": False, "status": "error", "error": code,
                   "message": err["message"]}
    assert words in err["message"]
    assert words in captured.err  # the human line stays on stderr


def test_json_usage_error_on_stdout(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["solve", "simple", "--json", "--planner", "astar"])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    err = _last_json(captured.out)
    assert err["error"] == "usage" and "invalid choice: 'astar'" in err["message"]
    assert "invalid choice" in captured.err
    with pytest.raises(SystemExit):  # without --json: stdout stays empty
        main(["solve", "simple", "--planner", "astar"])
    assert capsys.readouterr().out == ""


def test_failed_solve_reports_reason_plot_and_times(tmp_path: Path, capsys,
                                                    built_problems) -> None:
    built_problems("simple")
    out, png = tmp_path / "plan.json", tmp_path / "failed.png"
    rc = main(["solve", "simple", "--local", "--json", "--solve-time-limit", "1e-9",
               "--out", str(out), "--plot", str(png)])
    captured = capsys.readouterr()
    assert rc == 1
    s = _last_json(captured.out)
    assert s["success"] is False and s["status"] == "time_limit" and s["loops"] == 0
    assert "whole-solve time limit" in s["message"]
    # total_seconds includes the process start, imports and the problem load
    assert s["total_seconds"] > s["wall_seconds"] + 0.05
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert f"not solved, so {png} shows the scene" in captured.err
    plan = json.loads(out.read_text())
    assert plan["message"] == s["message"] and plan["tasks"] == []
    assert plan["fixed_joints"] == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    assert plan["problem_seed"] == 0  # what validate/view rebuild the problem with


def test_solve_help_explains_limits_and_seed(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--solve-time-limit SECONDS" in text and "wall-clock limit of the whole" in text
    assert "--time-limit SECONDS, --task-time-limit SECONDS" in text
    assert "EACH motion task" in text
    assert "byte-identical plans" in text


def test_task_time_limit_alias(capsys, built_problems) -> None:
    built_problems("simple")
    assert main(["solve", "simple", "--local", "--json", "--task-time-limit", "0",
                 "--max-loops", "1"]) == 2
    assert "--time-limit must be positive" in _last_json(capsys.readouterr().out)["message"]


def test_problems_show_lists_placements(capsys, built_problems) -> None:
    built_problems("simple")
    assert main(["problems", "show", "simple", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    fols = {f["name"]: f for f in out["foliations"]}
    start = fols["start_placement"]
    assert start["support"] == "table_top" and start["support_height"] == 0.0
    assert start["placements"] == [{"index": 0, "xyz": [0.5, -0.23, 0.005], "yaw_rad": 0.0}]
    assert fols["goal_placement"]["placements"][0]["xyz"][:2] == [0.5, 0.23]
    assert fols["slide"]["constraint"]["tilt_tolerance_rad"] == 0.1
    assert out["support_heights"] == {"table_top": 0.0}
    assert out["fixed_joints"] == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
