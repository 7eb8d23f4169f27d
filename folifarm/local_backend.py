"""In-process motion backend (``folifarm solve --local``): plans a sequence's jobs one after
the other with the workers' :class:`~folifarm.workers.job_planner.JobPlanners` (the same
job → planner conversion as a farm worker), stopping at the first failure (the remaining
jobs are not run, as a farm would cancel them)."""

from __future__ import annotations

from collections.abc import Sequence

from folifarm.coordinator.dispatch.store import content_key
from folifarm.coordinator.motion_backend import FeedbackCallback, JobOutcome
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult
from folifarm.shared.problem import Problem
from folifarm.shared.robot import default_robot
from folifarm.workers.job_planner import JobPlanners
from folifarm.workers.planner import PlannerOptions


class LocalBackend:
    """A :class:`~folifarm.coordinator.motion_backend.MotionBackend` planning in this
    process."""

    accepts_counts = False
    """Raw feedback only: no classifier/counts, no ``cancel`` (jobs run one after the
    other)."""

    def __init__(self, base_options: PlannerOptions | None = None) -> None:
        self.planners = JobPlanners(default_robot(), base_options)

    @property
    def base(self) -> PlannerOptions:
        return self.planners.base

    def plan_job(self, problem: Problem, job: MotionJob, key: str | None = None
                 ) -> MotionResult:
        """Plan one job; ``key``: the problem's content key (computed if not given), which
        keys the cached planning worlds."""
        key = content_key(problem.to_bytes()) if key is None else key
        return self.planners.plan(key, problem, job)

    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob],
                   on_feedback: FeedbackCallback) -> list[JobOutcome]:
        outcomes: list[JobOutcome] = []
        key = content_key(problem.to_bytes())
        failed = False
        for job in jobs:
            if failed:
                outcomes.append(JobOutcome(job, None))
                continue
            result = self.plan_job(problem, job, key)
            on_feedback(job, result.samples, result.tags)
            outcomes.append(JobOutcome(job, result))
            failed = not result.solved
        return outcomes

    def close(self) -> None:
        pass
