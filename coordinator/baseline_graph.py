"""The directed-intersection graph of the baseline task planners (SPEC §5, "Baselines
without the RepMap"; paper Sec. II), as arrays.

Nodes: one per *directed* intersection — node ``2i`` is intersection ``i`` traversed
placement → grasp (it leaves the placement manifold and enters the grasp manifold), node
``2i + 1`` the same intersection grasp → placement — then ``start`` (enters the start
manifold) and ``goal`` (leaves the goal manifold). The reverse of node ``n < 2N`` is
``n ^ 1``.

Edges: ``a → b`` whenever ``a`` enters the manifold ``M`` that ``b`` leaves, ``b`` not the
reverse of ``a``; the edge is the task "move inside ``M`` from ``a``'s end to ``b``'s
start". So ``start`` links to every node out of the start manifold, every node into the
goal manifold links to ``goal``, and ``start → goal`` exists when the start and goal
manifolds coincide. Every edge knows its manifold (*cur*), the manifold before ``a``
(*prev*, ``-1`` for ``start``) and the manifold after ``b`` (*next*, ``-1`` for ``goal``).

Edges are stored sorted by ``(src, dst)``, so the edge index is the position in the CSR
adjacency's ``data`` (one weight array serves Dijkstra directly, no per-edge objects).

Similarity of two edges of one *shape* (cur, prev and next in the same three foliations;
``-1`` counts as a foliation of its own): ``S = S_cur · S_prev · S_next``, a missing
(start/goal) factor being 1. Intersection configurations are not compared.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from folifarm.coordinator.tasks import End, EndKind, Task, TaskSequence
from folifarm.shared.errors import FolifarmError
from folifarm.shared.problem import ManifoldRef, Problem

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BaselineGraph:
    """The SPEC §5 baseline graph of one problem; build it with :func:`build_baseline_graph`.

    Manifolds are numbered globally, ``gid = manifold_offset[foliation] + coparam``.
    Node arrays (``[n_nodes]``): ``node_src`` / ``node_dst`` the manifold left / entered
    (``-1`` for ``start``'s source and ``goal``'s destination), ``node_intersection`` the
    intersection index (``-1`` for start/goal). Edge arrays (``[n_edges]``, sorted by
    ``(edge_src, edge_dst)``): the two nodes, ``edge_cur`` / ``edge_prev`` / ``edge_next``
    global manifold ids (``-1`` where missing), ``edge_shape`` the shape id,
    ``edge_terminal`` whether the edge touches ``start`` or ``goal``.
    """

    problem: Problem = field(repr=False)
    n_intersections: int
    manifold_offset: IntArray = field(repr=False)
    manifold_foliation: IntArray = field(repr=False)
    manifold_coparam: IntArray = field(repr=False)
    node_src: IntArray = field(repr=False)
    node_dst: IntArray = field(repr=False)
    node_intersection: IntArray = field(repr=False)
    edge_src: IntArray = field(repr=False)
    edge_dst: IntArray = field(repr=False)
    edge_cur: IntArray = field(repr=False)
    edge_prev: IntArray = field(repr=False)
    edge_next: IntArray = field(repr=False)
    edge_shape: IntArray = field(repr=False)
    edge_terminal: NDArray[np.bool_] = field(repr=False)
    indptr: IntArray = field(repr=False)
    shape_members: tuple[IntArray, ...] = field(repr=False)

    # -- sizes and special nodes ----------------------------------------------------------
    @property
    def start_node(self) -> int:
        return 2 * self.n_intersections

    @property
    def goal_node(self) -> int:
        return 2 * self.n_intersections + 1

    @property
    def n_nodes(self) -> int:
        return 2 * self.n_intersections + 2

    @property
    def n_edges(self) -> int:
        return int(len(self.edge_src))

    @property
    def out_degree(self) -> IntArray:
        return np.diff(self.indptr)

    # -- adjacency ------------------------------------------------------------------------
    def adjacency(self, data: FloatArray) -> sp.csr_matrix:
        """``[n_nodes, n_nodes]`` CSR matrix with ``data[e]`` on edge ``e`` (``data`` is
        ``[n_edges]``, in edge order = CSR order). Zero entries stay stored."""
        data = np.asarray(data, dtype=np.float64)
        if data.shape != (self.n_edges,):
            raise ValueError(f"edge data must be [{self.n_edges}], got {data.shape}")
        return sp.csr_matrix((data, self.edge_dst, self.indptr),
                             shape=(self.n_nodes, self.n_nodes))

    def edge_index(self, src: IntArray, dst: IntArray) -> IntArray:
        """Edge indices of the node pairs ``src[k] → dst[k]`` (``KeyError`` if one is not an
        edge)."""
        src = np.asarray(src, dtype=np.int64)
        dst = np.asarray(dst, dtype=np.int64)
        out = np.empty(len(src), dtype=np.int64)
        for k, (a, b) in enumerate(zip(src, dst, strict=True)):
            lo, hi = self.indptr[a], self.indptr[a + 1]
            j = lo + int(np.searchsorted(self.edge_dst[lo:hi], b))
            if j >= hi or self.edge_dst[j] != b:
                raise KeyError((int(a), int(b)))
            out[k] = j
        return out

    # -- similarity -----------------------------------------------------------------------
    def similar_edges(self, edge: int) -> tuple[IntArray, FloatArray]:
        """The edges of ``edge``'s shape and their similarity ``S = S_cur·S_prev·S_next`` to
        it (SPEC §5), vectorised; ``edge`` itself is among them with ``S = 1``."""
        e = self._check_edge(edge)
        members = self.shape_members[int(self.edge_shape[e])]
        S = np.ones(len(members))
        for ids in (self.edge_cur, self.edge_prev, self.edge_next):
            g = int(ids[e])
            if g < 0:
                continue  # missing start/goal factor: 1 (same shape ⇒ missing for all)
            fol = int(self.manifold_foliation[g])
            sim = self.problem.foliations[fol].similarity
            S *= sim[self.manifold_coparam[g], self.manifold_coparam[ids[members]]]
        return members, S

    # -- tasks ----------------------------------------------------------------------------
    def manifold_ref(self, gid: int) -> ManifoldRef:
        return ManifoldRef(int(self.manifold_foliation[gid]), int(self.manifold_coparam[gid]))

    def node_end(self, node: int) -> End:
        """The :class:`End` a node stands for (start, goal or its intersection)."""
        if node == self.start_node:
            return End.start()
        if node == self.goal_node:
            return End.goal()
        return End.intersection(int(self.node_intersection[node]))

    def task(self, edge: int) -> Task:
        """Edge ``edge`` as a :class:`Task` (``handle = edge``)."""
        e = self._check_edge(edge)
        return Task(manifold=self.manifold_ref(int(self.edge_cur[e])),
                    start=self.node_end(int(self.edge_src[e])),
                    goal=self.node_end(int(self.edge_dst[e])), handle=e)

    def sequence(self, edges: IntArray) -> TaskSequence:
        """Consecutive edges (a start → goal walk) as a :class:`TaskSequence`."""
        return TaskSequence(tuple(self.task(int(e)) for e in edges))

    def path_edges(self, nodes: IntArray) -> IntArray:
        """The edges of a node path."""
        nodes = np.asarray(nodes, dtype=np.int64)
        return self.edge_index(nodes[:-1], nodes[1:])

    def check_task(self, task: Task) -> int:
        """The edge of ``task`` (its ``handle``), checked against the task's manifold/ends."""
        e = self._check_edge(task.handle)
        if (task.manifold != self.manifold_ref(int(self.edge_cur[e]))
                or task.start != self.node_end(int(self.edge_src[e]))
                or task.goal != self.node_end(int(self.edge_dst[e]))):
            raise FolifarmError(f"task {task} does not match baseline edge {e}")
        return e

    def _check_edge(self, edge: int) -> int:
        e = int(edge)
        if not 0 <= e < self.n_edges:
            raise FolifarmError(f"edge {e} is not in the baseline graph ({self.n_edges} edges)")
        return e


def _pairs_per_group(left_keys: IntArray, right_keys: IntArray,
                     n_groups: int) -> tuple[IntArray, IntArray]:
    """All ``(l, r)`` index pairs with ``left_keys[l] == right_keys[r]`` (keys in
    ``[0, n_groups)``, negative keys ignored), vectorised."""
    lk = np.where(left_keys >= 0, left_keys, n_groups)
    rk = np.where(right_keys >= 0, right_keys, n_groups)
    lo = np.argsort(lk, kind="stable")
    ro = np.argsort(rk, kind="stable")
    nl = np.bincount(lk, minlength=n_groups + 1)[:n_groups]
    nr = np.bincount(rk, minlength=n_groups + 1)[:n_groups]
    l_start = np.concatenate([[0], np.cumsum(nl)[:-1]])
    r_start = np.concatenate([[0], np.cumsum(nr)[:-1]])
    counts = nl * nr
    total = int(counts.sum())
    grp = np.repeat(np.arange(n_groups), counts)
    local = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    i = local // nr[grp]
    j = local % nr[grp]
    return lo[l_start[grp] + i], ro[r_start[grp] + j]


def build_baseline_graph(problem: Problem) -> BaselineGraph:
    """The SPEC §5 baseline graph of ``problem`` (vectorised; ~0.1 s on ``crossing``)."""
    n_fol = len(problem.foliations)
    sizes = np.array([f.n_manifolds for f in problem.foliations], dtype=np.int64)
    offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    n_man = int(sizes.sum())
    man_fol = np.repeat(np.arange(n_fol, dtype=np.int64), sizes)
    man_cop = np.arange(n_man, dtype=np.int64) - offset[man_fol]

    N = len(problem.intersections)
    refs = np.array([[it.placement.foliation, it.placement.coparam, it.grasp.foliation,
                      it.grasp.coparam] for it in problem.intersections],
                    dtype=np.int64).reshape(-1, 4)
    pl = offset[refs[:, 0]] + refs[:, 1]
    gr = offset[refs[:, 2]] + refs[:, 3]

    def gid(ref: ManifoldRef) -> int:
        return int(offset[ref.foliation] + ref.coparam)

    n_nodes = 2 * N + 2
    start, goal = 2 * N, 2 * N + 1
    node_src = np.empty(n_nodes, dtype=np.int64)
    node_dst = np.empty(n_nodes, dtype=np.int64)
    node_src[0:2 * N:2], node_dst[0:2 * N:2] = pl, gr
    node_src[1:2 * N:2], node_dst[1:2 * N:2] = gr, pl
    node_src[start], node_dst[start] = -1, gid(problem.start.manifold)
    node_src[goal], node_dst[goal] = gid(problem.goal.manifold), -1
    node_it = np.concatenate([np.repeat(np.arange(N, dtype=np.int64), 2), [-1, -1]])

    # a → b wherever a enters the manifold b leaves; drop b = reverse(a)
    a, b = _pairs_per_group(node_dst, node_src, n_man)
    keep = ~((a < 2 * N) & (b == (a ^ 1)))
    a, b = a[keep], b[keep]
    order = np.lexsort((b, a))
    a, b = a[order].astype(np.int64), b[order].astype(np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(a, minlength=n_nodes))]
                            ).astype(np.int64)

    cur = node_dst[a]
    prev = node_src[a]
    nxt = node_dst[b]
    fol_or_none = np.concatenate([man_fol, [-1]])  # index -1 → "missing"
    base = n_fol + 1
    key = ((fol_or_none[cur] + 1) * base + fol_or_none[prev] + 1) * base + fol_or_none[nxt] + 1
    _, shape = np.unique(key, return_inverse=True)
    shape = shape.reshape(-1).astype(np.int64)
    by_shape = np.argsort(shape, kind="stable")
    bounds = np.cumsum(np.bincount(shape, minlength=int(shape.max(initial=-1)) + 1))
    members = tuple(np.split(by_shape, bounds[:-1])) if len(shape) else ()
    terminal = (a == start) | (b == goal)

    return BaselineGraph(
        problem=problem, n_intersections=N, manifold_offset=offset,
        manifold_foliation=man_fol, manifold_coparam=man_cop, node_src=node_src,
        node_dst=node_dst, node_intersection=node_it, edge_src=a, edge_dst=b,
        edge_cur=cur, edge_prev=prev, edge_next=nxt, edge_shape=shape,
        edge_terminal=terminal, indptr=indptr, shape_members=members)


def check_sequence(problem: Problem, sequence: TaskSequence) -> None:
    """Raise :class:`FolifarmError` unless ``sequence`` is a valid start → goal walk:
    the first task starts at ``End.start()`` in the start manifold, the last ends at
    ``End.goal()`` in the goal manifold, and consecutive tasks meet at one intersection
    (task ``k``'s goal end is task ``k+1``'s start end, an intersection joining the two
    tasks' manifolds)."""
    tasks = sequence.tasks
    if not tasks:
        raise FolifarmError("empty task sequence")
    if tasks[0].start != End.start() or tasks[0].manifold != problem.start.manifold:
        raise FolifarmError(f"first task {tasks[0]} does not start at the start")
    if tasks[-1].goal != End.goal() or tasks[-1].manifold != problem.goal.manifold:
        raise FolifarmError(f"last task {tasks[-1]} does not end at the goal")
    for t, u in zip(tasks[:-1], tasks[1:], strict=True):
        if t.goal != u.start or t.goal.kind is not EndKind.INTERSECTION:
            raise FolifarmError(f"tasks {t} and {u} do not meet at an intersection")
        it = problem.intersections[t.goal.index]
        if {t.manifold, u.manifold} != {it.placement, it.grasp}:
            raise FolifarmError(f"intersection {t.goal.index} does not join {t.manifold} "
                                f"and {u.manifold}")
