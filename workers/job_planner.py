"""From a :class:`~folifarm.shared.motion_job.MotionJob` to a planning call: the one
conversion used by the farm worker and by ``folifarm solve --local``.

A job's planner options are the caller's base :class:`PlannerOptions` with the job's
``rho``, ``time_limit``, ``seed`` and ``step_size``; its distribution list is its means with the
covariances ``L Lᵀ`` of its Cholesky factors, symmetrised exactly. :class:`JobPlanners`
keeps one :class:`MotionPlanner` per (problem, manifold), so a planning world is built once
and reused (reset to each job's options and seed: a cached planner plans a job exactly as
a fresh one would).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import FolifarmError
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult
from folifarm.shared.problem import ManifoldRef, Problem
from folifarm.shared.robot import Robot, load_robot
from folifarm.workers.planner import Cancel, MotionPlanner, PlannerOptions
from folifarm.workers.sample_log import SampleLog


def job_options(job: MotionJob, base: PlannerOptions) -> PlannerOptions:
    """``base`` with the job's ``rho``, ``time_limit``, ``seed`` and ``step_size`` (the
    coordinator refuses a path with a longer step)."""
    return replace(base, rho=job.rho, time_limit=job.time_limit, seed=job.seed,
                   step_size=job.step_size)


def job_gaussians(job: MotionJob) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """The job's distribution list: (mean ``[dof]``, covariance ``[dof, dof]``) pairs, the
    covariances exactly symmetric."""
    cov = job.covariances()
    cov = (cov + np.swapaxes(cov, 1, 2)) / 2.0
    return list(zip(job.means, cov, strict=True))


def check_manifold(problem: Problem, manifold: ManifoldRef) -> None:
    """Raise :class:`FolifarmError` unless ``manifold`` exists in ``problem``."""
    if not (0 <= manifold.foliation < len(problem.foliations)
            and 0 <= manifold.coparam < problem.foliations[manifold.foliation].n_manifolds):
        raise FolifarmError(f"manifold {manifold} not in the problem")


class JobPlanners:
    """Motion planners by (problem key, manifold), least recently used dropped beyond
    ``size``. ``robot``: this process's robot model (not shared across threads), used for
    problems of the same robot description (digest); a problem of another robot gets
    ``load_robot(problem.robot)``."""

    def __init__(self, robot: Robot, base: PlannerOptions | None = None,
                 size: int = 64) -> None:
        self.robot = robot
        self.base = PlannerOptions() if base is None else base
        self.size = size
        self._planners: OrderedDict[tuple[str, ManifoldRef], MotionPlanner] = OrderedDict()

    def robot_for(self, problem: Problem) -> Robot:
        """The robot model of ``problem`` (its description's)."""
        if self.robot.digest == problem.robot.digest:
            return self.robot
        return load_robot(problem.robot)

    def planner_for(self, problem_key: str, problem: Problem, job: MotionJob) -> MotionPlanner:
        """The planner of the job's manifold, set to the job's options and seed."""
        check_manifold(problem, job.manifold)
        options = job_options(job, self.base)
        key = (problem_key, job.manifold)
        planner = self._planners.get(key)
        if planner is None:
            m = job.manifold
            planner = MotionPlanner(self.robot_for(problem), problem.scene,
                                    problem.object_state(m),
                                    problem.constraint(m), options)
            self._planners[key] = planner
            while len(self._planners) > self.size:
                self._planners.popitem(last=False)
        else:
            self._planners.move_to_end(key)
            planner.reset(options)
        return planner

    def plan(self, problem_key: str, problem: Problem, job: MotionJob, cancel: Cancel = None,
             sink: SampleLog | None = None) -> MotionResult:
        """Plan ``job`` (samples appended to ``sink`` as they are drawn)."""
        planner = self.planner_for(problem_key, problem, job)
        return planner.plan(job.start, job.goal, job_gaussians(job), cancel=cancel, sink=sink)
