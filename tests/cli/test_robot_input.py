"""Bad robot input in a problem file (issue 24, item 6): one line naming the field, exit
code 2, nothing half-built in the cache, for ``folifarm problems show`` and ``solve``."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from folifarm.cli import main
from folifarm.coordinator.construction.builder import resolve_problem_file
from tests.shared.test_robot_description import xarm_description


def _problem(tmp_path: Path, robot) -> Path:
    raw = yaml.safe_load(resolve_problem_file("simple").read_text())
    raw["name"] = "mine"
    raw["robot"] = robot
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


CASES = {
    "unknown preset": ({"preset": "kuka"}, "robot.preset"),
    "description file missing": ({"file": "arm.yaml"}, "robot.file"),
    "tool frame": ("XARM", "robot.tool_frame", {"tool_frame": "tcp"}),
    "arm joint": ("XARM", "robot.arm_joints[6]",
                  {"arm_joints": [f"joint{i}" for i in range(1, 7)] + ["jointX"]}),
    "gripper link": ("XARM", "robot.gripper.links[0]",
                     {"gripper": {"links": ["finger"], "opening_m": 0.08}}),
    "home outside the limits": ("XARM", "robot.home[3]",
                                {"home": [0.0, -0.3, 0.0, -3.0, 0.0, 1.2, 0.0]}),
    "gripper too narrow for the cup": ("XARM", "scene.object.radius",
                                       {"gripper": {"parallel_jaw": {
                                           "mount_frame": "link_eef", "palm": [0.04, 0.11, 0.03],
                                           "finger": [0.02, 0.01, 0.05], "max_opening_m": 0.085,
                                           "opening_m": 0.05}}}),
    "urdf not found": ("XARM", "robot.urdf", {"urdf": "nowhere/arm.urdf"}),
}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("command", ["problems", "solve"])
def test_bad_robot_input(case: str, command: str, tmp_path: Path, capsys,
                         monkeypatch) -> None:
    spec = CASES[case]
    if spec[0] == "XARM":
        xarm_description(tmp_path, **spec[2])
        robot, field = {"file": "xarm7.yaml"}, spec[1]
    else:
        robot, field = spec
    path = _problem(tmp_path, robot)
    cache = tmp_path / "cache"
    monkeypatch.setenv("FOLIFARM_CACHE_DIR", str(cache))
    argv = (["problems", "show", str(path)] if command == "problems"
            else ["solve", str(path), "--local", "--planner", "mtg"])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{field}:" in err[0], err
    assert not cache.exists() or not any(p.suffix == ".msgpack" for p in cache.rglob("*"))


def test_robots_list_and_show(tmp_path: Path, capsys) -> None:
    import json

    assert main(["robots", "list", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert (rows["panda"]["dof"], rows["ur5"]["dof"]) == (7, 6)
    assert rows["panda"]["roadmap"] is not None  # shipped
    assert rows["ur5"]["gripper"] == "parallel_jaw"
    xarm_description(tmp_path)
    path = _problem(tmp_path, {"file": "xarm7.yaml"})
    assert main(["robots", "show", str(path), "--json"]) == 0  # a problem file's robot
    shown = json.loads(capsys.readouterr().out)
    assert shown["name"] == "xarm7" and shown["dof"] == 7 and len(shown["digest"]) == 16
    assert main(["robots", "show", str(tmp_path / "xarm7.yaml")]) == 0
    assert "xarm7 (description), digest " + shown["digest"] in capsys.readouterr().out
    assert main(["robots", "show", str(tmp_path / "nope.yaml")]) == 2
    assert "robot.file: file" in capsys.readouterr().err
