"""The one job → planner conversion (worker and ``--local``): options, Gaussians, a cached
planner planning exactly as a fresh one, samples streamed through a sink."""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np
import pytest

from folifarm.shared.errors import FolifarmError
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.problem import ManifoldRef
from folifarm.workers.job_planner import JobPlanners, check_manifold, job_gaussians, job_options
from folifarm.workers.planner import PlannerOptions, SampleLog


@pytest.fixture(scope="module")
def simple(built_problems):
    return built_problems("simple")


def _job(problem, seed: int, rho: float = 0.0, k: int = 0) -> MotionJob:
    m = problem.start.manifold
    it = next(i for i in problem.intersections if i.placement == m)
    L = np.tile(np.eye(7) * 0.1, (k, 1, 1))
    return MotionJob("j", "pk", m, problem.start.q, it.q_placement,
                     np.tile(problem.start.q, (k, 1)), L, rho, 2.0, seed)


def test_options_and_gaussians_come_from_the_job(simple) -> None:
    job = replace(_job(simple, 5, rho=0.5, k=2), step_size=0.05)
    base = PlannerOptions(step_size=0.2, resolution=0.02)
    opts = job_options(job, base)
    assert (opts.rho, opts.seed, opts.time_limit, opts.step_size) == (0.5, 5, 2.0, 0.05)
    (m0, c0), _ = job_gaussians(job)
    np.testing.assert_array_equal(m0, simple.start.q)
    np.testing.assert_allclose(c0, np.eye(7) * 0.01)
    assert np.array_equal(c0, c0.T)
    with pytest.raises(FolifarmError, match="not in the problem"):
        check_manifold(simple, ManifoldRef(99, 0))


def test_a_cached_planner_plans_as_a_fresh_one_and_streams_through_the_sink(
        simple, robot) -> None:
    planners = JobPlanners(robot)
    first = planners.plan("pk", simple, _job(simple, 3))
    planners.plan("pk", simple, _job(simple, 4))  # advances the cached generator
    seen: list[int] = []
    sink = SampleLog(7)
    stop = threading.Event()

    def watch() -> None:
        while not stop.is_set():
            seen.append(len(sink))

    t = threading.Thread(target=watch)
    t.start()
    again = planners.plan("pk", simple, _job(simple, 3), sink=sink)
    stop.set()
    t.join()
    fresh = JobPlanners(robot).plan("pk", simple, _job(simple, 3))
    for r in (again, fresh):
        np.testing.assert_array_equal(r.samples, first.samples)
        np.testing.assert_array_equal(r.path, first.path)
    assert len(sink) == again.n_samples and seen == sorted(seen)
    np.testing.assert_array_equal(sink.arrays()[0], again.samples)


def test_reset_refuses_to_change_the_planning_world(simple, robot) -> None:
    planner = JobPlanners(robot).planner_for("pk", simple, _job(simple, 0))
    with pytest.raises(ValueError, match="clearance"):
        planner.reset(PlannerOptions(clearance=0.05))


def test_planners_use_the_problems_finger_opening(simple) -> None:
    """A problem with another ``finger_opening`` is planned with that model, not the
    process's default one."""
    from folifarm.shared.robot import load_panda
    from folifarm.shared.robot_presets import panda as panda_preset

    planners = JobPlanners(load_panda())
    assert planners.robot_for(simple) is planners.robot
    wide = replace(simple, robot=panda_preset(0.05))
    planner = planners.planner_for("wide", wide, _job(wide, 1))
    assert planner.robot.finger_gap == pytest.approx(0.10)
