"""The planning loop's bookkeeping: rounds counted as progress lines are shown (issue 15
item 4), the whole-solve wall limit (item 5), the fixed joints in the plan (item 10)."""

from __future__ import annotations

from collections.abc import Sequence

from folifarm.coordinator.loop import LoopOptions, LoopProgress, solve_problem
from folifarm.coordinator.motion_backend import JobOutcome
from folifarm.coordinator.plan_result import PlanStatus
from folifarm.coordinator.planners import make_task_planner
from folifarm.coordinator.tasks import NoTaskSequenceError
from folifarm.shared.motion_job import MotionJob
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

    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob], on_feedback):
        return [JobOutcome(j, None) for j in jobs]


def test_loops_equal_progress_lines(built_problems) -> None:
    problem = built_problems("simple")
    for rounds in (0, 1, 3):
        lines: list[LoopProgress] = []
        result = solve_problem(problem, _Rounds(problem, rounds), _NeverRuns(),
                               LoopOptions(max_loops=10), lines.append)
        assert result.status is PlanStatus.NO_SEQUENCE
        assert result.message == "no sequence left"
        assert result.loops == len(lines) == rounds
        assert [p.loop for p in lines] == list(range(1, rounds + 1))
        assert len(result.task_planner_seconds_per_loop) == max(rounds, 1)
        assert result.summary()["message"] == "no sequence left"


def test_max_loops_counts_every_round(built_problems) -> None:
    problem = built_problems("simple")
    lines: list[LoopProgress] = []
    result = solve_problem(problem, _Rounds(problem, 99), _NeverRuns(),
                           LoopOptions(max_loops=4), lines.append)
    assert result.status is PlanStatus.MAX_LOOPS and result.loops == len(lines) == 4


def test_wall_limit_and_fixed_joints(built_problems) -> None:
    problem = built_problems("simple")
    lines: list[LoopProgress] = []
    result = solve_problem(problem, _Rounds(problem, 99), _NeverRuns(),
                           LoopOptions(max_loops=100, wall_limit=0.0), lines.append)
    assert result.status is PlanStatus.TIME_LIMIT and result.loops == len(lines) == 0
    assert "0 s" in result.message
    plan = result.to_json_dict()
    assert plan["fixed_joints"] == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    assert plan["total_seconds"] == plan["wall_seconds"]  # no caller measured around it
