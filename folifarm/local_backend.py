"""In-process motion backend (``folifarm solve --local``): plans a sequence's jobs one after
the other with the workers' :class:`MotionPlanner`, stopping at the first failure (the
remaining jobs are not run, as a farm would cancel them)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from folifarm.coordinator.motion_backend import FeedbackCallback, JobOutcome
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.problem import Problem
from folifarm.shared.robot import load_panda
from folifarm.workers.planner import MotionPlanner, PlannerOptions


class LocalBackend:
    def __init__(self, base_options: PlannerOptions | None = None) -> None:
        self.base = PlannerOptions() if base_options is None else base_options

    def plan_job(self, problem: Problem, job: MotionJob):
        options = replace(self.base, rho=job.rho, time_limit=job.time_limit, seed=job.seed)
        planner = MotionPlanner(load_panda(), problem.scene, problem.object_state(job.manifold),
                                problem.constraint(job.manifold), options)
        cov = job.covariances()
        cov = (cov + np.swapaxes(cov, 1, 2)) / 2.0
        gaussians = [(m, c) for m, c in zip(job.means, cov, strict=True)]
        return planner.plan(job.start, job.goal, gaussians)

    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob],
                   on_feedback: FeedbackCallback) -> list[JobOutcome]:
        outcomes: list[JobOutcome] = []
        failed = False
        for job in jobs:
            if failed:
                outcomes.append(JobOutcome(job, None))
                continue
            result = self.plan_job(problem, job)
            on_feedback(job, result.samples, result.tags)
            outcomes.append(JobOutcome(job, result))
            failed = not result.solved
        return outcomes

    def close(self) -> None:
        pass
