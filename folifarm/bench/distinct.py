"""How many distinct plans a set of runs produced (issue 15 item 11).

Runs with different seeds are not independent samples when the seed draws nothing: on
``simple``, ``mtg`` and ``mdp`` give byte-identical plans for every seed because each
motion task succeeds at its first, straight-line try. A benchmark reports
:func:`distinct_plans` next to its run count so identical runs are not read as many.

A plan's identity (:func:`plan_fingerprint`) is its task sequence (each step's kind and
manifold) and every joint path rounded to 1e-9 rad, the precision of a plan file
(docs/plan-format.md); timings, seeds and names of the run do not enter it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

PATH_DECIMALS = 9  # rad; plan files round paths to this


def _steps(plan: Any) -> list[tuple[str, str, np.ndarray]]:
    if isinstance(plan, Mapping):  # a plan file's JSON (PlanResult.to_json_dict())
        return [(str(t["kind"]), str(t["manifold"]), np.asarray(t["path"], dtype=float))
                for t in plan.get("tasks", [])]
    return [(s.kind.value, s.manifold, np.asarray(s.path, dtype=float))  # a PlanResult
            for s in plan.steps]


def _solved(plan: Any) -> bool:
    if isinstance(plan, Mapping):
        return bool(plan.get("success", bool(plan.get("tasks"))))
    return bool(plan.success)


def plan_fingerprint(plan: Any) -> str:
    """A hex digest identifying ``plan`` (a :class:`PlanResult` or its plan-file dict)."""
    h = hashlib.sha256()
    for kind, manifold, path in _steps(plan):
        h.update(f"{kind}|{manifold}|{path.shape}".encode())
        # + 0.0 turns -0.0 into 0.0 so that rounding noise at zero does not split plans
        h.update(np.ascontiguousarray(np.round(path, PATH_DECIMALS) + 0.0).tobytes())
    return h.hexdigest()


def distinct_plans(plans: Iterable[Any]) -> int:
    """The number of distinct plans among the *solved* ``plans`` (each a
    :class:`PlanResult` or a plan-file dict); failed runs have no plan and are not
    counted."""
    return len({plan_fingerprint(p) for p in plans if _solved(p)})
