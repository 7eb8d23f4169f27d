"""Bad problem files are refused with one clear line naming the field, exit code 2."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from folifarm.cli import main
from folifarm.coordinator.construction.builder import resolve_problem_file

BASE = yaml.safe_load(resolve_problem_file("simple").read_text())


def _write(tmp_path: Path, raw: dict) -> Path:
    p = tmp_path / "problem.yaml"
    p.write_text(yaml.safe_dump(raw))
    return p


def _mutate(fn):
    raw = copy.deepcopy(BASE)
    fn(raw)
    return raw


CASES = {
    "unknown kind": (lambda r: r["foliations"][1].update(kind="teleport"), "foliations[1].kind"),
    "missing foliation": (lambda r: r["intersect"].append(["start_placement", "nope"]),
                          "intersect[2][1]"),
    "start outside joint limits": (
        lambda r: r["start"].update(q=[0.0, -0.785, 0.0, 0.5, 0.0, 1.571, 0.785]), "start.q[3]"),
    "start in collision": (
        lambda r: r["start"].update(q=[0.0, 1.7, 0.0, -0.5, 0.0, 1.0, 0.0]), "start.q"),
    "NaN": (lambda r: r["scene"]["obstacles"][0].update(xyz=[0.4, float("nan"), 0.0]),
            "scene.obstacles[0].xyz[1]"),
    "support that does not exist": (
        lambda r: r["foliations"][0].update(support="shelf"), "foliations[0].support"),
    "slide on a support that does not exist": (
        lambda r: r["foliations"][1]["constraint"].update(slide_on="floor"),
        "foliations[1].constraint.slide_on"),
    "heading bound not a number": (
        lambda r: r["foliations"][1]["constraint"].update(yaw_tolerance="tight"),
        "foliations[1].constraint.yaw_tolerance: expected a number"),
    "heading bound too wide": (
        lambda r: r["foliations"][1]["constraint"].update(yaw_tolerance=2.0),
        "foliations[1].constraint.yaw_tolerance"),
    "unknown key": (lambda r: r.update(colour="red"), "problem.colour"),
    "finger opening too wide": (
        lambda r: r.update(robot={"name": "panda", "finger_opening": 0.2}),
        "robot.finger_opening: 0.2 is outside [0.0, 0.1]"),
    "finger opening NaN": (
        lambda r: r.update(robot={"name": "panda", "finger_opening": float("nan")}),
        "robot.finger_opening: is NaN or inf"),
    "finger opening not a number": (
        lambda r: r.update(robot={"name": "panda", "finger_opening": "wide"}),
        "robot.finger_opening: expected a number"),
    "unknown robot key": (lambda r: r.update(robot={"name": "panda", "gripper": 1}),
                          "robot.gripper"),
    "unknown robot in a robot map": (lambda r: r.update(robot={"name": "kuka"}), "robot.name"),
    "goal foliation missing": (lambda r: r["goal"].update(foliation="elsewhere"),
                               "goal.foliation"),
    # the cup's centre 1 mm inside the table's edge (y = 0.8): it would overhang by 34 mm
    "explicit placement overhanging its support": (
        lambda r: r["foliations"][0].update(poses=[{"xy": [0.5, 0.799]}]),
        "foliations[0].poses[0].xy"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_problem_file(case: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    fn, field = CASES[case]
    path = _write(tmp_path, _mutate(fn))
    rc = main(["problems", "show", str(path), "--json"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1, err
    assert field in err[0], err[0]


def test_not_yaml_and_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    p = tmp_path / "broken.yaml"
    p.write_text("name: [unclosed\n")
    assert main(["problems", "show", str(p)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    assert main(["problems", "show", str(tmp_path / "absent.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["problems", "show", "no-such-problem"]) == 2
    assert "unknown problem" in capsys.readouterr().err


def test_overhang_is_measured(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    raw = _mutate(lambda r: r["foliations"][0].update(poses=[{"xy": [0.5, 0.799]}]))
    assert main(["problems", "show", str(_write(tmp_path, raw))]) == 2
    err = capsys.readouterr().err
    assert "overhangs support 'table_top' by 34.0 mm" in err, err
    # exactly one radius inside the edge is accepted (the grid's margin)
    raw = _mutate(lambda r: r["foliations"][0].update(poses=[{"xy": [0.5, -0.765]}]))
    from folifarm.coordinator.construction.placements import placements
    from folifarm.coordinator.construction.spec import spec_from_dict

    spec = spec_from_dict(raw)
    X = placements(spec.scene, spec.foliations[0].placements, "foliations[0]")
    assert X.shape == (1, 4, 4) and abs(X[0, 1, 3] + 0.765) < 1e-12


@pytest.mark.parametrize("suffix, text, where", [
    (".yaml", "name: simple\nscene:\n  obstacles: [{name: t, box: [1, 1, 1]\n"
     "robot: panda\n", "line 4, column 1: while parsing a flow mapping"),
    (".yaml", "name: simple\n  robot: panda\n", "line 2, column 8"),
    (".json", '{"name": "simple",\n "robot": }\n', "line 2, column 11"),
])
def test_syntax_error_has_line_and_column(suffix: str, text: str, where: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture) -> None:
    p = tmp_path / f"broken{suffix}"
    p.write_text(text)
    assert main(["problems", "show", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and where in err[0], err


def test_cli_error_has_no_traceback(tmp_path: Path) -> None:
    path = _write(tmp_path, _mutate(CASES["unknown kind"][0]))
    proc = subprocess.run([sys.executable, "-m", "folifarm.cli", "problems", "show", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "folifarm: error: foliations[1].kind: unknown kind 'teleport' (known: placement, grasp)"]


def test_user_problem_file_builds(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A user's own file in the same format works wherever a problem name does."""
    raw = copy.deepcopy(BASE)
    raw["name"] = "my-slide"
    raw["foliations"][1]["grasps"]["count"] = 12
    raw["foliations"][0]["poses"] = [{"xy": [0.45, -0.2]}]
    path = _write(tmp_path, raw)
    assert main(["problems", "show", str(path), "--json", "--workers", "1"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["name"] == "my-slide"
    assert out["foliations"][1]["n_coparams_generated"] == 12
    assert out["n_intersections"] > 0


def test_problems_list_and_show_json(capsys: pytest.CaptureFixture, built_problems,
                                    tmp_path: Path) -> None:
    built_problems("simple")
    assert main(["problems", "list"]) == 0
    assert capsys.readouterr().out.split() == ["crossing", "crossing-small", "sequential",
                                               "sequential-small", "simple",
                                               "simple-box", "simple-mesh",
                                               "simple-obstacles", "simple-ur5"]
    png = tmp_path / "scene.png"
    assert main(["problems", "show", "simple", "--json", "--plot", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10_000
    out = json.loads(capsys.readouterr().out)
    assert out["robot"] == "panda" and out["dof"] == 7 and out["cached"] is True
    assert {f["name"] for f in out["foliations"]} == {"start_placement", "slide",
                                                      "goal_placement"}
    assert set(out["start"]) == {"manifold", "q"} and len(out["goal"]["q"]) == 7
    assert out["n_intersections"] == sum(out["intersections_by_pair"].values())
    assert "build_seconds" in out
