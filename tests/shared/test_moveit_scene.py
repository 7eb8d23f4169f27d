"""MoveIt planning scenes, MotionBenchMaker requests, finger opening, two-tier on MBM.

``tests/data/mbm/`` holds six files of MotionBenchMaker's Panda set (KavrakiLab/vamp,
Apache License 2.0, ``LICENSE.txt`` there): cage scene/request 1, table_pick scene/request 1
(used by the MPLib peer's tests) and table_under_pick scene/request 3.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from folifarm.shared.broadphase import TwoTierChecker
from folifarm.shared.collision import CollisionWorld
from folifarm.shared.errors import ConfigurationError, SceneError
from folifarm.shared.moveit_scene import (
    check_request,
    load_mbm_request,
    load_moveit_scene,
    pose_from_moveit,
    scene_from_moveit,
)
from folifarm.shared.robot import load_panda
from folifarm.shared.tags import SampleTag

DATA = Path(__file__).resolve().parents[1] / "data" / "mbm"


def test_quaternions_are_x_y_z_w():
    X = pose_from_moveit({"position": [1, 2, 3], "orientation": [0, 0, np.sin(0.5),
                                                                 np.cos(0.5)]}, "p")
    assert np.allclose(X[:3, 3], [1, 2, 3])
    assert np.allclose(X[:3, :3] @ [1, 0, 0], [np.cos(1.0), np.sin(1.0), 0])
    with pytest.raises(SceneError, match="unit quaternion"):
        pose_from_moveit({"orientation": [0, 0, 0, 0]}, "p")


def test_primitives_meshes_and_object_pose(tmp_path, monkeypatch):
    monkeypatch.setenv("FOLIFARM_CACHE_DIR", str(tmp_path))
    raw = {"world": {"collision_objects": [
        {"id": "can", "pose": {"position": [0, 0, 1]},
         "primitives": [{"type": "cylinder", "dimensions": [0.2, 0.05]},
                        {"type": "sphere", "dimensions": [0.1]}],
         "primitive_poses": [{"position": [1, 0, 0]}, {"position": [0, 1, 0]}]},
        {"id": "m", "meshes": [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                "triangles": [{"vertex_indices": [0, 1, 2]}]}],
         "mesh_poses": [{"position": [0, 0, 0]}]}]}}
    scene = scene_from_moveit(raw)
    kinds = [(o.name, o.shape.kind) for o in scene.obstacles]
    assert kinds == [("can/primitives0", "cylinder"), ("can/primitives1", "sphere"),
                     ("m/meshes0", "mesh")]
    cyl = scene.obstacles[0]
    assert cyl.shape.length == 0.2 and cyl.shape.radius == 0.05  # [height, radius]
    assert np.allclose(cyl.X_WorldShape[:3, 3], [1, 0, 1])  # object pose composed
    assert Path(scene.obstacles[2].shape.mesh).is_file()
    CollisionWorld(load_panda(), scene)  # Coal loads every shape
    with pytest.raises(SceneError, match="cone"):
        scene_from_moveit({"world": {"collision_objects": [
            {"id": "x", "primitives": [{"type": "cone", "dimensions": [1, 1]}],
             "primitive_poses": [{}]}]}})
    with pytest.raises(SceneError, match="poses"):
        scene_from_moveit({"world": {"collision_objects": [
            {"id": "x", "primitives": [{"type": "box", "dimensions": [1, 1, 1]}]}]}})


def test_mbm_fingers_at_0065_make_the_cage_goal_valid():
    scene = load_moveit_scene(DATA / "cage_scene0001.yaml")
    req = load_mbm_request(DATA / "cage_request0001.yaml")
    assert req.finger_opening == pytest.approx(0.065)
    assert len(scene.obstacles) == 8
    wide, narrow = load_panda(req.finger_opening), load_panda()
    assert wide.finger_gap == pytest.approx(0.13) and narrow.finger_gap == pytest.approx(0.08)
    assert np.allclose(wide.lower, narrow.lower) and np.allclose(wide.upper, narrow.upper)
    check_request(wide, req)
    assert CollisionWorld(wide, scene).classify(req.q_goal) is SampleTag.VALID
    assert CollisionWorld(narrow, scene).classify(req.q_goal) is not SampleTag.VALID
    with pytest.raises(ConfigurationError, match="finger opening"):
        load_panda(-0.01)


def test_out_of_limit_request_is_refused_with_the_joint_named():
    req = load_mbm_request(DATA / "table_under_pick_request0003.yaml")
    with pytest.raises(ConfigurationError,
                       match=r"goal outside .*panda_joint4 = -0\.0428 > upper limit -0\.0698"):
        check_request(load_panda(req.finger_opening), req)


def test_bad_request_files_name_the_problem(tmp_path):
    bad = tmp_path / "request.yaml"
    bad.write_text("start_state: {joint_state: {name: [a], position: [0]}}\n"
                   "goal_constraints: [{joint_constraints: []}]\n")
    with pytest.raises(ConfigurationError, match="arm joints missing"):
        load_mbm_request(bad)
    with pytest.raises(ConfigurationError, match="cannot read"):
        load_mbm_request(tmp_path / "none.yaml")


@pytest.mark.parametrize("name", ["cage_scene0001.yaml", "table_under_pick_scene0003.yaml"])
def test_two_tier_equals_coal_on_an_mbm_scene(name):
    robot = load_panda(0.065)
    scene = load_moveit_scene(DATA / name)
    rng = np.random.default_rng(11)
    for clearance in (0.0, 0.003):
        world = CollisionWorld(robot, scene, clearance=clearance)
        Q = robot.random_configurations(rng, 1500)
        got = TwoTierChecker(world).tags(Q)
        want = np.array([int(world.classify(q)) for q in Q])
        assert (got == want).all(), Q[got != want][:3]
        assert 0 < (want != 0).sum() < len(Q)


def test_two_tier_equals_coal_with_a_mesh_obstacle(tmp_path, monkeypatch):
    """A mesh obstacle goes through its bounding box (conservative), answers unchanged."""
    monkeypatch.setenv("FOLIFARM_CACHE_DIR", str(tmp_path))
    c = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    V = (c - 0.5) * [0.3, 0.2, 0.4]
    V[7] *= 0.3  # one corner pulled in: not a box
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    raw = {"world": {"collision_objects": [{
        "id": "rock", "meshes": [{"vertices": V.tolist(),
                                  "triangles": [{"vertex_indices": list(f)} for f in faces]}],
        "mesh_poses": [{"position": [0.45, 0.1, 0.35], "orientation": [0, 0, 0.38, 0.925]}]}]}}
    scene = scene_from_moveit(raw)
    robot = load_panda()
    world = CollisionWorld(robot, scene, clearance=0.003)
    Q = robot.random_configurations(np.random.default_rng(5), 1500)
    checker = TwoTierChecker(world)
    got = checker.tags(Q)
    want = np.array([int(world.classify(q)) for q in Q])
    assert (got == want).all()
    assert checker.coal_configurations < len(Q)
