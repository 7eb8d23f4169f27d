"""Roadmap edges between Gaussian components (SPEC §3.3; paper Sec. IV-B, Fig. 4 (2)).

Each dataset path visits a sequence of components (the component of each waypoint);
two consecutive waypoints in different components link those components. An undirected
edge ``{a, b}`` is kept when at least ``min_transitions`` distinct paths link ``a`` and ``b``;
that number of paths is the edge's ``count``. Everything is computed with array operations
over all paths at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components


@dataclass(frozen=True)
class ComponentGraph:
    """Undirected graph over ``n_components`` nodes. ``edges[e] = (a, b)`` with ``a < b``,
    sorted lexicographically; ``counts[e]``: number of dataset paths linking ``a`` and ``b``."""

    n_components: int
    edges: NDArray[np.int32] = field(repr=False)  # [E, 2]
    counts: NDArray[np.int32] = field(repr=False)  # [E]

    @property
    def n_edges(self) -> int:
        return int(len(self.edges))

    def adjacency(self) -> csr_matrix:
        """Symmetric ``[K, K]`` sparse matrix holding each edge's count (both directions)."""
        K = self.n_components
        a, b = self.edges[:, 0], self.edges[:, 1]
        data = np.concatenate([self.counts, self.counts]).astype(np.int64)
        return coo_matrix((data, (np.concatenate([a, b]), np.concatenate([b, a]))),
                          shape=(K, K)).tocsr()

    def component_labels(self) -> NDArray[np.int64]:
        """Connected-component index of every node, ``[K]``."""
        _, labels = connected_components(self.adjacency(), directed=False)
        return labels.astype(np.int64)

    def largest_connected_fraction(self) -> float:
        """Share of the nodes that lie in the largest connected component."""
        if self.n_components == 0:
            return 0.0
        return float(np.bincount(self.component_labels()).max() / self.n_components)

    def degree(self) -> NDArray[np.int64]:
        return np.bincount(self.edges.reshape(-1), minlength=self.n_components).astype(np.int64)


def transition_counts(labels: NDArray[np.int64], offsets: NDArray[np.int64]
                      ) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """Every unordered component pair linked by at least one path, and how many paths link it.

    ``labels[offsets[k]:offsets[k + 1]]`` are path ``k``'s waypoint components.
    Returns ``(pairs [E, 2] with a < b, counts [E])``, pairs sorted lexicographically.
    """
    labels = np.asarray(labels, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=np.int64)
    n = len(labels)
    path_of = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    if n < 2:
        return np.zeros((0, 2), np.int32), np.zeros(0, np.int32)
    same_path = path_of[1:] == path_of[:-1]
    a, b = labels[:-1], labels[1:]
    step = same_path & (a != b)
    lo, hi, p = np.minimum(a, b)[step], np.maximum(a, b)[step], path_of[1:][step]
    if len(lo) == 0:
        return np.zeros((0, 2), np.int32), np.zeros(0, np.int32)
    # One vote per (path, pair): a path crossing a border back and forth counts once.
    triples = np.unique(np.stack([lo, hi, p], axis=1), axis=0)
    pairs, counts = np.unique(triples[:, :2], axis=0, return_counts=True)
    return pairs.astype(np.int32), counts.astype(np.int32)


def build_graph(labels: NDArray[np.int64], offsets: NDArray[np.int64], n_components: int,
                min_transitions: int = 1) -> ComponentGraph:
    """The roadmap graph: pairs linked by at least ``min_transitions`` paths."""
    pairs, counts = transition_counts(labels, offsets)
    keep = counts >= min_transitions
    return ComponentGraph(int(n_components), pairs[keep], counts[keep])
