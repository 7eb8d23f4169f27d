"""A box object's collision shape in the worker's planning world and in the coordinator's
result verification (issue 24): the same ``coal.Box`` everywhere, and their answers agree
with Coal asked directly (a standalone box at the object's pose vs the robot's links)."""

from __future__ import annotations

from dataclasses import replace

import coal
import numpy as np
import pinocchio as pin
import pytest

from folifarm.coordinator.dispatch.verify import ResultVerifier, VerifyOptions
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import path_length
from folifarm.shared.problem import ManifoldRef, Problem
from folifarm.shared.robot import load_panda
from folifarm.shared.transforms import inverse
from folifarm.workers.job_planner import JobPlanners
from folifarm.workers.world import PlanningWorld

SIZE = (0.05, 0.05, 0.12)  # simple-box's box (m)


@pytest.fixture(scope="module")
def box(built_problems) -> Problem:
    return built_problems("simple-box")


@pytest.fixture(scope="module")
def robot():
    return load_panda()


def _transform(X: np.ndarray) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(X[:3, :3]), np.ascontiguousarray(X[:3, 3]))


def _coal_box_hits(robot, q: np.ndarray, X_WorldObject: np.ndarray, links_of,
                   margin: float = 0.0) -> bool:
    """Coal asked directly: a ``coal.Box`` of :data:`SIZE` whose base centre is at
    ``X_WorldObject`` against every robot link geometry ``links_of`` keeps, closer than
    ``margin`` (m) counting as a hit."""
    data, gdata = robot.model.createData(), pin.GeometryData(robot.geometry)
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.geometry, gdata)
    X_box = X_WorldObject.copy()
    X_box[:3, 3] += X_WorldObject[:3, 2] * SIZE[2] / 2
    shape = coal.Box(*SIZE)
    req = coal.CollisionRequest()
    req.security_margin = margin
    for i, go in enumerate(robot.geometry.geometryObjects):
        if not links_of(robot.geometry_link(i)):
            continue
        res = coal.CollisionResult()
        if coal.collide(go.geometry, _transform(gdata.oMg[i].homogeneous), shape,
                        _transform(X_box), req, res):
            return True
    return False


def _coal_box_hits_table(box: Problem, X_WorldObject: np.ndarray, margin: float) -> bool:
    """Coal asked directly: the box at ``X_WorldObject`` against the table."""
    (table,) = box.scene.obstacles
    X_box = X_WorldObject.copy()
    X_box[:3, 3] += X_WorldObject[:3, 2] * SIZE[2] / 2
    req = coal.CollisionRequest()
    req.security_margin = margin
    return bool(coal.collide(coal.Box(*table.shape.size), _transform(table.X_WorldShape),
                             coal.Box(*SIZE), _transform(X_box), req, coal.CollisionResult()))


def _samples(box: Problem, robot, ref_of, n: int = 6) -> list[tuple[ManifoldRef, np.ndarray]]:
    """Configurations near the box: each intersection's grasp and pre-grasp, perturbed."""
    rng = np.random.default_rng(0)
    out = []
    for it in box.intersections:
        for q0 in (it.q_grasp, it.q_placement):
            for _ in range(n):
                q = np.clip(q0 + rng.normal(0.0, 0.08, 7), robot.lower, robot.upper)
                out.append((ref_of(it), q))
    return out


def _object_shape(world: CollisionWorld) -> coal.Box:
    gm = world.object_model
    (go,) = [g for g in gm.geometryObjects if g.name == "object"]
    return go.geometry


def test_standing_box_in_the_worker_world_agrees_with_coal(box, robot) -> None:
    planners = JobPlanners(robot)
    hits = misses = 0
    worlds: dict = {}
    for ref, q in _samples(box, robot, lambda it: it.placement):
        if ref not in worlds:
            job = MotionJob("j", box.cache_key, ref, box.start.q, box.start.q,
                            np.zeros((0, 7)), np.zeros((0, 7, 7)), 0.0, 1.0, 0)
            world = planners.planner_for(box.cache_key, box, job).world
            g = _object_shape(world.collision)
            assert isinstance(g, coal.Box)
            np.testing.assert_allclose(g.halfSide, np.asarray(SIZE) / 2)
            exact = PlanningWorld(robot, box.scene, box.object_state(ref),
                                  clearance=world.collision.clearance, broadphase=False)
            worlds[ref] = (world, exact)
        world, exact = worlds[ref]
        assert world.two_tier is not None  # the broadphase models the box
        assert world.classify(q) is exact.classify(q)  # two-tier == Coal alone, every tag
        margin = world.collision.clearance  # the planner's 3 mm
        expected = _coal_box_hits(robot, q, box.coparam(ref), lambda link: True, margin)
        assert world.collision.object_in_collision(q) is expected
        hits, misses = hits + expected, misses + (not expected)
    assert hits > 10 and misses > 10, (hits, misses)


def test_held_box_in_the_worker_world_agrees_with_coal(box, robot) -> None:
    """Held at each grasp, the table not ignored (as it is while sliding), so that the
    perturbed configurations push the box into it as well as clear of it."""
    hits = misses = 0
    worlds: dict = {}
    for ref, q in _samples(box, robot, lambda it: it.grasp, n=3):
        if ref not in worlds:
            held = ObjectState.held(inverse(box.coparam(ref)))
            two = PlanningWorld(robot, box.scene, held, clearance=0.003)
            exact = PlanningWorld(robot, box.scene, held, clearance=0.003, broadphase=False)
            assert isinstance(_object_shape(two.collision), coal.Box)
            worlds[ref] = (two, exact)
        two, exact = worlds[ref]
        assert two.collision_tag(q) is exact.collision_tag(q)
        # held: the box moves with the tool, and the hand that holds it is not a partner
        X_WorldObject = robot.fk(q) @ inverse(box.coparam(ref))
        expected = (_coal_box_hits(robot, q, X_WorldObject,
                                   lambda link: link not in load_panda().hand_links, 0.003)
                    or _coal_box_hits_table(box, X_WorldObject, 0.003))
        assert exact.collision.object_in_collision(q) is expected
        hits, misses = hits + expected, misses + (not expected)
    assert hits > 10 and misses > 10, (hits, misses)


def test_verification_sees_the_box(box, robot) -> None:
    ref = box.start.manifold
    its = [it for it in box.intersections if it.placement == ref]
    job = MotionJob("v", box.cache_key, ref, box.start.q, its[0].q_placement,
                    np.zeros((0, 7)), np.zeros((0, 7, 7)), 0.0, 2.0, 0)
    res = JobPlanners(robot).plan(box.cache_key, box, job)
    assert res.solved
    v = ResultVerifier(VerifyOptions(check_all_below=10_000), robot)
    assert v.verify(box.cache_key, box, job, res).ok
    # a waypoint where only the box is hit (Coal asked directly; the arm alone is free)
    no_object = CollisionWorld(robot, box.scene, ObjectState())
    hit = next(q for r, q in _samples(box, robot, lambda it: it.placement)
               if r == ref and no_object.is_free(q)
               and _coal_box_hits(robot, q, box.coparam(ref), lambda link: True))
    path = np.array([job.start, hit, job.goal])
    far = replace(job, step_size=10.0)
    verdict = v.verify(box.cache_key, box, far, replace(res, path=path,
                                                        path_length=path_length(path)))
    assert not verdict.ok and verdict.reason == "waypoint 1 is in collision"
