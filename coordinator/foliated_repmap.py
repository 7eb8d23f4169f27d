"""The FoliatedRepMap of a problem: the roadmap copied into every manifold, joined by the
problem's intersections, with the experience counts of SPEC §5 (paper Sec. IV-B, IV-D).

Nodes ``n(i, θ, j)`` (foliation ``i``, co-parameter index ``θ``, component ``j``) are never
objects: node ids are the integers ``offset[i] + θ·K + j`` (``K`` components), and each
foliation's counts are ``[n_coparams, K]`` arrays, so a similarity-weighted sum over every
node of foliation ``i`` is the product ``similarity[i] @ C[i]``.

* Intra-manifold edges are the roadmap's ``K``-node graph, shared by every manifold
  (:meth:`FoliatedRepMap.intra_edges` expands them for one manifold on demand).
* Inter-manifold edges: one per problem intersection, from ``n(a, b, j1)`` to
  ``n(c, d, j2)``, ``j1``/``j2`` the components of the intersection motion's end in each
  manifold (SPEC §3.5; equal for a single-configuration intersection).
* Counts: ``c_valid[i]``, ``c_obj[i]``, ``c_const[i]`` ``[n_coparams_i, K]`` per foliation and
  ``c_robot`` ``[K]`` shared by all manifolds; :meth:`add_feedback` adds a motion planner's
  tagged samples (SPEC §4 tags) for one manifold.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.roadmap import Roadmap
from folifarm.shared.errors import FolifarmError
from folifarm.shared.problem import ManifoldRef, Problem
from folifarm.shared.tags import SampleTag


class RepMapError(FolifarmError):
    """A manifold, configuration batch or tag array does not fit the FoliatedRepMap."""


class FoliatedRepMap:
    """Roadmap × manifolds of one problem, with mutable experience counts."""

    def __init__(self, problem: Problem, roadmap: Roadmap) -> None:
        if problem.robot.name != roadmap.metadata.robot or (
                roadmap.metadata.joint_names
                and tuple(roadmap.metadata.joint_names) != problem.robot.arm_joints):
            raise RepMapError(f"problem robot {problem.robot.name!r} but roadmap robot "
                              f"{roadmap.metadata.robot!r} (joints "
                              f"{list(roadmap.metadata.joint_names)})")
        self.problem = problem
        self.roadmap = roadmap
        K = roadmap.n_components
        self.n_coparams = np.array([f.n_manifolds for f in problem.foliations], dtype=np.int64)
        #: first node id of each foliation, ``[n_foliations + 1]``
        self.node_offsets = np.concatenate([[0], np.cumsum(self.n_coparams * K)]).astype(
            np.int64)
        self.similarity: tuple[NDArray[np.float64], ...] = tuple(
            np.asarray(f.similarity, dtype=float) for f in problem.foliations)

        its = problem.intersections
        refs = np.array([[it.placement.foliation, it.placement.coparam, it.grasp.foliation,
                          it.grasp.coparam] for it in its], dtype=np.int64).reshape(-1, 4)
        ends = np.array([[it.q_placement, it.q_grasp] for it in its], dtype=float).reshape(
            -1, 2, roadmap.dof)
        comp = roadmap.lookup(ends.reshape(-1, roadmap.dof)).reshape(-1, 2) if len(its) else (
            np.zeros((0, 2), np.int64))
        #: components ``(j1, j2)`` of each intersection's ends, ``[n_intersections, 2]``
        self.inter_components = comp
        #: node ids ``(placement side, grasp side)`` of each inter-manifold edge
        self.inter_edges = np.stack([
            self.node_id(refs[:, 0], refs[:, 1], comp[:, 0]),
            self.node_id(refs[:, 2], refs[:, 3], comp[:, 1])], axis=1).reshape(-1, 2)

        self.start_node = int(self._endpoint_node(problem.start.manifold, problem.start.q))
        self.goal_node = int(self._endpoint_node(problem.goal.manifold, problem.goal.q))
        self.c_valid: tuple[NDArray[np.int64], ...] = ()
        self.c_obj: tuple[NDArray[np.int64], ...] = ()
        self.c_const: tuple[NDArray[np.int64], ...] = ()
        self.c_robot = np.zeros(K, dtype=np.int64)
        self.c_solved: tuple[NDArray[np.int64], ...] = ()
        self.reset_counts()

    # -- sizes ----------------------------------------------------------------------------
    @property
    def n_components(self) -> int:
        return self.roadmap.n_components

    @property
    def n_foliations(self) -> int:
        return int(len(self.n_coparams))

    @property
    def n_manifolds(self) -> int:
        return int(self.n_coparams.sum())

    @property
    def n_nodes(self) -> int:
        return int(self.node_offsets[-1])

    @property
    def n_intra_edges(self) -> int:
        """Intra-manifold edges over all manifolds (each manifold has the roadmap's)."""
        return self.roadmap.graph.n_edges * self.n_manifolds

    @property
    def n_inter_edges(self) -> int:
        return int(len(self.inter_edges))

    @property
    def n_edges(self) -> int:
        return self.n_intra_edges + self.n_inter_edges

    # -- node ids -------------------------------------------------------------------------
    def node_id(self, foliation: NDArray[np.int64] | int, coparam: NDArray[np.int64] | int,
                component: NDArray[np.int64] | int) -> NDArray[np.int64]:
        """Node id(s) of ``n(foliation, coparam, component)`` (vectorised, broadcasting)."""
        f = np.asarray(foliation, dtype=np.int64)
        t = np.asarray(coparam, dtype=np.int64)
        j = np.asarray(component, dtype=np.int64)
        if np.any((f < 0) | (f >= self.n_foliations)):
            raise RepMapError("foliation index out of range")
        if np.any((t < 0) | (t >= self.n_coparams[f])):
            raise RepMapError("co-parameter index out of range")
        if np.any((j < 0) | (j >= self.n_components)):
            raise RepMapError("component index out of range")
        return self.node_offsets[f] + t * self.n_components + j

    def node_parts(self, nodes: NDArray[np.int64]) -> tuple[NDArray[np.int64], ...]:
        """``(foliation, coparam, component)`` arrays of node ids ``nodes``."""
        n = np.asarray(nodes, dtype=np.int64)
        if np.any((n < 0) | (n >= self.n_nodes)):
            raise RepMapError("node id out of range")
        f = np.searchsorted(self.node_offsets, n, side="right") - 1
        local = n - self.node_offsets[f]
        return f, local // self.n_components, local % self.n_components

    def manifold_nodes(self, ref: ManifoldRef) -> NDArray[np.int64]:
        """The ``K`` node ids of manifold ``ref`` (component order)."""
        return self.node_id(ref.foliation, ref.coparam, np.arange(self.n_components))

    def intra_edges(self, ref: ManifoldRef) -> NDArray[np.int64]:
        """Intra-manifold edges of ``ref`` as node-id pairs ``[E, 2]`` (roadmap order)."""
        return self.manifold_nodes(ref)[self.roadmap.graph.edges]

    def _endpoint_node(self, ref: ManifoldRef, q: NDArray[np.float64]) -> int:
        return int(self.node_id(ref.foliation, ref.coparam, self.roadmap.lookup(q)[0]))

    # -- counts (SPEC §5) -----------------------------------------------------------------
    def reset_counts(self) -> None:
        """Zero every count."""
        K = self.n_components
        self.c_valid = tuple(np.zeros((n, K), dtype=np.int64) for n in self.n_coparams)
        self.c_obj = tuple(np.zeros((n, K), dtype=np.int64) for n in self.n_coparams)
        self.c_const = tuple(np.zeros((n, K), dtype=np.int64) for n in self.n_coparams)
        self.c_robot = np.zeros(K, dtype=np.int64)
        self.c_solved = tuple(np.zeros((n, K), dtype=np.int64) for n in self.n_coparams)

    def add_counts(self, ref: ManifoldRef, components: NDArray[np.int64],
                   tags: NDArray[np.uint8]) -> None:
        """Count samples of manifold ``ref`` already assigned to ``components``."""
        j = np.asarray(components, dtype=np.int64).reshape(-1)
        t = np.asarray(tags).reshape(-1)
        if len(j) != len(t):
            raise RepMapError(f"{len(j)} components but {len(t)} tags")
        if np.any((j < 0) | (j >= self.n_components)):
            raise RepMapError("component index out of range")
        if len(t) and (t.min() < 0 or t.max() > max(SampleTag)):
            raise RepMapError(f"unknown sample tag in {np.unique(t).tolist()}")
        self.node_id(ref.foliation, ref.coparam, 0)  # validates the manifold
        i, th = ref.foliation, ref.coparam
        np.add.at(self.c_valid[i][th], j[t == SampleTag.VALID], 1)
        np.add.at(self.c_obj[i][th], j[t == SampleTag.OBJECT_COLLISION], 1)
        np.add.at(self.c_const[i][th], j[t == SampleTag.CONSTRAINT_VIOLATION], 1)
        np.add.at(self.c_robot, j[t == SampleTag.ROBOT_ENV_COLLISION], 1)

    def add_feedback(self, ref: ManifoldRef, Q: NDArray[np.float64], tags: NDArray[np.uint8]
                     ) -> NDArray[np.int64]:
        """Add tagged samples ``Q`` [n, dof] planned in manifold ``ref``; returns their
        components. ``tags`` are :class:`~folifarm.shared.tags.SampleTag` values."""
        Q = np.asarray(Q, dtype=float).reshape(-1, self.roadmap.dof)
        comps = self.roadmap.lookup(Q) if len(Q) else np.zeros(0, dtype=np.int64)
        self.add_counts(ref, comps, tags)
        return comps

    def add_tag_counts(self, ref: ManifoldRef, counts: NDArray[np.int64]) -> None:
        """Add samples of manifold ``ref`` already classified and counted by a worker:
        ``counts[j, t]`` samples of component ``j`` with tag ``t`` (``[K, n_tags]``,
        :mod:`folifarm.shared.components`). Equals :meth:`add_feedback` of those samples."""
        c = np.asarray(counts)
        if c.shape != (self.n_components, len(SampleTag)):
            raise RepMapError(f"tag counts must be [{self.n_components}, {len(SampleTag)}], "
                              f"got {list(c.shape)}")
        if c.size and c.min() < 0:
            raise RepMapError("negative tag count")
        self.node_id(ref.foliation, ref.coparam, 0)  # validates the manifold
        i, th = ref.foliation, ref.coparam
        self.c_valid[i][th] += c[:, SampleTag.VALID]
        self.c_obj[i][th] += c[:, SampleTag.OBJECT_COLLISION]
        self.c_const[i][th] += c[:, SampleTag.CONSTRAINT_VIOLATION]
        self.c_robot += c[:, SampleTag.ROBOT_ENV_COLLISION]

    def add_solved(self, ref: ManifoldRef, components: NDArray[np.int64]) -> None:
        """Count a solved task of manifold ``ref`` through ``components`` (its section):
        motion planning found a path there, so the planners treat the intra-manifold edges
        between solved nodes of the same manifold as proven (not spread by similarity)."""
        j = np.unique(np.asarray(components, dtype=np.int64).reshape(-1))
        if np.any((j < 0) | (j >= self.n_components)):
            raise RepMapError("component index out of range")
        self.node_id(ref.foliation, ref.coparam, 0)  # validates the manifold
        self.c_solved[ref.foliation][ref.coparam, j] += 1

    def clear_solved(self, ref: ManifoldRef, components: NDArray[np.int64]) -> None:
        """A task of manifold ``ref`` through ``components`` failed: those nodes are no
        longer proven (a route proven once is kept only until it fails)."""
        j = np.unique(np.asarray(components, dtype=np.int64).reshape(-1))
        if np.any((j < 0) | (j >= self.n_components)):
            raise RepMapError("component index out of range")
        self.node_id(ref.foliation, ref.coparam, 0)  # validates the manifold
        self.c_solved[ref.foliation][ref.coparam, j] = 0

    def solved_nodes(self) -> NDArray[np.bool_]:
        """``[n_nodes]``: whether a solved task passed through each node."""
        return np.concatenate([c.reshape(-1) for c in self.c_solved]) > 0

    def total_counts(self) -> dict[SampleTag, int]:
        """Number of samples counted so far, per tag."""
        return {SampleTag.VALID: int(sum(c.sum() for c in self.c_valid)),
                SampleTag.OBJECT_COLLISION: int(sum(c.sum() for c in self.c_obj)),
                SampleTag.CONSTRAINT_VIOLATION: int(sum(c.sum() for c in self.c_const)),
                SampleTag.ROBOT_ENV_COLLISION: int(self.c_robot.sum())}
