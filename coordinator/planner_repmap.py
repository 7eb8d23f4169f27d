"""Task planners over the FoliatedRepMap: ``mtg-repmap`` and ``mdp-repmap`` (paper Sec.
IV-C/D, SPEC §5).

Both keep the experience counts in a :class:`FoliatedRepMap` (fed by :meth:`observe` with
every tagged sample of every task, as the samples stream in) and search one sparse graph
(:class:`RepMapGraph`):

* MTG: node scores ``S @ (v⁻ C_valid + v⁺ (C_obj + C_const)) + v⁺ C_robot``, edge weight
  ``s_m + s_n`` (plus ``hop_cost`` so that untouched regions prefer fewer hops; intersection
  edges cost ``hop_cost`` only), Dijkstra from the start node to the goal node.
* MDP: ``s⁺``/``s⁻`` → edge probabilities (intersection edges: 1), value iteration
  ``V(n) = γ (max_v p(n,v) (1 + V(v)) − 1)`` with ``V(goal) = reward`` (vectorised over the
  CSR's entries with ``np.maximum.reduceat``; at least as many sweeps as the start is hops
  from the goal, so the reward reaches it), greedy policy by ``p (1 + V)`` with exact ties
  broken toward fewer hops to the goal; a loop in the policy means no sequence this round.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra, shortest_path

from folifarm.coordinator.foliated_repmap import FoliatedRepMap
from folifarm.coordinator.repmap_graph import RepMapGraph
from folifarm.coordinator.repmap_scores import (
    V_MINUS,
    V_PLUS,
    MTGScoreOptions,
    mdp_edge_probabilities,
    mdp_node_scores,
    mtg_node_scores,
)
from folifarm.coordinator.tasks import (
    EndKind,
    NoTaskSequenceError,
    Task,
    TaskFeedback,
    TaskSequence,
)


@dataclass(frozen=True)
class MTGRepMapOptions:
    v_minus: float = V_MINUS
    v_plus: float = V_PLUS
    hop_cost: float = 1e-3


@dataclass(frozen=True)
class MDPRepMapOptions:
    gamma: float = 0.99
    tolerance: float = 1e-3
    sweeps: int = 100
    goal_reward: float = 100.0
    dead_end: float = -1.0
    extra_rounds: int = 1  # more sweep rounds when the greedy policy loops
    failure_weight: float = 2.0


class _RepMapPlanner:
    name = ""

    def __init__(self, repmap: FoliatedRepMap) -> None:
        self.repmap = repmap
        self.graph = RepMapGraph(repmap)

    def observe(self, task: Task, samples: NDArray[np.float64], tags: NDArray[np.uint8]) -> None:
        """Count a batch of tagged samples planned in ``task``'s manifold (SPEC §5)."""
        if len(tags):
            self._observed(task, self.repmap.add_feedback(task.manifold, samples, tags))

    def _observed(self, task: Task, components: NDArray[np.int64]) -> None:
        pass

    def update(self, task: Task, feedback: TaskFeedback) -> None:
        """Counts come through :meth:`observe`; after a failure the next round crosses the
        task's node pairs through their other intersections, if any."""
        if feedback.solved:
            return
        for end in (task.start, task.goal):
            if end.kind is EndKind.INTERSECTION:
                self.graph.rotate(end.index)

    def _flat(self, per_foliation: list[NDArray[np.float64]]) -> NDArray[np.float64]:
        return np.concatenate([a.reshape(-1) for a in per_foliation])


class MTGRepMapPlanner(_RepMapPlanner):
    """``mtg-repmap``: Dijkstra over similarity-weighted count scores."""

    name = "mtg-repmap"

    def __init__(self, repmap: FoliatedRepMap, options: MTGRepMapOptions = MTGRepMapOptions()
                 ) -> None:
        super().__init__(repmap)
        self.options = options

    def edge_weights(self) -> NDArray[np.float64]:
        r = self.repmap
        so = MTGScoreOptions(self.options.v_minus, self.options.v_plus)
        scores = self._flat([mtg_node_scores(r.similarity[i], r.c_valid[i], r.c_obj[i],
                                             r.c_const[i], r.c_robot, so)
                             for i in range(r.n_foliations)])
        e = self.graph.edges
        w = scores[e[:, 0]] + scores[e[:, 1]]
        w[self.graph.is_inter] = 0.0
        return w + self.options.hop_cost

    def plan(self) -> TaskSequence:
        g = self.graph
        start, goal = self.repmap.start_node, self.repmap.goal_node
        _, pred = dijkstra(g.matrix(self.edge_weights()), directed=True, indices=start,
                           return_predecessors=True)
        if start != goal and pred[goal] < 0:
            raise NoTaskSequenceError("the goal node is not reachable from the start node")
        path = [goal]
        while path[-1] != start:
            path.append(int(pred[path[-1]]))
        return g.sequence(path[::-1])


class MDPRepMapPlanner(_RepMapPlanner):
    """``mdp-repmap``: value iteration over count-based edge probabilities."""

    name = "mdp-repmap"

    def __init__(self, repmap: FoliatedRepMap, options: MDPRepMapOptions = MDPRepMapOptions()
                 ) -> None:
        super().__init__(repmap)
        self.options = options
        self.values = np.zeros(repmap.n_nodes)
        #: failed-task evidence per foliation, ``[n_coparams, K]`` (added to ``s⁻``)
        self.c_fail = tuple(np.zeros_like(c, dtype=float) for c in repmap.c_valid)
        self._pending: dict[tuple, NDArray[np.float64]] = {}
        ones = np.ones(len(self.graph.edges))
        #: hops from every node to the goal: ties of the greedy policy go toward the goal,
        #: and value iteration runs at least as many sweeps as the start is hops away
        self.hops = shortest_path(self.graph.matrix(ones), unweighted=True,
                                  indices=repmap.goal_node)

    def _observed(self, task: Task, components: NDArray[np.int64]) -> None:
        K = self.repmap.n_components
        acc = self._pending.setdefault(task.key, np.zeros(K))
        acc += np.bincount(components, minlength=K)

    def update(self, task: Task, feedback: TaskFeedback) -> None:
        """Besides the counts, a failed task's samples become failure evidence at their
        nodes (``failure_weight`` each, into ``s⁻``). Without it a task that times out with
        thousands of valid samples would look *more* promising after every failure and be
        chosen forever (a departure from the paper's formulas, which only count tags)."""
        seen = self._pending.pop(task.key, None)
        if not feedback.solved and seen is not None:
            m = task.manifold
            self.c_fail[m.foliation][m.coparam] += self.options.failure_weight * seen
        super().update(task, feedback)

    def edge_probabilities(self) -> NDArray[np.float64]:
        r = self.repmap
        sp, sm = [], []
        for i in range(r.n_foliations):
            a, b = mdp_node_scores(r.similarity[i], r.c_valid[i], r.c_obj[i], r.c_const[i],
                                   r.c_robot)
            sp.append(a)
            sm.append(b + r.similarity[i] @ self.c_fail[i])
        p = mdp_edge_probabilities(self._flat(sp), self._flat(sm), self.graph.edges)
        p[self.graph.is_inter] = 1.0
        return p

    def _value_iteration(self, p_entry: NDArray[np.float64], force: bool = False
                         ) -> NDArray[np.float64]:
        g, o = self.graph, self.options
        goal = self.repmap.goal_node
        has_out = np.diff(g.indptr) > 0
        starts = g.indptr[:-1][has_out]
        V = self.values.copy()
        V[goal] = o.goal_reward
        hops = self.hops[self.repmap.start_node]
        # warm-started from the previous values, but always enough sweeps for the reward to
        # travel from the goal to the start
        min_sweeps = int(hops) + 1 if np.isfinite(hops) else 0
        for sweep in range(max(o.sweeps, min_sweeps)):
            q = p_entry * (1.0 + V[g.indices])
            best = np.full(g.n_nodes, np.nan)
            best[has_out] = np.maximum.reduceat(q, starts)
            new = np.where(has_out, o.gamma * (np.nan_to_num(best) - 1.0), o.dead_end)
            new[goal] = o.goal_reward
            delta = float(np.abs(new - V).max())
            V = new
            if delta < o.tolerance and sweep >= min_sweeps and not force:
                break
        self.values = V
        return V

    def plan(self) -> TaskSequence:
        g = self.graph
        p_entry = self.edge_probabilities()[g.entry_edge]
        V = self._value_iteration(p_entry)
        for _ in range(self.options.extra_rounds):
            try:
                return g.sequence(self._greedy(p_entry, V))
            except NoTaskSequenceError:
                # not converged along the policy yet: sweep on, ignoring the tolerance
                V = self._value_iteration(p_entry, force=True)
        return g.sequence(self._greedy(p_entry, V))

    def _greedy(self, p_entry: NDArray[np.float64], V: NDArray[np.float64]) -> list[int]:
        g = self.graph
        hops = np.where(np.isfinite(self.hops), self.hops, 1e9)
        q = p_entry * (1.0 + V[g.indices]) - 1e-9 * hops[g.indices]
        start, goal = self.repmap.start_node, self.repmap.goal_node
        path, seen = [start], {start}
        while path[-1] != goal:
            n = path[-1]
            lo, hi = g.indptr[n], g.indptr[n + 1]
            if lo == hi:
                raise NoTaskSequenceError("the greedy policy reached a dead end")
            nxt = int(g.indices[lo + int(np.argmax(q[lo:hi]))])
            if nxt in seen:
                raise NoTaskSequenceError("the greedy policy loops (values have not reached "
                                          "the start; more sweeps may help)")
            seen.add(nxt)
            path.append(nxt)
        return path
