"""Real SAPIEN (physics-only, CPU) scenes of robots other than the default Panda (issue 24).

The UR5 preset: a 6-joint arm whose URDF ends at the ``tool0`` flange, with a parametric
parallel jaw (three boxes) on it and an offset tool frame between the pads, which SAPIEN
has no link for. The Panda with its fingers locked at another opening: locked joints are
held where the planning model locks them. Frames: world = the robot's base; m, rad.
"""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.shared.ik import solve_ik
from folifarm.shared.robot import load_robot
from folifarm.shared.robot_presets import panda, ur5
from folifarm.shared.scene import scene_from_dict
from folifarm.shared.transforms import make_pose
from folifarm.workers.sim.scene import build_sapien_scene, execute_path
from folifarm.workers.sim.shapes import pose_matrix

TABLE = {"name": "table", "box": [1.2, 1.6, 0.05], "xyz": [0.4, 0, -0.025]}


def _scene():
    return scene_from_dict({"obstacles": [TABLE], "supports": [{"name": "top",
                                                                "top_of": "table"}],
                            "object": {"radius": 0.035, "height": 0.1}})


@pytest.fixture(scope="module")
def ur5_sim():
    return build_sapien_scene(_scene(), None, robot=ur5())


def test_ur5_joints_and_offset_tool_frame_match_pinocchio(ur5_sim) -> None:
    robot = load_robot(ur5())
    assert ur5_sim.dof == 6 and ur5_sim.robot_model is robot
    assert [j.get_name() for j in ur5_sim._arm_joints] == list(ur5().arm_joints)
    # the tool frame is an offset of tool0 (no URDF link): computed from tool0's pose
    assert robot.tool_frame != "tool0" and ur5_sim._tool_link.get_name() == "tool0"
    rng = np.random.default_rng(5)
    for q in robot.random_configurations(rng, 5):
        ur5_sim.set_arm_qpos(q)
        np.testing.assert_allclose(ur5_sim.arm_qpos(), q, atol=1e-6)
        np.testing.assert_allclose(ur5_sim.tool_pose(), robot.fk(q), atol=1e-5)
    ur5_sim.set_arm_qpos(robot.home)


def test_ur5_jaw_boxes_sit_where_the_planning_model_has_them(ur5_sim) -> None:
    import pinocchio as pin
    import sapien

    robot = load_robot(ur5())
    jaw = ur5().gripper.jaw
    q = robot.home + np.array([0.3, -0.2, 0.4, 0.1, -0.5, 0.7])
    ur5_sim.set_arm_qpos(q)
    data = robot.model.createData()
    gdata = pin.GeometryData(robot.geometry)
    pin.updateGeometryPlacements(robot.model, data, robot.geometry, gdata, q)
    planned = [(np.round(2 * np.asarray(go.geometry.halfSide), 6), gdata.oMg[k].homogeneous)
               for k, go in enumerate(robot.geometry.geometryObjects)
               if robot.model.frames[go.parentFrame].name in ur5().gripper.links]
    tool0 = ur5_sim._tool_link
    boxes = [s for s in tool0.get_collision_shapes()
             if isinstance(s, sapien.physx.PhysxCollisionShapeBox)]
    assert len(boxes) == 3 == len(planned)
    X_link = pose_matrix(tool0.get_entity_pose())
    for b in boxes:  # each box: one of the planning model's, same size, same pose
        size = np.round(2 * np.asarray(b.get_half_size(), float), 6)
        X = X_link @ pose_matrix(b.get_local_pose())
        match = [Xp for sp, Xp in planned if np.allclose(sp, size)
                 and np.allclose(Xp[:3, 3], X[:3, 3], atol=1e-5)]
        assert len(match) == 1, f"box {size} at {X[:3, 3]} is not the planning model's"
        np.testing.assert_allclose(X, match[0], atol=1e-5)
    # the fingers' centres lie on either side of the tool frame along its y (closing) axis
    tool = robot.fk(q)
    offs = sorted(float((Xp[:3, 3] - tool[:3, 3]) @ tool[:3, 1]) for sp, Xp in planned
                  if np.allclose(sp, jaw.finger))
    half = 0.5 * (jaw.opening_m + jaw.finger[1])
    np.testing.assert_allclose(offs, [-half, half], atol=1e-5)
    ur5_sim.set_arm_qpos(robot.home)


def test_ur5_holds_and_tracks_with_six_drives(ur5_sim) -> None:
    robot = load_robot(ur5())
    q0 = robot.home
    q1 = q0 + np.array([0.4, 0.2, -0.3, 0.3, 0.2, -0.5])
    ur5_sim.set_arm_qpos(q0)
    ur5_sim.step(250)
    assert np.max(np.abs(ur5_sim.arm_qpos() - q0)) < 1e-3  # gravity compensated
    err = execute_path(ur5_sim, np.linspace(q0, q1, 30), steps_per_waypoint=10,
                       settle_steps=50)
    assert err < 0.02
    np.testing.assert_allclose(ur5_sim.arm_qpos(), q1, atol=2e-3)
    with pytest.raises(ValueError, match=r"\[n, 6\]"):
        execute_path(ur5_sim, np.zeros((3, 7)))
    ur5_sim.set_arm_qpos(q0)


def test_ur5_held_cup_is_the_held_shape_and_the_table_stops_it() -> None:
    """The held cup hangs from tool0 at the offset tool frame and pushes on the table."""
    robot = load_robot(ur5())
    sim = build_sapien_scene(_scene(), None, robot=robot)
    rng = np.random.default_rng(3)
    down = np.diag([1.0, -1.0, -1.0])
    X_ToolObject = make_pose([0.0, 0.0, 0.08], down)

    def ik(z_tool: float, seed: np.ndarray) -> np.ndarray:
        sols = solve_ik(robot, make_pose([0.45, 0.1, z_tool], down), rng, q_seed=seed)
        assert sols, "no IK solution"
        return sols[0]

    q_above = ik(0.2, robot.home)
    q_into = ik(0.05, q_above)
    sim.set_arm_qpos(q_above)
    sim.attach_object(X_ToolObject)
    np.testing.assert_allclose(sim.object_pose(), robot.fk(q_above) @ X_ToolObject, atol=1e-5)
    sim.step(100)
    np.testing.assert_allclose(sim.arm_qpos(), q_above, atol=5e-3)
    sim.drive_to(q_into, 300)
    sim.step(100)
    assert sim.object_pose()[2, 3] > -3e-3  # the table held the cup up
    against = [c for c in sim.scene.get_contacts()
               if {c.bodies[0].entity.name, c.bodies[1].entity.name} == {"tool0", "table"}]
    assert any(s is sim.held_shape for c in against for s in c.shapes)


@pytest.mark.parametrize("opening", [0.02, 0.035])
def test_locked_fingers_are_held_at_the_description_opening(opening: float) -> None:
    d = panda(opening)
    sim = build_sapien_scene(_scene(), None, robot=d)
    sim.step(200)
    qpos = np.asarray(sim.robot.get_qpos(), float)
    locked = dict(load_robot(d).fixed_joints)
    assert len(locked) == 2 and len(sim._locked_joints) == 2
    for j, i in zip(sim._locked_joints, sim._locked_index, strict=True):
        assert abs(qpos[i] - locked[j.get_name()]) < 1e-4
        assert locked[j.get_name()] == opening
