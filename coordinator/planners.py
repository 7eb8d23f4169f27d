"""The task planners by name: ``mtg``, ``mdp`` (baselines over intersections, SPEC §5) and
``mtg-repmap``, ``mdp-repmap`` (over the FoliatedRepMap, paper Sec. IV), and the RepMap
planners with informed initialisation off, ``mtg-repmap-uniform`` / ``mdp-repmap-uniform``
(every count starts at zero: the paper's Table I comparison, SPEC §7)."""

from __future__ import annotations

from folifarm.coordinator.tasks import TaskPlanner
from folifarm.shared.errors import UnknownNameError
from folifarm.shared.problem import Problem

UNIFORM_SUFFIX = "-uniform"
PLANNER_NAMES = ("mtg", "mdp", "mtg-repmap", "mdp-repmap", "mtg-repmap-uniform",
                 "mdp-repmap-uniform")
DEFAULT_PLANNER = "mtg-repmap"


def base_planner(name: str) -> str:
    """The planner without the ``-uniform`` variant suffix (``mtg-repmap-uniform`` →
    ``mtg-repmap``)."""
    return name.removesuffix(UNIFORM_SUFFIX)


def uses_roadmap(name: str) -> bool:
    """Whether planner ``name`` plans over the FoliatedRepMap (needs a roadmap)."""
    return base_planner(name).endswith("-repmap")


def make_task_planner(name: str, problem: Problem, roadmap=None, informed_init: bool = True,
                      seed: int = 0) -> TaskPlanner:
    """Build a task planner; ``roadmap`` (a :class:`Roadmap`, default: the roadmap of the
    problem's robot, :func:`~folifarm.coordinator.roadmap.roadmap_for`) is used by the
    RepMap planners, as is ``informed_init`` (SPEC §7; always off for the
    ``-uniform`` variants). The planner's ``name`` is ``name``."""
    if name not in PLANNER_NAMES:
        raise UnknownNameError("planner", name, list(PLANNER_NAMES))
    base = base_planner(name)
    if base == "mtg":
        from folifarm.coordinator.planner_mtg import MTGPlanner

        return MTGPlanner(problem, seed=seed)
    if base == "mdp":
        from folifarm.coordinator.planner_mdp import MDPPlanner

        return MDPPlanner(problem, seed=seed)
    from folifarm.coordinator.foliated_repmap import FoliatedRepMap
    from folifarm.coordinator.informed_init import InformedInitOptions
    from folifarm.coordinator.informed_init import informed_init as seed_counts
    from folifarm.coordinator.planner_repmap import MDPRepMapPlanner, MTGRepMapPlanner
    from folifarm.coordinator.roadmap import roadmap_for

    repmap = FoliatedRepMap(problem, roadmap if roadmap is not None
                            else roadmap_for(problem.robot))
    if informed_init and not name.endswith(UNIFORM_SUFFIX):
        seed_counts(repmap, InformedInitOptions(seed=seed))
    planner = (MTGRepMapPlanner(repmap, seed=seed) if base == "mtg-repmap"
               else MDPRepMapPlanner(repmap, seed=seed))
    planner.name = name
    return planner
