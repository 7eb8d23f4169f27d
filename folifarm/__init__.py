"""folifarm: a distributed task-and-motion planner for foliated manipulation problems.

The public API is the names in ``__all__`` (docs/api.md); everything else is internal::

    from folifarm import load_problem, solve
    result = solve(load_problem("simple"))

The names are imported when first used (PEP 562), so ``import folifarm`` stays cheap:
Pinocchio, Coal, numba and Zenoh load only with what needs them. Sub-packages:
:mod:`folifarm.shared` (problem model, robot, scene, messages), :mod:`folifarm.coordinator`
(roadmap, task planners, planning loop, dispatch) and :mod:`folifarm.workers` (collision
world, motion planner, worker process).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = [
    # problems
    "load_problem", "Problem",
    # solving
    "solve", "Solver", "SolveOptions", "PlanResult",
    # farms
    "Farm", "FarmClient",
    # plans
    "validate", "view",
    # errors
    "FolifarmError", "OptionError",
]

_HOME = {
    "load_problem": "folifarm.api", "solve": "folifarm.api", "Solver": "folifarm.api",
    "validate": "folifarm.api", "view": "folifarm.api",
    "Problem": "folifarm.shared.problem",
    "SolveOptions": "folifarm.coordinator.solving",
    "PlanResult": "folifarm.coordinator.plan_result",
    "Farm": "folifarm.farm", "FarmClient": "folifarm.client",
    "FolifarmError": "folifarm.shared.errors", "OptionError": "folifarm.shared.errors",
}

if TYPE_CHECKING:  # pragma: no cover
    from folifarm.api import Solver, load_problem, solve, validate, view
    from folifarm.client import FarmClient
    from folifarm.coordinator.plan_result import PlanResult
    from folifarm.coordinator.solving import SolveOptions
    from folifarm.farm import Farm
    from folifarm.shared.errors import FolifarmError, OptionError
    from folifarm.shared.problem import Problem


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'folifarm' has no attribute {name!r}")
    value = getattr(import_module(home), name)
    globals()[name] = value  # imported once
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
