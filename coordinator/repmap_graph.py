"""The FoliatedRepMap as one sparse graph for the task planners (paper Sec. IV-C).

Edges: every manifold's copy of the roadmap's intra-manifold edges, and one inter-manifold
edge per distinct node pair joined by intersections (SPEC §3.5). The CSR structure is built
once; each replanning round only rewrites its ``data`` array (weights or probabilities), so
a round costs one vectorised score computation and one graph search.

A node path is turned into a :class:`TaskSequence` by splitting it at inter-manifold edges
(SPEC §5 "Task sequence"): each section is one task in its manifold, between the
intersections on its borders, with the section's components as its distribution list.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from folifarm.coordinator.foliated_repmap import FoliatedRepMap
from folifarm.coordinator.tasks import End, NoTaskSequenceError, Task, TaskSequence
from folifarm.shared.problem import FoliationKind, ManifoldRef


class RepMapGraph:
    """Directed CSR view (both directions of every undirected edge) of a FoliatedRepMap."""

    def __init__(self, repmap: FoliatedRepMap) -> None:
        self.repmap = repmap
        K = repmap.n_components
        base = np.asarray(repmap.roadmap.graph.edges, dtype=np.int64).reshape(-1, 2)
        offsets = np.concatenate([repmap.node_offsets[f] + t * K
                                  for f, n in enumerate(repmap.n_coparams)
                                  for t in [np.arange(n)]]) if repmap.n_manifolds else \
            np.zeros(0, np.int64)
        intra = (offsets[:, None, None] + base[None, :, :]).reshape(-1, 2)
        inter_all = np.sort(np.asarray(repmap.inter_edges, dtype=np.int64).reshape(-1, 2),
                            axis=1)
        inter, inverse = np.unique(inter_all, axis=0, return_inverse=True)
        #: intersections of each distinct inter-manifold node pair
        self.pair_intersections: list[NDArray[np.int64]] = [
            np.flatnonzero(inverse.reshape(-1) == k) for k in range(len(inter))]
        self.n_intra = len(intra)
        means = np.asarray(repmap.roadmap.components.means, dtype=np.float64)
        base_length = (np.linalg.norm(means[base[:, 0]] - means[base[:, 1]], axis=1)
                       if len(base) else np.zeros(0))
        #: joint-space length (rad, Euclidean between the two components' means) of every
        #: undirected edge; 0 for inter-manifold edges (an intersection's approach motion
        #: is checked when the problem is built)
        self.edge_length = np.concatenate([np.tile(base_length, len(offsets)),
                                           np.zeros(len(inter))])
        #: the undirected edge of every intersection (intersections of one node pair share it)
        self.intersection_edge = self.n_intra + np.asarray(inverse, dtype=np.int64).reshape(-1)
        #: undirected edges: intra first, then inter, ``[E, 2]``
        self.edges = np.concatenate([intra, inter]) if len(inter) else intra
        self.is_inter = np.zeros(len(self.edges), dtype=bool)
        self.is_inter[self.n_intra:] = True
        rows = np.concatenate([self.edges[:, 0], self.edges[:, 1]])
        cols = np.concatenate([self.edges[:, 1], self.edges[:, 0]])
        order = np.lexsort((cols, rows))
        #: directed entry k of the CSR is undirected edge ``entry_edge[k]``
        self.entry_edge = np.concatenate([np.arange(len(self.edges))] * 2)[order]
        self.indices = cols[order].astype(np.int32)
        self.rows = rows[order]
        self.indptr = np.searchsorted(self.rows, np.arange(repmap.n_nodes + 1)).astype(np.int32)
        #: the two node ids of every undirected edge, contiguous (fast gathers)
        self.edge_u = np.ascontiguousarray(self.edges[:, 0])
        self.edge_v = np.ascontiguousarray(self.edges[:, 1])
        #: ``row · n_nodes + column`` of every CSR entry (sorted): node pair → entry
        self._entry_key = self.rows.astype(np.int64) * repmap.n_nodes + self.indices
        self._matrix = csr_matrix((np.ones(len(self.indices)), self.indices, self.indptr),
                                  shape=(repmap.n_nodes, repmap.n_nodes))
        # inter edge lookup: (min node, max node) -> distinct pair index
        self._pair_index = {(int(a), int(b)): k for k, (a, b) in enumerate(inter)}
        self._rotation = np.zeros(len(inter), dtype=np.int64)
        self._base = base
        self._is_placement = np.array([f.kind is FoliationKind.PLACEMENT
                                       for f in repmap.problem.foliations], dtype=bool)

    @property
    def n_nodes(self) -> int:
        return self.repmap.n_nodes

    def path_edges(self, node_path: list[int]) -> NDArray[np.int64]:
        """Undirected edge ids of the steps of a node path (``KeyError`` if a step is not an
        edge)."""
        n = np.asarray(node_path, dtype=np.int64)
        key = n[:-1] * self.n_nodes + n[1:]
        k = np.searchsorted(self._entry_key, key)
        if np.any(k >= len(self._entry_key)) or np.any(self._entry_key[np.minimum(
                k, len(self._entry_key) - 1)] != key):
            raise KeyError("node path step is not an edge")
        return self.entry_edge[k]

    def shortest_path(self, costs: NDArray[np.float64], source: int, target: int,
                      hint: list[int] | None = None) -> tuple[list[int], NDArray[np.float64]]:
        """Shortest ``source → target`` node path under undirected edge ``costs`` (> 0) and
        the distances from ``source`` (``inf`` beyond the target's distance when ``hint``
        is given). ``hint``: any ``source → target`` path (e.g. the last round's); its cost
        bounds the search, which then settles only the nodes nearer than it (7× faster on
        ``crossing``). Raises :class:`NoTaskSequenceError` if ``target`` is unreachable."""
        limit = np.inf
        if hint is not None and len(hint) > 1 and hint[0] == source and hint[-1] == target:
            limit = float(costs[self.path_edges(hint)].sum()) * (1.0 + 1e-9) + 1e-12
        matrix = self.matrix(costs)
        dist, pred = dijkstra(matrix, directed=True, indices=source, return_predecessors=True,
                              limit=limit)
        if source != target and pred[target] < 0 and np.isfinite(limit):
            dist, pred = dijkstra(matrix, directed=True, indices=source,
                                  return_predecessors=True)
        if source != target and pred[target] < 0:
            raise NoTaskSequenceError("the goal node is not reachable from the start node")
        path = [target]
        while path[-1] != source:
            path.append(int(pred[path[-1]]))
        return path[::-1], dist

    def pair_sums(self, node_values: NDArray[np.float64]) -> NDArray[np.float64]:
        """``node_values[u] + node_values[v]`` of every undirected edge ``(u, v)``, ``[E]``
        (node values flat, ``[n_nodes]``)."""
        v = np.asarray(node_values, dtype=np.float64)
        out = np.take(v, self.edge_u)
        out += np.take(v, self.edge_v)
        return out

    def matrix(self, edge_values: NDArray[np.float64]) -> csr_matrix:
        """CSR matrix whose entry for every directed edge is its undirected edge's value.
        The structure is built once: the matrix returned is the same object each call, its
        ``data`` replaced (valid until the next call)."""
        self._matrix.data = np.take(np.asarray(edge_values, dtype=np.float64), self.entry_edge)
        return self._matrix

    def pair_of(self, a: int, b: int) -> int:
        return self._pair_index[(min(a, b), max(a, b))]

    def intersection_for(self, a: int, b: int) -> int:
        """The intersection used to cross between nodes ``a`` and ``b`` this round."""
        k = self.pair_of(a, b)
        its = self.pair_intersections[k]
        return int(its[self._rotation[k] % len(its)])

    def rotate(self, intersection: int) -> None:
        """Use the next intersection of the same node pair after a failure at this one."""
        a, b = sorted(int(x) for x in self.repmap.inter_edges[intersection])
        self._rotation[self.pair_of(a, b)] += 1

    def without_null_sections(self, node_path: list[int], costs: NDArray[np.float64],
                              evidence: NDArray[np.bool_]) -> list[int]:
        """``node_path`` without its *null sections*: a grasp section entered from a
        placement and left back into the same placement (the object is put down where it
        was picked up, so the re-grasp moved nothing) is replaced by the cheapest path
        (under ``costs``) inside that placement between the two intersections' nodes,
        unless that path crosses a node with ``evidence`` (flat ``[n_nodes]``: counted
        collisions or failed tasks there), i.e. unless the counts say the detour is needed.

        Why (issue 10 item 2, "no detours back through manifolds already left unless the
        counts say so"): the graph cannot tell that a re-grasp in place is no progress, and
        an untried roadmap hop inside the placement can cost more than the two intersection
        edges of such a detour (``mdp-repmap``: ``−log 0.5`` per untried hop against
        ``−2 log regrasp_probability``)."""
        path = [int(n) for n in node_path]
        K = self.repmap.n_components
        B = len(self._base)
        while True:
            f, t, _ = self.repmap.node_parts(np.asarray(path, dtype=np.int64))
            m = f * (1 << 32) + t
            bounds = [0, *(np.flatnonzero(m[1:] != m[:-1]) + 1).tolist(), len(path)]
            secs = list(zip(bounds[:-1], bounds[1:], strict=True))
            for i in range(1, len(secs) - 1):
                (a0, a1), (b0, _) = secs[i - 1], secs[i + 1]
                if m[a0] != m[b0] or not self._is_placement[f[a0]]:
                    continue
                first = path[a0] - path[a0] % K  # node of component 0 of the placement
                mi = first // K  # its manifold index: its intra edges are [mi B, (mi+1) B)
                g = csr_matrix((np.concatenate([costs[mi * B:(mi + 1) * B]] * 2),
                                (np.concatenate([self._base[:, 0], self._base[:, 1]]),
                                 np.concatenate([self._base[:, 1], self._base[:, 0]]))),
                               shape=(K, K))
                u, v = path[a1 - 1] - first, path[b0] - first
                _, pred = dijkstra(g, directed=True, indices=u, return_predecessors=True)
                if u != v and pred[v] < 0:
                    continue
                inside = [v]
                while inside[-1] != u:
                    inside.append(int(pred[inside[-1]]))
                inside = [first + x for x in inside[::-1]]
                if evidence[inside].any():
                    continue
                path = path[:a1 - 1] + inside + path[b0 + 1:]
                break
            else:
                return path

    def sequence(self, node_path: list[int]) -> TaskSequence:
        """Split a node path (start node … goal node) into tasks at inter-manifold edges."""
        if not node_path:
            raise NoTaskSequenceError("empty node path")
        parts = self.repmap.node_parts(np.asarray(node_path, dtype=np.int64))
        manifolds = [ManifoldRef(int(f), int(t)) for f, t in zip(parts[0], parts[1],
                                                                  strict=True)]
        comps = parts[2]
        tasks: list[Task] = []
        start_end = End.start()
        section = [0]
        for k in range(1, len(node_path)):
            if manifolds[k] == manifolds[k - 1]:
                section.append(k)
                continue
            it = self.intersection_for(node_path[k - 1], node_path[k])
            tasks.append(Task(manifolds[k - 1], start_end, End.intersection(it),
                              np.unique(comps[section])))
            start_end = End.intersection(it)
            section = [k]
        tasks.append(Task(manifolds[-1], start_end, End.goal(), np.unique(comps[section])))
        return TaskSequence(tuple(tasks))
