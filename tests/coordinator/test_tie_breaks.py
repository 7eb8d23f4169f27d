"""The planners' seed breaks ties between equal choices (issue 10): before, every seed of a
planner proposed the same first sequence (the lowest edge index won every tie), so the
bench's five runs of ``mdp-repmap`` on ``simple`` all started with the same failing slide."""

from __future__ import annotations

import pytest

from folifarm.coordinator.planners import make_task_planner
from folifarm.coordinator.tasks import tie_breaks


def _first(name: str, problem, seed: int) -> tuple:
    return tuple(t.key for t in make_task_planner(name, problem, seed=seed).plan().tasks)


@pytest.mark.parametrize("name", ["mtg", "mdp", "mtg-repmap-uniform", "mdp-repmap-uniform",
                                  "mdp-repmap"])
def test_seeds_break_ties_differently_and_reproducibly(name: str, built_problems) -> None:
    simple = built_problems("simple")  # every untouched route is a tie at the first plan()
    firsts = [_first(name, simple, seed) for seed in range(6)]
    assert len(set(firsts)) >= 3, firsts
    assert _first(name, simple, 3) == firsts[3]


def test_tie_breaks_are_small_seeded_and_optional() -> None:
    a, b = tie_breaks(100, 1, 1e-6), tie_breaks(100, 2, 1e-6)
    assert a is not None and b is not None
    assert (a >= 0).all() and (a < 1e-6).all() and (a != b).any()
    assert (tie_breaks(100, 1, 1e-6) == a).all()
    assert tie_breaks(100, None, 1e-6) is None
