"""``mtg``: the Mode-Transition-Graph baseline over the problem's intersections, without the
RepMap (SPEC §5, "Baselines without the RepMap"; paper Sec. II).

Dijkstra from ``start`` to ``goal`` over the :mod:`baseline_graph` edges, every edge a task
inside one manifold. Weights start at 0 (plus ``hop_epsilon`` per edge so that ties go to
the fewest hops; the remaining ties are broken by the planner's seed,
:func:`~folifarm.coordinator.tasks.tie_breaks`). Feedback:

- success: the executed edge's weight ``+= success_increment`` (0.01); the planning loop
  caches the task's path by its key, so replanning through it costs no motion planning;
- failure: every edge of the failed edge's shape gets ``w += S`` (``S = S_cur·S_prev·S_next``,
  the failed edge itself ``+1``). Edges touching ``start``/``goal`` are never penalised
  (SPEC; as the authors' paper-era code) unless ``penalise_start_goal`` — then a failed
  start (goal) edge penalises the start (goal) edges of its shape, weighted by ``S``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from folifarm.coordinator.baseline_graph import BaselineGraph, build_baseline_graph
from folifarm.coordinator.tasks import (
    NoTaskSequenceError,
    Task,
    TaskFeedback,
    TaskSequence,
    tie_breaks,
)
from folifarm.shared.problem import Problem


@dataclass(frozen=True)
class MTGOptions:
    """Parameters of :class:`MTGPlanner` (SPEC §5 baselines).

    ``success_increment``: weight added to a solved edge. ``hop_epsilon``: constant cost per
    edge (> 0) so that equal-weight paths prefer fewer hops (and zero weights stay edges).
    ``failure_scale``: factor on ``S`` for a failure (1 per SPEC).
    ``penalise_start_goal``: also penalise edges touching start/goal when such an edge
    fails (off per SPEC; with it off a start/goal task that keeps failing is replanned).
    """

    success_increment: float = 0.01
    hop_epsilon: float = 1e-6
    failure_scale: float = 1.0
    penalise_start_goal: bool = False

    def __post_init__(self) -> None:
        if not self.hop_epsilon > 0.0:
            raise ValueError("hop_epsilon must be > 0")
        if self.success_increment < 0.0 or self.failure_scale < 0.0:
            raise ValueError("success_increment and failure_scale must be >= 0")


class MTGPlanner:
    """``mtg`` task planner (see module docstring); implements
    :class:`~folifarm.coordinator.tasks.TaskPlanner`."""

    name = "mtg"

    def __init__(self, problem: Problem, options: MTGOptions | None = None,
                 graph: BaselineGraph | None = None, seed: int | None = None) -> None:
        """``seed``: breaks ties between equal-weight paths at random (``None``: by edge
        order); see :func:`~folifarm.coordinator.tasks.tie_breaks`."""
        self.problem = problem
        self.options = options or MTGOptions()
        self.graph = graph if graph is not None else build_baseline_graph(problem)
        self.weights: NDArray[np.float64] = np.zeros(self.graph.n_edges)
        self._ties = tie_breaks(self.graph.n_edges, seed, 1e-3 * self.options.hop_epsilon)

    def plan(self) -> TaskSequence:
        """Dijkstra start → goal over ``weights + hop_epsilon`` (SPEC §5)."""
        g = self.graph
        w = self.weights + self.options.hop_epsilon
        if self._ties is not None:
            w += self._ties
        adj = g.adjacency(w)
        dist, pred = dijkstra(adj, directed=True, indices=g.start_node,
                              return_predecessors=True)
        if not np.isfinite(dist[g.goal_node]):
            raise NoTaskSequenceError("mtg: goal unreachable from start")
        nodes = [g.goal_node]
        while nodes[-1] != g.start_node:
            nodes.append(int(pred[nodes[-1]]))
        return g.sequence(g.path_edges(np.array(nodes[::-1])))

    def update(self, task: Task, feedback: TaskFeedback) -> None:
        """Success: ``w[e] += success_increment``; failure: ``w += S`` over ``e``'s shape,
        start/goal edges excepted (SPEC §5)."""
        g = self.graph
        e = g.check_task(task)
        if feedback.solved:
            self.weights[e] += self.options.success_increment
            return
        if g.edge_terminal[e] and not self.options.penalise_start_goal:
            return
        members, S = g.similar_edges(e)
        self.weights[members] += self.options.failure_scale * S
