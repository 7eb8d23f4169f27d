"""``folifarm validate``: seeded plans execute under physics; corrupted ones fail by name.

Plans come from ``folifarm solve --local`` (seeded) on the shipped problems; corruptions edit
the plan's joint paths (rad) and keep the file format.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from folifarm.cli import main
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.plan_file import plan_from_dict
from folifarm.shared.robot import load_panda
from folifarm.workers.sim.execute import Check, execute_plan

# every test here solves a problem (--local) and runs the plan under physics (seconds each)
pytestmark = pytest.mark.slow

PASSING = ("simple", "sequential", "crossing")


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory, built_problems):
    """``solved(name)`` → (plan file, plan dict) of a seeded solve, cached for the module."""
    out: dict[str, tuple[Path, dict]] = {}

    def get(name: str) -> tuple[Path, dict]:
        if name not in out:
            built_problems(name)
            path = tmp_path_factory.mktemp("plans") / f"{name}.json"
            rc = main(["solve", name, "--local", "--seed", "1", "--max-loops", "40",
                       "--json", "--out", str(path)])
            assert rc == 0, f"{name} did not solve"
            out[name] = (path, json.loads(path.read_text()))
        return out[name]

    return get


def _validate_json(path: Path, capsys) -> tuple[int, dict]:
    capsys.readouterr()
    rc = main(["validate", str(path), "--json"])
    return rc, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.timeout(900)  # on a clean clone the first to build sequential and crossing
@pytest.mark.parametrize("name", PASSING)
def test_seeded_plans_execute(name: str, solved, capsys) -> None:
    path, _ = solved(name)
    rc, report = _validate_json(path, capsys)
    assert rc == 0, report["failures"]
    assert report["executed"] is True
    assert report["max_tracking_error_rad"] < 0.05
    assert report["max_object_tilt_deg"] < 0.1 * 180 / np.pi + 2.0
    assert report["object_final_position_error_m"] <= 0.02
    assert report["unexpected_contacts"] == []
    assert report["trajectory_seconds"] > 0 and report["sim_seconds"] >= report[
        "trajectory_seconds"]
    assert report["wall_seconds"] > 0


def _failed(report, check: Check) -> list:
    return [f for f in report.failures if f.check is check]


def test_waypoint_in_obstacle_fails_on_contacts(solved, built_problems,
                                                push_into_table) -> None:
    _, raw = solved("simple")
    problem = built_problems("simple")
    bad = copy.deepcopy(raw)
    i, k = push_into_table(bad["tasks"])
    task = bad["tasks"][i]
    world = CollisionWorld(load_panda(), problem.scene,
                           ObjectState.standing(np.asarray(task["X_WorldObject"])))
    assert not world.is_free(np.asarray(task["path"])[k])
    report = execute_plan(problem, plan_from_dict(bad))
    assert not report.executed
    hits = _failed(report, Check.CONTACTS)
    assert hits and hits[0].task == i
    assert any(e.obstacle == "table" and e.task == i for e in report.unexpected_contacts)


def test_tilted_cup_fails_on_tilt(solved, built_problems) -> None:
    _, raw = solved("simple")
    bad = copy.deepcopy(raw)
    i = next(i for i, t in enumerate(bad["tasks"]) if t["kind"] == "grasp")
    path = np.asarray(bad["tasks"][i]["path"])
    # Roll the wrist (joint 7: about the tool's approach axis, horizontal in side grasps)
    # by up to 30 deg mid-task, back to the plan at both ends.
    bump = np.sin(np.linspace(0.0, np.pi, len(path)))
    path[:, 6] += np.radians(30.0) * bump
    bad["tasks"][i]["path"] = path.tolist()
    report = execute_plan(built_problems("simple"), plan_from_dict(bad))
    assert not report.executed
    tilt = _failed(report, Check.TILT)
    assert tilt and tilt[0].task == i
    assert report.max_object_tilt_deg > 20.0


def test_jump_between_tasks_fails_on_tracking(solved, built_problems) -> None:
    _, raw = solved("simple")
    bad = copy.deepcopy(raw)
    last = len(bad["tasks"]) - 1
    path = np.asarray(bad["tasks"][last]["path"])
    path[:, 0] += 0.3  # the last task starts 0.3 rad (base joint) from where the one before ends
    bad["tasks"][last]["path"] = path.tolist()
    report = execute_plan(built_problems("simple"), plan_from_dict(bad))
    assert not report.executed
    track = _failed(report, Check.TRACKING)
    assert track and track[0].task == last
    assert abs(track[0].time - report.task_start_seconds[last]) < 0.1
    assert report.max_tracking_error_rad > 0.2


def test_validate_cli_exit_codes(solved, tmp_path: Path, capsys) -> None:
    path, raw = solved("simple")
    assert main(["validate", str(path)]) == 0
    assert "executes under physics" in capsys.readouterr().out
    bad = copy.deepcopy(raw)
    bad["tasks"][-1]["path"] = (np.asarray(bad["tasks"][-1]["path"]) + [0.3, 0, 0, 0, 0, 0, 0]
                                ).tolist()
    bad_path = tmp_path / "bad.json"
    bad_path.write_text(json.dumps(bad))
    rc, report = _validate_json(bad_path, capsys)
    assert rc == 1 and report["executed"] is False
    assert "max_tracking_error_rad" in {f["check"] for f in report["failures"]}
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({**raw, "tasks": [{"kind": "grasp", "path": [[0, 1]]}]}))
    assert main(["validate", str(broken)]) == 2
    assert "tasks[0]" in capsys.readouterr().err
    assert main(["validate", str(tmp_path / "missing.json")]) == 2
