"""The planning loop's bookkeeping: rounds counted as progress lines are shown (issue 15
item 4), the whole-solve wall limit (item 5), the fixed joints in the plan (item 10); the
same in the speculative loop, which keeps its rounds through the same
:class:`~folifarm.coordinator.loop.LoopRounds` (issue 14), task-planner time included."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest

from folifarm.coordinator.loop import LoopOptions, LoopProgress, solve_problem
from folifarm.coordinator.motion_backend import JobOutcome
from folifarm.coordinator.plan_result import PlanResult, PlanStatus
from folifarm.coordinator.planners import make_task_planner
from folifarm.coordinator.speculative import SpeculativeOptions, solve_speculative
from folifarm.coordinator.tasks import NoTaskSequenceError
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.problem import Problem


class _Rounds:
    """A real MTG planner for ``rounds`` rounds, then no sequence (an in-memory wrapper:
    the loop's accounting is the logic under test)."""

    name = "mtg-then-nothing"

    def __init__(self, problem: Problem, rounds: int) -> None:
        self.inner = make_task_planner("mtg", problem, None, seed=0)
        self.rounds = rounds
        self.calls = 0

    def plan(self):
        self.calls += 1
        if self.calls > self.rounds:
            raise NoTaskSequenceError("no sequence left")
        return self.inner.plan()

    def update(self, task, feedback) -> None:
        pass


class _NeverRuns:
    """A backend that runs no job (every outcome 'not run'): nothing is ever solved."""

    accepts_counts = False

    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob], on_feedback):
        return [JobOutcome(j, None) for j in jobs]


class _NeverRunsCancellable(_NeverRuns):
    """:class:`_NeverRuns` taking counted feedback and ``cancel`` (what the speculative
    loop needs to run its own rounds instead of the paper's)."""

    accepts_counts = True

    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob], on_feedback,
                   **kw: Any):
        return [JobOutcome(j, None) for j in jobs]


class _TimesOut(_NeverRunsCancellable):
    """Every job times out at once (a planning outcome: the planner is updated)."""

    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob], on_feedback,
                   **kw: Any):
        z = np.empty((0, 7))
        return [JobOutcome(j, MotionResult(MotionStatus.TIMEOUT, z, 0.0, 1, 0.0, z,
                                           np.empty(0, np.uint8))) for j in jobs]


Solver = Callable[..., PlanResult]


def _speculative(problem, planner, backend, options, progress=None) -> PlanResult:
    return solve_speculative(problem, planner, backend, options,
                             SpeculativeOptions(workers=8), progress)


@pytest.fixture(params=["paper", "speculative"])
def solver(request) -> tuple[Solver, _NeverRuns]:
    """(solve function, a backend that runs nothing) of the paper's and the speculative
    loop."""
    if request.param == "paper":
        return solve_problem, _NeverRuns()
    return _speculative, _NeverRunsCancellable()


def test_loops_equal_progress_lines(built_problems, solver) -> None:
    problem = built_problems("simple")
    solve, backend = solver
    for rounds in (0, 1, 3):
        lines: list[LoopProgress] = []
        result = solve(problem, _Rounds(problem, rounds), backend,
                       LoopOptions(max_loops=10), lines.append)
        assert result.status is PlanStatus.NO_SEQUENCE
        assert result.message == "no sequence left"
        assert result.loops == len(lines) == rounds
        assert [p.loop for p in lines] == list(range(1, rounds + 1))
        assert len(result.task_planner_seconds_per_loop) == max(rounds, 1)
        assert result.summary()["message"] == "no sequence left"


def test_max_loops_counts_every_round(built_problems, solver) -> None:
    problem = built_problems("simple")
    solve, backend = solver
    lines: list[LoopProgress] = []
    result = solve(problem, _Rounds(problem, 99), backend, LoopOptions(max_loops=4),
                   lines.append)
    assert result.status is PlanStatus.MAX_LOOPS and result.loops == len(lines) == 4
    assert len(result.task_planner_seconds_per_loop) == 4


def test_wall_limit_and_fixed_joints(built_problems, solver) -> None:
    problem = built_problems("simple")
    solve, backend = solver
    lines: list[LoopProgress] = []
    result = solve(problem, _Rounds(problem, 99), backend,
                   LoopOptions(max_loops=100, wall_limit=0.0), lines.append)
    assert result.status is PlanStatus.TIME_LIMIT and result.loops == len(lines) == 0
    assert "0 s" in result.message
    plan = result.to_json_dict()
    assert plan["fixed_joints"] == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    assert plan["total_seconds"] == plan["wall_seconds"]  # no caller measured around it


class _Clock:
    """The loop's clock in these tests: it moves only when a test advances it (thread-safe:
    speculative rounds report from several threads)."""

    def __init__(self) -> None:
        self.now = 0.0
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self.now

    def advance(self, seconds: float) -> None:
        with self._lock:
            self.now += seconds


class _SlowUpdates(_Rounds):
    """:class:`_Rounds` whose every :meth:`update` takes ``UPDATE_S`` of the loop's clock."""

    UPDATE_S = 0.02

    def __init__(self, problem: Problem, rounds: int, clock: _Clock) -> None:
        super().__init__(problem, rounds)
        self.clock = clock

    def update(self, task, feedback) -> None:
        self.clock.advance(self.UPDATE_S)


@pytest.mark.parametrize("solve", [solve_problem, _speculative], ids=["paper", "speculative"])
def test_update_time_is_task_planner_time(built_problems, solve: Solver) -> None:
    """Both loops charge the planner's updates to the task planner, not to motion planning,
    and the updates after the last round (here before the final, failed plan) too. The
    loop's clock is the test's own, moved only by the updates: the accounting is exact,
    whatever else the machine is doing."""
    problem = built_problems("simple")
    clock = _Clock()
    lines: list[LoopProgress] = []
    result = solve(problem, _SlowUpdates(problem, 2, clock), _TimesOut(),
                   LoopOptions(max_loops=10, clock=clock), lines.append)
    assert result.status is PlanStatus.NO_SEQUENCE and result.loops == len(lines) == 2
    assert result.tasks_attempted == result.tasks_failed > 0
    # the slides among them, counted apart (the placement transits failed too here)
    assert 0 < result.grasp_tasks_attempted == result.grasp_tasks_failed < result.tasks_failed
    spent = _SlowUpdates.UPDATE_S * result.tasks_attempted
    assert result.task_planner_seconds == pytest.approx(spent)
    assert result.motion_planner_seconds == pytest.approx(0.0, abs=1e-12)
    assert result.wall_seconds == pytest.approx(spent)
    # the first round's updates are the second round's task-planner time
    assert lines[1].task_planner_seconds == pytest.approx(
        _SlowUpdates.UPDATE_S * lines[0].n_failed)
    assert sum(result.task_planner_seconds_per_loop) == pytest.approx(spent)
