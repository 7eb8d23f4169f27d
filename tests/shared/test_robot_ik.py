"""Robot model, FK against an independently built Pinocchio model, and IK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from folifarm.shared.collision import CollisionWorld
from folifarm.shared.errors import ConfigurationError
from folifarm.shared.ik import IKOptions, solve_ik
from folifarm.shared.robot import home_configuration, load_panda
from folifarm.shared.scene import scene_from_dict

TABLE = {"obstacles": [{"name": "table", "box": [1.2, 1.6, 0.05], "xyz": [0.4, 0.0, -0.025]}],
         "supports": [{"name": "top", "top_of": "table"}],
         "object": {"radius": 0.035, "height": 0.1}}


def test_reduced_model_shape() -> None:
    robot = load_panda()
    assert robot.dof == 7
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert robot.tool_frame == "panda_hand_tcp"
    assert len(robot.geometry.collisionPairs) > 0
    # SRDF pairs are removed: adjacent links are never a self pair
    names = {(robot.geometry.geometryObjects[p.first].name,
              robot.geometry.geometryObjects[p.second].name)
             for p in robot.geometry.collisionPairs}
    assert ("panda_link1_0", "panda_link2_0") not in names
    assert robot.description.urdf.is_file()


def test_fk_matches_full_model_with_open_fingers() -> None:
    robot = load_panda()
    full = pin.buildModelFromUrdf(str(robot.description.urdf))
    data = full.createData()
    fid = full.getFrameId("panda_hand_tcp")
    rng = np.random.default_rng(3)
    for q in robot.random_configurations(rng, 20):
        q_full = np.concatenate([q, [0.04, 0.04]])
        pin.framesForwardKinematics(full, data, q_full)
        np.testing.assert_allclose(robot.fk(q), data.oMf[fid].homogeneous, atol=1e-10)


def test_check_configuration_rejects_bad_input() -> None:
    robot = load_panda()
    with pytest.raises(ConfigurationError, match="NaN"):
        robot.check_configuration([np.nan] * 7, "start")
    with pytest.raises(ConfigurationError, match="expected 7"):
        robot.check_configuration([0.0] * 6, "start")
    q = home_configuration()
    q[3] = 0.5  # joint 4 upper limit is -0.0698
    with pytest.raises(ConfigurationError, match="panda_joint4"):
        robot.check_configuration(q, "start")
    assert robot.check_configuration(home_configuration()).shape == (7,)


def test_ik_reaches_fk_targets_within_limits() -> None:
    robot = load_panda()
    rng = np.random.default_rng(0)
    targets = robot.random_configurations(np.random.default_rng(1), 15)
    for q_true in targets:
        X = robot.fk(q_true)
        sols = solve_ik(robot, X, rng, max_solutions=2)
        assert sols, "IK found no solution for a reachable pose"
        for q in sols:
            err = pin.log6(pin.SE3(robot.fk(q)).actInv(pin.SE3(X))).vector
            assert np.linalg.norm(err[:3]) < 2e-4 and np.linalg.norm(err[3:]) < 2e-3
            assert robot.within_limits(q)
        if len(sols) == 2:
            assert np.linalg.norm(sols[0] - sols[1]) >= 0.01


def test_ik_is_collision_aware() -> None:
    robot = load_panda()
    world = CollisionWorld(robot, scene_from_dict(TABLE))
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])  # hand pointing down
    X[:3, 3] = (0.5, 0.1, 0.05)
    rng = np.random.default_rng(5)
    sols = solve_ik(robot, X, rng, accept=world.is_free, max_solutions=3,
                    options=IKOptions(restarts=20))
    assert sols
    assert all(world.is_free(q) for q in sols)
    # a target inside the table cannot be accepted
    X[2, 3] = -0.05
    assert solve_ik(robot, X, rng, accept=world.is_free, options=IKOptions(restarts=5)) == []


def test_the_cached_robot_gives_each_thread_its_own_data() -> None:
    import threading

    from folifarm.shared.robot import load_panda

    robot = load_panda()
    assert load_panda() is robot
    seen: list[object] = []
    t = threading.Thread(target=lambda: seen.append(robot.data))
    t.start()
    t.join()
    assert seen[0] is not robot.data and robot.data is robot.data
