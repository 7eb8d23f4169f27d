"""Real SAPIEN (physics-only, CPU) checks of :mod:`folifarm.workers.sim.scene`.

Frames: the world is the Panda's base frame; the table top is at z = 0; the cup's frame is
the centre of its base. Distances in m, angles in rad.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from folifarm.shared.ik import solve_ik
from folifarm.shared.robot import home_configuration, load_panda
from folifarm.shared.scene import Scene, scene_from_dict
from folifarm.shared.transforms import make_pose
from folifarm.workers.sim.scene import (
    SapienScene,
    SapienSceneOptions,
    build_sapien_scene,
    execute_path,
    place_object,
)

HOME_Q = tuple(home_configuration())
TABLE = {"name": "table", "box": [1.2, 1.6, 0.05], "xyz": [0.4, 0, -0.025]}
# A vertical cylinder (axis = world z): top at z = 0.3 m, centre (0.5, 0.45).
PILLAR = {"name": "pillar", "cylinder": {"radius": 0.05, "length": 0.3},
          "xyz": [0.5, 0.45, 0.15]}
CUP_XY = (0.45, -0.35)


def make_scene(pillar: bool = False) -> Scene:
    obstacles = [TABLE, PILLAR] if pillar else [TABLE]
    return scene_from_dict({"obstacles": obstacles,
                            "supports": [{"name": "top", "top_of": "table"}],
                            "object": {"radius": 0.035, "height": 0.1}})


@pytest.fixture(scope="module")
def sim() -> SapienScene:
    """One physics scene for the module: table, pillar, cup standing on the table."""
    return build_sapien_scene(make_scene(pillar=True), make_pose([*CUP_XY, 0.0]),
                              SapienSceneOptions())


def _static_aabb(entity: object) -> np.ndarray:
    import sapien

    body = entity.find_component_by_type(sapien.physx.PhysxRigidStaticComponent)
    return np.asarray(body.compute_global_aabb_tight(), dtype=float)


def test_tool_pose_matches_pinocchio(sim: SapienScene) -> None:
    panda = load_panda()
    rng = np.random.default_rng(7)
    for q in panda.random_configurations(rng, 5):
        sim.set_arm_qpos(q)
        np.testing.assert_allclose(sim.arm_qpos(), q, atol=1e-6)
        np.testing.assert_allclose(sim.tool_pose(), panda.fk(q), atol=1e-5)
    sim.set_arm_qpos(HOME_Q)


def test_cup_stays_standing_on_table(sim: SapienScene) -> None:
    place_object(sim, make_pose([*CUP_XY, 0.0]))
    sim.set_arm_qpos(HOME_Q)
    sim.step(int(round(1.0 / sim.options.timestep)))  # 1 s
    X = sim.object_pose()
    assert X is not None
    assert abs(X[2, 3]) < 2e-3  # base still on the table top (z = 0)
    np.testing.assert_allclose(X[:2, 3], CUP_XY, atol=2e-3)
    tilt = np.arccos(np.clip(X[2, 2], -1.0, 1.0))
    assert tilt < np.radians(1.0)
    # The arm held its pose against gravity meanwhile.
    assert np.max(np.abs(sim.arm_qpos() - np.asarray(HOME_Q))) < 1e-3


def test_cylinder_obstacle_axis_is_z(sim: SapienScene) -> None:
    import sapien

    lo, hi = _static_aabb(sim.obstacles["pillar"])
    np.testing.assert_allclose(lo, [0.45, 0.40, 0.0], atol=1e-5)
    np.testing.assert_allclose(hi, [0.55, 0.50, 0.3], atol=1e-5)
    lo, hi = _static_aabb(sim.obstacles["table"])
    np.testing.assert_allclose(lo, [-0.2, -0.8, -0.05], atol=1e-5)
    np.testing.assert_allclose(hi, [1.0, 0.8, 0.0], atol=1e-5)

    # A small box dropped on the pillar comes to rest on its top face (z = 0.3 m); were the
    # axis along x it would land on a curved side 0.1 m lower or fall off.
    b = sim.scene.create_actor_builder()
    b.add_box_collision(half_size=[0.015, 0.015, 0.015])
    box = b.build(name="probe")
    box.set_pose(sapien.Pose([0.5, 0.45, 0.4]))
    sim.step(400)
    z = float(box.get_pose().p[2])
    sim.scene.remove_entity(box)
    assert abs(z - 0.315) < 2e-3


def test_execute_path_tracks(sim: SapienScene) -> None:
    q0 = np.asarray(HOME_Q)
    q1 = q0 + np.array([0.4, 0.2, -0.3, 0.3, 0.2, -0.2, 0.5])
    path = np.linspace(q0, q1, 30)  # ~1 rad/s on the fastest joint at 10 steps/waypoint
    err = execute_path(sim, path, steps_per_waypoint=10, settle_steps=50)
    assert err < 5e-3
    np.testing.assert_allclose(sim.arm_qpos(), q1, atol=1e-3)
    sim.set_arm_qpos(q0)


def test_attach_object_follows_tool_and_collides() -> None:
    """A fresh scene (attachment is permanent): the held cup moves with the tool, touches no
    hand link, and the table stops it when the arm is driven to push it 3 cm into the top."""
    import sapien

    sim = build_sapien_scene(make_scene(), None)
    assert sim.cup is None
    panda = load_panda()
    rng = np.random.default_rng(3)
    down = np.diag([1.0, -1.0, -1.0])  # tool z pointing down
    # Cup base 8 cm below the tool origin along tool z, cup axis up.
    X_ToolObject = make_pose([0.0, 0.0, 0.08], down)

    def ik(z_tool: float, seed: np.ndarray) -> np.ndarray:
        sols = solve_ik(panda, make_pose([0.45, 0.1, z_tool], down), rng, q_seed=seed)
        assert sols, "no IK solution"
        return sols[0]

    q_above = ik(0.2, np.asarray(HOME_Q))  # cup base 12 cm above the table
    q_into = ik(0.05, q_above)  # cup base 3 cm below the table top
    sim.set_arm_qpos(q_above)
    sim.attach_object(X_ToolObject)
    np.testing.assert_allclose(sim.object_pose(), panda.fk(q_above) @ X_ToolObject, atol=1e-5)
    shapes = sim._tool_link.get_collision_shapes()
    assert any(isinstance(s, sapien.physx.PhysxCollisionShapeCylinder) for s in shapes)
    sim.step(100)
    np.testing.assert_allclose(sim.arm_qpos(), q_above, atol=5e-3)

    sim.drive_to(q_into, 300)
    sim.step(100)
    X = sim.object_pose()
    assert X is not None
    assert X[2, 3] > -3e-3  # the table held the cup up
    assert sim.tool_pose()[2, 3] > 0.075


def test_mesh_obstacle_bounds(tmp_path: Path) -> None:
    """A mesh obstacle (a 0.2 m cube as OBJ, scaled 0.5 x 1 x 2) lands where its pose says."""
    obj = tmp_path / "cube.obj"
    verts = [(x, y, z) for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)]
    faces = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in verts)
                   + "".join("f " + " ".join(map(str, f)) + "\n" for f in faces))
    scene = scene_from_dict({"obstacles": [{"name": "block", "xyz": [0.6, -0.2, 0.3],
                                            "mesh": {"file": str(obj), "scale": [0.5, 1, 2]}}],
                             "object": {"radius": 0.035, "height": 0.1}})
    sim = build_sapien_scene(scene, None)
    lo, hi = _static_aabb(sim.obstacles["block"])
    np.testing.assert_allclose(lo, [0.55, -0.3, 0.1], atol=1e-5)
    np.testing.assert_allclose(hi, [0.65, -0.1, 0.5], atol=1e-5)
