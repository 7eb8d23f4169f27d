"""``folifarm.bench.distinct.distinct_plans``: identical runs counted once (issue 15 item 11)."""

from __future__ import annotations

import copy

import numpy as np

from folifarm.bench.distinct import distinct_plans, plan_fingerprint
from folifarm.coordinator.plan_result import PlanResult, PlanStatus, PlanStep, StepKind


def _result(path: np.ndarray, seed: int = 0, status: PlanStatus = PlanStatus.SOLVED,
            wall: float = 1.0) -> PlanResult:
    steps = (PlanStep("start_placement", StepKind.PLACEMENT, "start_placement[0]", np.eye(4),
                      path),) if status is PlanStatus.SOLVED else ()
    return PlanResult(status, "simple", "mtg", 1, wall, 0.1, 0.9, (0.1,), steps, seed=seed)


def test_identical_runs_count_once() -> None:
    a = np.linspace(np.zeros(7), np.ones(7), 5)
    b = a.copy()
    b[2, 3] += 1e-6  # a different random draw
    runs = [_result(a, seed=s, wall=1.0 + s) for s in range(5)]  # seeds and times differ
    assert distinct_plans(runs) == 1
    assert distinct_plans([*runs, _result(b)]) == 2
    assert distinct_plans([*runs, _result(a, status=PlanStatus.MAX_LOOPS)]) == 1  # no plan
    assert distinct_plans([]) == 0


def test_plan_files_and_results_agree() -> None:
    a = np.linspace(np.zeros(7), np.ones(7), 5) / 3.0
    r = _result(a)
    plan = r.to_json_dict()  # paths rounded to 1e-9 rad, as in a plan file
    assert plan_fingerprint(plan) == plan_fingerprint(r)
    other = copy.deepcopy(plan)
    other["tasks"][0]["manifold"] = "start_placement[1]"
    assert distinct_plans([plan, r, other]) == 2
