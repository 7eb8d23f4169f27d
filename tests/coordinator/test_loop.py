"""The planning loop's contract with its backend: a job that could not run (an
infrastructure failure) is never reported to the task planner as a failed task."""

from __future__ import annotations

import numpy as np

from folifarm.coordinator.loop import LoopOptions, solve_problem
from folifarm.coordinator.motion_backend import JobOutcome
from folifarm.coordinator.plan_result import PlanStatus
from folifarm.coordinator.planners import make_task_planner
from folifarm.coordinator.tasks import capabilities
from folifarm.shared.motion_result import MotionResult, MotionStatus


class _Recording:
    """A real task planner whose updates are recorded."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.name = inner.name
        self.updates: list = []

    def plan(self):
        return self.inner.plan()

    def update(self, task, feedback) -> None:
        self.updates.append(feedback.solved)
        self.inner.update(task, feedback)


class _Backend:
    """Every job: ``status`` (no path); counts the calls."""

    accepts_counts = False

    def __init__(self, status: MotionStatus) -> None:
        self.status = status
        self.calls = 0

    def solve_jobs(self, problem, jobs, on_feedback):
        self.calls += 1
        z = np.empty((0, 7))
        return [JobOutcome(j, MotionResult(self.status, z, 0.0, 0, 0.0, z,
                                           np.empty(0, np.uint8), "x")) for j in jobs]

    def close(self) -> None:
        pass


def test_could_not_run_is_not_fed_to_the_task_planner(built_problems) -> None:
    simple = built_problems("simple")
    planner = _Recording(make_task_planner("mtg", simple))
    backend = _Backend(MotionStatus.COULD_NOT_RUN)
    result = solve_problem(simple, planner, backend, LoopOptions(max_loops=3))
    assert result.status is PlanStatus.MAX_LOOPS and backend.calls == 3
    assert planner.updates == []


def test_a_planning_failure_is_fed_to_the_task_planner(built_problems) -> None:
    simple = built_problems("simple")
    planner = _Recording(make_task_planner("mtg", simple))
    solve_problem(simple, planner, _Backend(MotionStatus.TIMEOUT), LoopOptions(max_loops=1))
    assert planner.updates and not any(planner.updates)


def test_capabilities_default_to_no_ops(built_problems) -> None:
    simple = built_problems("simple")
    caps = capabilities(make_task_planner("mtg", simple))
    assert caps.name == "mtg" and not caps.observes and caps.gaussians() is None
    caps.observe(None, np.empty((0, 7)), np.empty(0, np.uint8))  # a no-op, no error


def test_job_ids_and_seeds_of_a_long_sequence_and_its_hedges_never_collide(
        built_problems) -> None:
    """Issue 25: hedges were numbered from 100 inside the ids of the best sequence's
    jobs, so a sequence of more than 100 tasks collided with the round's first hedge."""
    from folifarm.coordinator.loop import _job

    problem = built_problems("simple")
    task = make_task_planner("mtg", problem).plan().tasks[0]
    opts = LoopOptions(seed=3)
    jobs = [_job(problem, task, 2, k, opts, None, hedge) for hedge in (False, True)
            for k in range(150)]
    assert len({j.job_id for j in jobs}) == 300 and len({j.seed for j in jobs}) == 300
    # the best sequence's ids and seeds are what they were (runs reproduce)
    best = _job(problem, task, 2, 7, opts, None)
    assert best.job_id == f"{problem.cache_key}-2-7"
    assert best.seed == int(np.random.SeedSequence([3, 2, 7]).generate_state(1)[0])
