"""A mesh object's collision shape in the worker's planning world and in the coordinator's
result verification (issue 24): its convex hull as one solid ``coal.Convex`` everywhere,
the two-tier answers (the hull's enclosing spheres in front of Coal) equal Coal's alone, and
both agree with Coal asked directly (a standalone ``coal.Convex`` of the hull at the
object's pose against the robot's links and the table)."""

from __future__ import annotations

from dataclasses import replace

import coal
import numpy as np
import pinocchio as pin
import pytest

from folifarm.coordinator.dispatch.verify import ResultVerifier, VerifyOptions
from folifarm.shared.collision import CollisionWorld, ObjectState, convex_geometry
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import path_length
from folifarm.shared.problem import ManifoldRef, Problem
from folifarm.shared.robot import load_robot
from folifarm.shared.transforms import inverse
from folifarm.workers.job_planner import JobPlanners
from folifarm.workers.world import PlanningWorld


@pytest.fixture(scope="module")
def mesh(built_problems) -> Problem:
    return built_problems("simple-mesh")


@pytest.fixture(scope="module")
def robot(mesh):
    return load_robot(mesh.robot)


def _transform(X: np.ndarray) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(X[:3, :3]), np.ascontiguousarray(X[:3, 3]))


def _hull(problem: Problem) -> coal.Convex:
    """The hull, built here from the geometry's own hull arrays (object frame)."""
    g = problem.scene.object.geometry
    return convex_geometry(g.hull_vertices, g.hull_faces)


def _coal_hits(problem: Problem, robot, q: np.ndarray, X_WorldObject: np.ndarray, links_of,
               margin: float = 0.0, table: bool = False) -> bool:
    """Coal asked directly: the hull with its object frame at ``X_WorldObject`` against the
    robot link geometries ``links_of`` keeps (and the table), closer than ``margin`` (m)
    counting as a hit."""
    hull, X = _hull(problem), _transform(X_WorldObject)
    req = coal.CollisionRequest()
    req.security_margin = margin
    if table:
        (tab,) = problem.scene.obstacles
        if coal.collide(coal.Box(*tab.shape.size), _transform(tab.X_WorldShape), hull, X, req,
                        coal.CollisionResult()):
            return True
    data, gdata = robot.model.createData(), pin.GeometryData(robot.geometry)
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.geometry, gdata)
    for i, go in enumerate(robot.geometry.geometryObjects):
        if links_of(robot.geometry_link(i)) and coal.collide(
                go.geometry, _transform(gdata.oMg[i].homogeneous), hull, X, req,
                coal.CollisionResult()):
            return True
    return False


def _samples(problem: Problem, robot, ref_of, n: int = 6
             ) -> list[tuple[ManifoldRef, np.ndarray]]:
    """Configurations near the bottle: each intersection's grasp and pre-grasp, perturbed."""
    rng = np.random.default_rng(0)
    out = []
    for it in problem.intersections:
        for q0 in (it.q_grasp, it.q_placement):
            for _ in range(n):
                q = np.clip(q0 + rng.normal(0.0, 0.08, robot.dof), robot.lower, robot.upper)
                out.append((ref_of(it), q))
    return out


def _object_geometry(world: CollisionWorld):
    (go,) = [g for g in world.object_model.geometryObjects if g.name == "object"]
    return go.geometry


def test_standing_mesh_in_the_worker_world_agrees_with_coal(mesh, robot) -> None:
    planners = JobPlanners(robot)
    hits = misses = 0
    worlds: dict = {}
    for ref, q in _samples(mesh, robot, lambda it: it.placement):
        if ref not in worlds:
            job = MotionJob("j", mesh.cache_key, ref, mesh.start.q, mesh.start.q,
                            np.zeros((0, robot.dof)), np.zeros((0, robot.dof, robot.dof)),
                            0.0, 1.0, 0)
            world = planners.planner_for(mesh.cache_key, mesh, job).world
            g = _object_geometry(world.collision)
            assert isinstance(g, coal.Convex) and g.num_points == 144
            exact = PlanningWorld(robot, mesh.scene, mesh.object_state(ref),
                                  clearance=world.collision.clearance, broadphase=False)
            worlds[ref] = (world, exact)
        world, exact = worlds[ref]
        assert world.two_tier is not None  # the broadphase models the hull
        assert world.classify(q) is exact.classify(q)  # two-tier == Coal alone, every tag
        margin = world.collision.clearance  # the planner's 3 mm
        expected = _coal_hits(mesh, robot, q, mesh.coparam(ref), lambda link: True, margin)
        assert world.collision.object_in_collision(q) is expected
        hits, misses = hits + expected, misses + (not expected)
    assert hits > 10 and misses > 10, (hits, misses)


def test_held_mesh_in_the_worker_world_agrees_with_coal(mesh, robot) -> None:
    """Held at each grasp, the table not ignored (as it is while sliding), so that the
    perturbed configurations push the bottle into it as well as clear of it."""
    hits = misses = 0
    worlds: dict = {}
    hand = set(robot.hand_links)
    for ref, q in _samples(mesh, robot, lambda it: it.grasp, n=3):
        if ref not in worlds:
            held = ObjectState.held(inverse(mesh.coparam(ref)))
            two = PlanningWorld(robot, mesh.scene, held, clearance=0.003)
            exact = PlanningWorld(robot, mesh.scene, held, clearance=0.003, broadphase=False)
            assert isinstance(_object_geometry(two.collision), coal.Convex)
            worlds[ref] = (two, exact)
        two, exact = worlds[ref]
        assert two.collision_tag(q) is exact.collision_tag(q)
        # held: the bottle moves with the tool, and the hand that holds it is not a partner
        X_WorldObject = robot.fk(q) @ inverse(mesh.coparam(ref))
        expected = _coal_hits(mesh, robot, q, X_WorldObject, lambda link: link not in hand,
                              0.003, table=True)
        assert exact.collision.object_in_collision(q) is expected
        hits, misses = hits + expected, misses + (not expected)
    assert hits > 10 and misses > 10, (hits, misses)


def test_verification_sees_the_mesh(mesh, robot) -> None:
    ref = mesh.start.manifold
    its = [it for it in mesh.intersections if it.placement == ref]
    job = MotionJob("v", mesh.cache_key, ref, mesh.start.q, its[0].q_placement,
                    np.zeros((0, robot.dof)), np.zeros((0, robot.dof, robot.dof)), 0.0, 2.0, 0)
    res = JobPlanners(robot).plan(mesh.cache_key, mesh, job)
    assert res.solved
    v = ResultVerifier(VerifyOptions(check_all_below=10_000), robot)
    assert v.verify(mesh.cache_key, mesh, job, res).ok
    # a waypoint where only the bottle is hit (Coal asked directly; the arm alone is free)
    no_object = CollisionWorld(robot, mesh.scene, ObjectState())
    hit = next(q for r, q in _samples(mesh, robot, lambda it: it.placement)
               if r == ref and no_object.is_free(q)
               and _coal_hits(mesh, robot, q, mesh.coparam(ref), lambda link: True))
    path = np.array([job.start, hit, job.goal])
    far = replace(job, step_size=10.0)
    verdict = v.verify(mesh.cache_key, mesh, far, replace(res, path=path,
                                                          path_length=path_length(path)))
    assert not verdict.ok and verdict.reason == "waypoint 1 is in collision"
