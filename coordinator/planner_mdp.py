"""``mdp``: the MDP baseline over the problem's intersections, without the RepMap (SPEC §5,
"Baselines without the RepMap"; paper Sec. II).

Every :mod:`baseline_graph` edge (a task inside one manifold) has a success probability,
0.5 at first. Value iteration over the nodes, vectorised over the edges::

    V(goal) = goal_reward,  V(n) = dead_end  (n ≠ goal without successors),
    V(n) = γ · (max_{n→v} p · (1 + V(v)) − 1),

at most ``sweeps`` sweeps, until ``max |ΔV| < tolerance``, warm-started from the previous
call's values. The plan is the greedy policy by ``p · (1 + V)`` from ``start`` (ties broken
by the planner's seed); a repeated
node (or a dead end) means no plan this round (:class:`NoTaskSequenceError`).

Feedback on edge ``e``, ``S`` the similarity of each edge of ``e``'s shape to ``e``:
success ``p ← p + S(1 − p)/2`` and then ``p[e] = 1``; failure ``p ← p(1 − S/2)``. As in
SPEC (and the authors' paper-era code) edges touching start/goal are not updated from
similarity (a solved start/goal edge still gets ``p = 1``) unless ``penalise_start_goal``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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
class MDPOptions:
    """Parameters of :class:`MDPPlanner` (SPEC §5 baselines): discount ``gamma``, at most
    ``sweeps`` value-iteration sweeps, stop when ``max |ΔV| < tolerance``, ``goal_reward``
    V(goal), ``dead_end`` V of a node without successors, ``initial_probability`` of every
    edge. ``penalise_start_goal``: also update edges touching start/goal by similarity when
    such an edge is executed (off per SPEC)."""

    gamma: float = 0.9
    sweeps: int = 100
    tolerance: float = 0.01
    goal_reward: float = 100.0
    dead_end: float = -1.0
    initial_probability: float = 0.5
    penalise_start_goal: bool = False

    def __post_init__(self) -> None:
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError("gamma must be in (0, 1]")
        if self.sweeps < 1:
            raise ValueError("sweeps must be >= 1")
        if not 0.0 <= self.initial_probability <= 1.0:
            raise ValueError("initial_probability must be in [0, 1]")


class MDPPlanner:
    """``mdp`` task planner (see module docstring); implements
    :class:`~folifarm.coordinator.tasks.TaskPlanner`."""

    name = "mdp"

    def __init__(self, problem: Problem, options: MDPOptions | None = None,
                 graph: BaselineGraph | None = None, seed: int | None = None) -> None:
        """``seed``: breaks ties between equal greedy choices at random (``None``: by edge
        order); see :func:`~folifarm.coordinator.tasks.tie_breaks`."""
        self.problem = problem
        self.options = options or MDPOptions()
        self.graph = graph if graph is not None else build_baseline_graph(problem)
        g = self.graph
        self.probabilities: NDArray[np.float64] = np.full(g.n_edges,
                                                          self.options.initial_probability)
        self.values: NDArray[np.float64] = np.zeros(g.n_nodes)
        self.values[g.goal_node] = self.options.goal_reward
        deg = g.out_degree
        self._has_succ = deg > 0
        self._has_succ[g.goal_node] = False
        self._dead = (deg == 0)
        self._dead[g.goal_node] = False
        self._seg_start = g.indptr[:-1][self._has_succ]
        self.last_sweeps = 0
        self._ties = tie_breaks(g.n_edges, seed, 1e-9)

    # -- value iteration ------------------------------------------------------------------
    def value_iteration(self) -> NDArray[np.float64]:
        """Run value iteration from the current values (warm start); returns ``V``."""
        g, o = self.graph, self.options
        V = self.values
        p = self.probabilities
        dst = g.edge_dst
        sweeps = 0
        while sweeps < o.sweeps:
            sweeps += 1
            new = np.empty_like(V)
            if len(self._seg_start):
                q = p * (1.0 + V[dst])
                new[self._has_succ] = o.gamma * (np.maximum.reduceat(q, self._seg_start) - 1.0)
            new[self._dead] = o.dead_end
            new[g.goal_node] = o.goal_reward
            delta = float(np.max(np.abs(new - V)))
            V = new
            if delta < o.tolerance:
                break
        self.values = V
        self.last_sweeps = sweeps
        return V

    # -- TaskPlanner ----------------------------------------------------------------------
    def plan(self) -> TaskSequence:
        """Value iteration, then the greedy policy by ``p·(1 + V)`` from start (SPEC §5)."""
        g = self.graph
        V = self.value_iteration()
        q = self.probabilities * (1.0 + V[g.edge_dst])
        if self._ties is not None:
            q += self._ties
        seen = np.zeros(g.n_nodes, dtype=bool)
        node = g.start_node
        edges: list[int] = []
        while node != g.goal_node:
            if seen[node]:
                raise NoTaskSequenceError("mdp: the greedy policy loops (no plan this round)")
            seen[node] = True
            lo, hi = int(g.indptr[node]), int(g.indptr[node + 1])
            if lo == hi:
                raise NoTaskSequenceError("mdp: the greedy policy reaches a dead end")
            e = lo + int(np.argmax(q[lo:hi]))
            edges.append(e)
            node = int(g.edge_dst[e])
        return g.sequence(np.array(edges, dtype=np.int64))

    def update(self, task: Task, feedback: TaskFeedback) -> None:
        """Success: ``p ← p + S(1 − p)/2`` over ``e``'s shape, ``p[e] = 1``; failure:
        ``p ← p(1 − S/2)`` (SPEC §5)."""
        g = self.graph
        e = g.check_task(task)
        p = self.probabilities
        if not g.edge_terminal[e] or self.options.penalise_start_goal:
            members, S = g.similar_edges(e)
            if feedback.solved:
                p[members] += S * (1.0 - p[members]) / 2.0
            else:
                p[members] *= 1.0 - S / 2.0
        if feedback.solved:
            p[e] = 1.0
