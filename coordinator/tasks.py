"""Tasks, task sequences and the task-planner interface (paper Sec. IV-A, SPEC §5–6).

A task is one motion inside one manifold, between two *ends*: the problem's start or goal
configuration, or one side of an intersection (its placement-side configuration — the
pre-grasp — in the placement manifold, its grasp-side configuration in the grasp manifold).
Consecutive tasks of a sequence are joined by an intersection's approach motion, traversed
placement → grasp or grasp → placement.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import FolifarmError
from folifarm.shared.problem import ManifoldRef, Problem


class EndKind(StrEnum):
    START = "start"
    GOAL = "goal"
    INTERSECTION = "intersection"


@dataclass(frozen=True, order=True)
class End:
    """One end of a task. For ``INTERSECTION``, ``index`` is into ``Problem.intersections``
    and the configuration is that intersection's end in the task's manifold."""

    kind: EndKind
    index: int = -1

    @staticmethod
    def start() -> End:
        return End(EndKind.START)

    @staticmethod
    def goal() -> End:
        return End(EndKind.GOAL)

    @staticmethod
    def intersection(index: int) -> End:
        return End(EndKind.INTERSECTION, int(index))

    def configuration(self, problem: Problem, manifold: ManifoldRef) -> NDArray[np.float64]:
        if self.kind is EndKind.START:
            return problem.start.q
        if self.kind is EndKind.GOAL:
            return problem.goal.q
        return problem.intersections[self.index].end_in(manifold)


@dataclass(frozen=True)
class Task:
    """Plan inside ``manifold`` from ``start`` to ``goal``.

    ``components``: the RepMap distributions of the task's section (empty for the baseline
    planners); ``handle``: the planner's own reference (an edge index) for :meth:`update`.
    """

    manifold: ManifoldRef
    start: End
    goal: End
    components: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64),
                                          repr=False, compare=False)
    handle: int = -1

    @property
    def key(self) -> tuple[ManifoldRef, End, End]:
        """Cache key: the manifold and the two ends (the intersection pair)."""
        return (self.manifold, self.start, self.goal)


@dataclass(frozen=True)
class TaskSequence:
    """Tasks in execution order; the tasks meet at intersections (or start/goal)."""

    tasks: tuple[Task, ...]

    def __len__(self) -> int:
        return len(self.tasks)


@dataclass(frozen=True)
class TaskFeedback:
    """What the motion planner reported for a task: success, its path if solved
    (``[n, dof]``, rad), and every tagged sample (``[m, dof]`` and ``[m]`` uint8)."""

    solved: bool
    samples: NDArray[np.float64] = field(repr=False)
    tags: NDArray[np.uint8] = field(repr=False)
    path: NDArray[np.float64] | None = field(default=None, repr=False)
    job: str | None = None
    """The id of the job whose outcome this is (``None``: not known; the planner then
    matches the evidence it holds by the task's key)."""


def tie_breaks(n: int, seed: int | None, scale: float) -> NDArray[np.float64] | None:
    """``n`` values ``scale · U[0, 1)`` drawn from ``seed`` (``None``: no tie-breaking).

    Added to a planner's edge costs (or values) so that equal choices (every untouched edge
    costs the same) are broken at random per seed instead of by edge index: without it every
    seed of a planner proposes the same first sequence, and ``--runs`` repeats one sample of
    the planner's luck (issue 10: ``mdp-repmap`` on ``simple`` always tried ``slide[4]``
    first, a grasp whose slide times out). ``scale`` must be far below any real cost
    difference (a fraction of a hop cost)."""
    if seed is None:
        return None
    return scale * np.random.default_rng([seed, 0x7E]).random(n)


class NoTaskSequenceError(FolifarmError):
    """The task planner has no sequence from start to goal (this round)."""


class TaskPlanner(Protocol):
    """The interface of every task planner (``mtg``, ``mdp``, ``mtg-repmap``,
    ``mdp-repmap``)."""

    name: str

    def plan(self) -> TaskSequence:
        """The best task sequence from start to goal; raises :class:`NoTaskSequenceError`."""
        ...

    def update(self, task: Task, feedback: TaskFeedback) -> None:
        """Take a motion planner's feedback on ``task`` into account."""
        ...


Gaussians = tuple[NDArray[np.float64], NDArray[np.float64]]
"""All distributions a planner's tasks may refer to: means ``[K, dof]`` and lower
Cholesky factors ``[K, dof, dof]`` (``Task.components`` index them)."""


@runtime_checkable
class ObservingPlanner(Protocol):
    """Capability: take streamed tagged samples as they arrive (the RepMap counts)."""

    def observe(self, task: Task, samples: NDArray[np.float64],
                tags: NDArray[np.uint8]) -> None: ...


@runtime_checkable
class CountingPlanner(Protocol):
    """Capability: take streamed samples already classified and counted per roadmap
    component by a farm's workers (``counts[j, t]``, ``[K, n_tags]``)."""

    def observe_counts(self, task: Task, counts: NDArray[np.int64]) -> None: ...


@runtime_checkable
class EvidenceHoldingPlanner(Protocol):
    """Capability: holds each job's streamed evidence until that job's outcome; its
    :meth:`observe`/:meth:`observe_counts` take the job's id (``job=``) and the loop says
    which jobs ended with no outcome (:meth:`abandon`)."""

    def abandon(self, task: Task, job: str | None = None) -> None: ...


@runtime_checkable
class RoadmapPlanner(Protocol):
    """Capability: plans over a FoliatedRepMap, whose components are the tasks'
    distributions."""

    repmap: object


class TaskPlannerDefaults:
    """No-op defaults of the optional capabilities, for a planner to inherit."""

    name: str = "?"

    def observe(self, task: Task, samples: NDArray[np.float64],
                tags: NDArray[np.uint8]) -> None:
        """Streamed samples: ignored."""

    def gaussians(self) -> Gaussians | None:
        """No distributions: tasks are planned with uniform sampling."""
        return None


@dataclass(frozen=True)
class Capabilities:
    """What the loop may ask of one planner, resolved once (:func:`capabilities`)."""

    planner: TaskPlanner

    @property
    def name(self) -> str:
        return self.planner.name or "?"

    def observe(self, task: Task, samples: NDArray[np.float64],
                tags: NDArray[np.uint8], job: str | None = None) -> None:
        """Streamed samples of ``job`` (its id) planned for ``task``."""
        if isinstance(self.planner, EvidenceHoldingPlanner):
            self.planner.observe(task, samples, tags, job=job)  # type: ignore[call-arg]
        elif isinstance(self.planner, ObservingPlanner):
            self.planner.observe(task, samples, tags)

    def abandon(self, task: Task, job: str | None = None) -> None:
        """``job`` of ``task`` ended with no outcome: its held evidence is dropped."""
        if isinstance(self.planner, EvidenceHoldingPlanner):
            self.planner.abandon(task, job)

    @property
    def observes(self) -> bool:
        return isinstance(self.planner, ObservingPlanner)

    def classifier(self) -> Any:
        """The roadmap's :class:`~folifarm.shared.components.ComponentModel` when the
        planner counts streamed samples in a FoliatedRepMap (its :meth:`observe` is the
        repmap's ``add_feedback``): a farm's workers then classify and count themselves
        and :meth:`observe_counts` adds their counts. ``None`` otherwise."""
        if self.observes and isinstance(self.planner, RoadmapPlanner):
            return self.planner.repmap.roadmap.components.model  # type: ignore[attr-defined]
        return None

    def observe_counts(self, task: Task, counts: NDArray[np.int64],
                       job: str | None = None) -> None:
        """Streamed samples of ``task`` already counted per component and tag: the planner's
        own :meth:`CountingPlanner.observe_counts` where it has one (it must see the same
        evidence as through :meth:`observe`), else straight into its FoliatedRepMap."""
        if isinstance(self.planner, EvidenceHoldingPlanner):
            self.planner.observe_counts(task, counts, job=job)  # type: ignore[call-arg]
        elif isinstance(self.planner, CountingPlanner):
            self.planner.observe_counts(task, counts)
        else:
            self.planner.repmap.add_tag_counts(task.manifold, counts)  # type: ignore[attr-defined]

    def gaussians(self) -> Gaussians | None:
        g = self.planner.gaussians() if isinstance(self.planner, TaskPlannerDefaults) \
            else None
        if g is None and isinstance(self.planner, RoadmapPlanner):
            comps = self.planner.repmap.roadmap.components  # type: ignore[attr-defined]
            g = (comps.means, comps.covariance_cholesky())
        return g


def capabilities(planner: TaskPlanner) -> Capabilities:
    """The planner's optional capabilities, checked against the protocols above (no-op
    where a planner lacks one)."""
    return Capabilities(planner)
