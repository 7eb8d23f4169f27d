"""Two-tier collision checking: enclosing spheres and answers identical to Coal's."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from folifarm.coordinator.construction import resolve_problem_file
from folifarm.coordinator.construction.spec import load_spec
from folifarm.shared.broadphase import SphereBroadphase, TwoTierChecker
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.robot import load_panda
from folifarm.shared.sphere_model import (
    SphereSet,
    box_spheres,
    cylinder_spheres,
    geometry_spheres,
    mesh_arrays,
    subdivide,
)
from folifarm.shared.tags import SampleTag


def _triangle_points(V, T, rng, per_triangle: int = 12):
    """Vertices, edge midpoints and random barycentric points of every triangle."""
    P = V[T]  # [m, 3, 3]
    w = rng.dirichlet(np.ones(3), size=(len(T), per_triangle))
    inner = np.einsum("mkv,mvd->mkd", w, P).reshape(-1, 3)
    mids = ((P + np.roll(P, 1, axis=1)) / 2).reshape(-1, 3)
    return np.vstack([P.reshape(-1, 3), mids, inner])


def test_every_triangle_of_every_link_mesh_lies_in_its_spheres():
    robot = load_panda()
    rng = np.random.default_rng(0)
    meshes = 0
    for go in robot.geometry.geometryObjects:
        spheres = geometry_spheres(go)  # parent joint frame
        X = go.placement.homogeneous
        g = go.geometry
        if isinstance(g, coal.Box):
            h = np.asarray(g.halfSide)
            corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * h
            pts = np.vstack([corners, rng.uniform(-h, h, size=(500, 3))])
        else:
            V, T = mesh_arrays(g)
            pts = _triangle_points(V, T, rng)
            meshes += 1
        pts = pts @ X[:3, :3].T + X[:3, 3]
        inside = spheres.contains(pts)
        assert inside.all(), f"{go.name}: {np.count_nonzero(~inside)} points outside its spheres"
    assert meshes == 9


def test_spheres_are_not_trivially_large():
    robot = load_panda()
    for go in robot.geometry.geometryObjects[:9]:
        s = geometry_spheres(go)
        assert len(s.radii) > 4
        assert s.radii.max() < 0.06, go.name


def test_cup_and_box_spheres_enclose():
    rng = np.random.default_rng(1)
    r, length = 0.04, 0.12
    s = cylinder_spheres(r, length)
    ang = rng.uniform(0, 2 * np.pi, 2000)
    rad = r * np.sqrt(rng.uniform(0, 1, 2000))
    pts = np.column_stack([rad * np.cos(ang), rad * np.sin(ang),
                           rng.uniform(-length / 2, length / 2, 2000)])
    rim = np.column_stack([r * np.cos(ang), r * np.sin(ang),
                           np.where(ang < np.pi, length / 2, -length / 2)])
    assert s.contains(np.vstack([pts, rim])).all()
    h = np.array([0.1, 0.01, 0.02])
    b = box_spheres(h)
    assert len(b.radii) > 1
    assert b.contains(rng.uniform(-h, h, size=(2000, 3))).all()
    assert not SphereSet(np.zeros((1, 3)), np.ones(1)).contains(np.array([[2.0, 0, 0]])).any()


def test_subdivision_keeps_the_surface():
    V = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.05, 0]], float)
    T = np.array([[0, 1, 2]])
    V2, T2 = subdivide(V, T, 0.01)
    P = V2[T2]
    assert np.linalg.norm(P - np.roll(P, 1, axis=1), axis=2).max() <= 0.01

    def area(P):
        return 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1).sum()

    assert area(P) == pytest.approx(area(V[T]))


def _worlds():
    """Collision worlds of the shipped problems: free arm, cup held (support ignored), cup
    standing with and without hand contact, at zero and the planners' clearance."""
    robot = load_panda()
    out = []
    for name in ("simple", "simple-obstacles", "crossing", "sequential"):
        scene = load_spec(resolve_problem_file(name)).scene  # the scene only: no construction
        table = tuple(o.name for o in scene.obstacles if o.name == "table")
        X_Tool = np.eye(4)
        X_Tool[2, 3] = -0.02
        X_Stand = np.eye(4)
        X_Stand[:3, 3] = (0.5, 0.1, 0.0)
        states = (ObjectState(), ObjectState.held(X_Tool, table),
                  ObjectState.standing(X_Stand), ObjectState.standing(X_Stand, True))
        for st in states:
            for clearance in (0.0, 0.003):
                out.append((name, st, clearance, CollisionWorld(robot, scene, st, clearance)))
    return out


@pytest.mark.slow  # 600 configurations x 32 worlds, each checked by Coal too
def test_two_tier_equals_coal_on_random_configurations():
    robot = load_panda()
    rng = np.random.default_rng(7)
    reached = []
    for name, st, clearance, world in _worlds():
        # uniform draws plus configurations near the reference collision boundary
        Q = robot.random_configurations(rng, 400)
        Q = np.vstack([Q, np.clip(Q[:200] * 0.3 + rng.normal(0, 0.3, (200, 7)),
                                  robot.lower, robot.upper)])
        checker = TwoTierChecker(world)
        got = checker.tags(Q)
        want = np.array([int(world.classify(q)) for q in Q])
        bad = np.flatnonzero(got != want)
        assert bad.size == 0, (name, st.mode, clearance, Q[bad[:3]])
        assert all(checker.tag(q) == SampleTag(w) for q, w in zip(Q[:50], want[:50],
                                                                     strict=True))
        assert checker.all_free(Q[want == 0])
        if (want != 0).any():
            assert not checker.all_free(Q[want != 0][:1])
        assert {int(t) for t in want} >= {0}
        reached.append(checker.coal_configurations / checker.checks)
    # the broadphase clears most configurations (otherwise it is no broadphase)
    assert np.median(reached) < 0.5


def test_broadphase_finds_every_colliding_pair():
    """Each pair Coal reports as colliding is one the spheres flagged (the per-pair form of
    the enclosure argument)."""
    robot = load_panda()
    rng = np.random.default_rng(3)
    name, st, clearance, world = _worlds()[5]  # simple, cup standing, 3 mm
    bp = SphereBroadphase(world)
    Q = robot.random_configurations(rng, 300)
    U = bp.uncertain(Q)
    models = ((world.env_model, world.env_data), (world.self_model, world.self_data),
              (world.object_model, world.object_data))
    import pinocchio as pin

    col = {(int(s), int(k)): c for c, (s, k) in enumerate(zip(bp.pair_slot, bp.pair_index,
                                                              strict=True))}
    hits = 0
    for q, row in zip(Q, U, strict=True):
        pin.forwardKinematics(robot.model, world.data, q)
        for slot, (gm, gd) in enumerate(models):
            pin.updateGeometryPlacements(robot.model, world.data, gm, gd)
            pin.computeCollisions(gm, gd, False)
            for k in range(len(gm.collisionPairs)):
                if gd.collisionResults[k].isCollision():
                    hits += 1
                    assert row[col[(slot, k)]] == 1
    assert hits > 0
