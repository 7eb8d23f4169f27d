"""The MPLib peer of ``bench mbm``: its world agrees with ours, it honours the request's
finger opening, and the bench reports it in the item-4 format — where MPLib loads.

MPLib 0.2.1 needs numpy<2, so it usually lives in its own interpreter: these tests use
``$FOLIFARM_MPLIB_PYTHON``, else ``.venv-mplib/bin/python`` at the repository root, else this
interpreter, and skip (saying why) where none of them loads MPLib. The request files come
from ``tests/data/mbm/`` (MotionBenchMaker, Apache License 2.0, ``LICENSE.txt`` there).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from folifarm.bench.mplib_peer import MplibPeer, MplibUnavailableError
from folifarm.cli import main
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.moveit_scene import load_mbm_request, load_moveit_scene
from folifarm.shared.robot import load_panda
from folifarm.shared.tags import SampleTag

DATA = Path(__file__).resolve().parents[1] / "data" / "mbm"
REPO = Path(__file__).resolve().parents[2]


def _candidates() -> list[str]:
    out = [os.environ.get("FOLIFARM_MPLIB_PYTHON", ""), str(REPO / ".venv-mplib/bin/python"),
           sys.executable]
    return [p for p in dict.fromkeys(out) if p and Path(p).exists()]


@pytest.fixture(scope="module")
def mplib_python() -> str:
    reasons = []
    for python in _candidates():
        try:
            MplibPeer(python).close()
            return python
        except MplibUnavailableError as exc:
            reasons.append(str(exc))
    pytest.skip("MPLib does not load in any candidate interpreter (set FOLIFARM_MPLIB_PYTHON "
                "or make .venv-mplib with `pip install mplib`): " + "; ".join(reasons))


def test_world_agrees_with_coal_and_fingers_stay_open(mplib_python):
    scene = load_moveit_scene(DATA / "cage_scene0001.yaml")
    req = load_mbm_request(DATA / "cage_request0001.yaml")
    robot = load_panda(req.finger_opening)
    world = CollisionWorld(robot, scene, ObjectState(), clearance=0.0)
    q = robot.random_configurations(np.random.default_rng(3), 400)
    ours = np.array([world.classify(x) is not SampleTag.VALID for x in q])
    with MplibPeer(mplib_python) as peer:
        info = peer.set_scene(scene, req.finger_opening)
        theirs = peer.collides(q)
    assert info["fingers_set"] == [0.065, 0.065]  # the request's opening, not clipped
    assert info["fingers_if_fix_joint_limits"] == [0.04, 0.04]  # MPLib's default would clip
    assert 0 < ours.sum() < len(q)  # both classes occur, so agreement means something
    assert np.array_equal(ours, theirs)


@pytest.mark.slow
def test_bench_mbm_with_mplib_writes_all_names(tmp_path, mplib_python):
    root = tmp_path / "mbm"
    for scenario, k in (("table_pick", 1), ("table_under_pick", 3)):
        d = root / f"{scenario}_panda"
        d.mkdir(parents=True)
        for kind in ("scene", "request"):
            shutil.copy(DATA / f"{scenario}_{kind}{k:04d}.yaml", d / f"{kind}0001.yaml")
    out = tmp_path / "mbm.json"
    assert main(["bench", "mbm", str(root), "--scenarios", "table_pick", "table_under_pick",
                 "--requests", "1", "--time-limit", "5", "--json", str(out), "--no-progress",
                 "--mplib-python", mplib_python]) == 0
    report = json.loads(out.read_text())
    assert report["mplib"]["available"] and report["mplib"]["fingers"][0]["fingers_set"] == [
        0.065, 0.065]
    names = {"folifarm", "ompl-rrtconnect", "mplib", "mplib-simplified", "mplib-topp"}
    assert set(report["planners"]) == names
    for scenario in ("table_pick", "table_under_pick"):
        assert set(report["by_scenario"][scenario]) == names
    for name in names:
        st = report["planners"][name]
        assert set(st) == {"attempted", "solved", "dense_valid", "median_seconds",
                           "p90_seconds", "median_path_length"}
        assert st["attempted"] == 2 and st["solved"] <= 1  # the refused one is never solved
        assert st["dense_valid"] <= st["solved"]
    assert report["planners"]["mplib"]["solved"] == 1  # table_pick 1 is easy for MPLib
    runs = [r for r in report["runs"] if r["planner"] == "mplib" and r["solved"]]
    assert len(runs) == 1 and runs[0]["path_length"] > 0
    assert report["commit"]


def test_bench_mbm_without_mplib_says_why(tmp_path):
    d = tmp_path / "mbm" / "table_under_pick_panda"
    d.mkdir(parents=True)
    for kind in ("scene", "request"):
        shutil.copy(DATA / f"table_under_pick_{kind}0003.yaml", d / f"{kind}0001.yaml")
    out = tmp_path / "mbm.json"
    assert main(["bench", "mbm", str(tmp_path / "mbm"), "--scenarios", "table_under_pick",
                 "--requests", "1", "--json", str(out), "--no-progress",
                 "--mplib-python", str(tmp_path / "no-such-python")]) == 0
    report = json.loads(out.read_text())
    assert not report["mplib"]["available"]
    assert "no-such-python" in report["mplib"]["reason"]
    assert set(report["planners"]) == {"folifarm", "ompl-rrtconnect"}
