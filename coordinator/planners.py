"""The task planners by name: ``mtg``, ``mdp`` (baselines over intersections, SPEC §5) and
``mtg-repmap``, ``mdp-repmap`` (over the FoliatedRepMap, paper Sec. IV)."""

from __future__ import annotations

from folifarm.coordinator.tasks import TaskPlanner
from folifarm.shared.errors import UnknownNameError
from folifarm.shared.problem import Problem

PLANNER_NAMES = ("mtg", "mdp", "mtg-repmap", "mdp-repmap")
DEFAULT_PLANNER = "mtg-repmap"


def uses_roadmap(name: str) -> bool:
    return name.endswith("-repmap")


def make_task_planner(name: str, problem: Problem, roadmap=None, informed_init: bool = True,
                      seed: int = 0) -> TaskPlanner:
    """Build a task planner; ``roadmap`` (a :class:`Roadmap`, default: the shipped one) is
    used by the RepMap planners, as is ``informed_init`` (SPEC §7)."""
    if name not in PLANNER_NAMES:
        raise UnknownNameError("planner", name, list(PLANNER_NAMES))
    if name == "mtg":
        from folifarm.coordinator.planner_mtg import MTGPlanner

        return MTGPlanner(problem)
    if name == "mdp":
        from folifarm.coordinator.planner_mdp import MDPPlanner

        return MDPPlanner(problem)
    from folifarm.coordinator.foliated_repmap import FoliatedRepMap
    from folifarm.coordinator.informed_init import InformedInitOptions
    from folifarm.coordinator.informed_init import informed_init as seed_counts
    from folifarm.coordinator.planner_repmap import MDPRepMapPlanner, MTGRepMapPlanner
    from folifarm.coordinator.roadmap import load_default_roadmap

    repmap = FoliatedRepMap(problem, roadmap if roadmap is not None else load_default_roadmap())
    if informed_init:
        seed_counts(repmap, InformedInitOptions(seed=seed))
    if name == "mtg-repmap":
        return MTGRepMapPlanner(repmap)
    return MDPRepMapPlanner(repmap)
