"""The broadphase's hull tier (issue 27): a link the spheres cannot clear of a box is
cleared only when its convex-hull vertices all lie beyond one face of the box by more than
the margin. Sound (every pair Coal finds in collision stays uncertain) and useful (most of
the link–table pairs near the table that the spheres leave to Coal are cleared)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from folifarm.coordinator.construction import resolve_problem_file
from folifarm.coordinator.construction.spec import load_spec
from folifarm.shared.broadphase import SphereBroadphase, TwoTierChecker
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.robot import load_panda
from folifarm.shared.sphere_kernel import _box_separated, pack, uncertain_pairs_packed


def test_box_separation_along_each_face_normal():
    rng = np.random.default_rng(0)
    cube = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    dims = np.array([0.3, 0.2, 0.1])
    for _ in range(20):
        A = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        o_R = A * np.sign(np.linalg.det(A))  # a rotation
        o_t = rng.normal(size=3)
        for k in range(3):
            for sign in (-1.0, 1.0):
                gap = 0.01
                centre = np.zeros(3)
                centre[k] = sign * (dims[k] + gap + 0.05)  # cube of half-side 0.05
                local = cube * 0.05 + centre
                R, t = o_R, o_t  # the points' joint frame is the box frame here
                assert _box_separated(R, t, local, 0, 8, o_R, o_t, dims, gap - 1e-6)
                assert not _box_separated(R, t, local, 0, 8, o_R, o_t, dims, gap + 1e-6)
    inside = cube * 0.05
    assert not _box_separated(np.eye(3), np.zeros(3), inside, 0, 8, np.eye(3), np.zeros(3),
                              dims, 0.0)


def _near_table_world():
    robot = load_panda()
    scene = load_spec(resolve_problem_file("simple")).scene
    X_Tool = np.eye(4)
    X_Tool[2, 3] = -0.02
    world = CollisionWorld(robot, scene, ObjectState.held(X_Tool, ("table",)), 0.003)
    return robot, world


def test_hull_tier_is_sound_and_clears_most_link_table_pairs():
    robot, world = _near_table_world()
    bp = SphereBroadphase(world)
    spheres_only = pack(*bp.kin, bp.s_joint, bp.s_local, bp.s_radius, *bp.g, *bp.o, *bp.go,
                        *bp.gg)
    rng = np.random.default_rng(11)
    Q = robot.random_configurations(rng, 6000)
    U_s = uncertain_pairs_packed(np.ascontiguousarray(Q), *spheres_only, bp.margin)
    U_h = bp.uncertain(Q)
    assert (U_h <= U_s).all()  # the tier only clears what the spheres could not
    models = ((world.env_model, world.env_data), (world.self_model, world.self_data),
              (world.object_model, world.object_data))
    table = [c for c in range(len(bp.pair_slot)) if bp.pair_slot[c] == 0
             and "env/table" in {world.env_model.geometryObjects[p].name for p in (
                 world.env_model.collisionPairs[int(bp.pair_index[c])].first,
                 world.env_model.collisionPairs[int(bp.pair_index[c])].second)}]
    rows = np.flatnonzero(U_s[:, table].any(axis=1))
    assert len(rows) > 50
    hits = 0
    free_pairs = cleared = 0  # link-table pairs the spheres left to Coal that Coal clears
    for i in rows.tolist():
        pin.forwardKinematics(robot.model, world.data, Q[i])
        for slot, (gm, gd) in enumerate(models):
            if gm is None:
                continue
            pin.updateGeometryPlacements(robot.model, world.data, gm, gd)
            pin.computeCollisions(gm, gd, False)
            for c in np.flatnonzero(bp.pair_slot == slot).tolist():
                if gd.collisionResults[int(bp.pair_index[c])].isCollision():
                    hits += 1
                    assert U_h[i, c] == 1, (i, c)
                elif c in table and U_s[i, c]:
                    free_pairs += 1
                    cleared += int(U_h[i, c] == 0)
    assert hits > 0
    assert free_pairs > 20 and cleared > 0.5 * free_pairs, (cleared, free_pairs)


def test_two_tier_tags_equal_coal_near_the_table():
    robot, world = _near_table_world()
    checker = TwoTierChecker(world)
    rng = np.random.default_rng(12)
    Q = robot.random_configurations(rng, 3000)
    near = Q[checker.broadphase.uncertain(Q).any(axis=1)][:400]
    got = checker.tags(near)
    want = np.array([int(world.classify(q)) for q in near])
    np.testing.assert_array_equal(got, want)
