"""Roadmap edges from component transitions along paths (SPEC §3.3)."""

from __future__ import annotations

import numpy as np

from folifarm.coordinator.roadmap_graph import build_graph, transition_counts


def test_transitions_count_paths_not_crossings() -> None:
    # path 0: 0 0 1 1 2 ; path 1: 0 1 0 1 (one path, one vote for {0,1}); path 2: 3 3
    labels = np.array([0, 0, 1, 1, 2, 0, 1, 0, 1, 3, 3])
    offsets = np.array([0, 5, 9, 11])
    pairs, counts = transition_counts(labels, offsets)
    np.testing.assert_array_equal(pairs, [[0, 1], [1, 2]])
    np.testing.assert_array_equal(counts, [2, 1])
    # path ends are not linked across paths: 2 (end of path 0) -> 0, 1 -> 3
    assert not any((p == [0, 2]).all() or (p == [1, 3]).all() for p in pairs)


def test_min_transitions_and_connectivity() -> None:
    labels = np.array([0, 1, 2, 0, 1, 3, 4, 4, 3])
    offsets = np.array([0, 3, 5, 7, 9])
    g1 = build_graph(labels, offsets, 6, min_transitions=1)
    np.testing.assert_array_equal(g1.edges, [[0, 1], [1, 2], [3, 4]])
    np.testing.assert_array_equal(g1.counts, [2, 1, 2])
    assert g1.largest_connected_fraction() == 3 / 6
    g2 = build_graph(labels, offsets, 6, min_transitions=2)
    np.testing.assert_array_equal(g2.edges, [[0, 1], [3, 4]])
    np.testing.assert_array_equal(g2.degree(), [1, 1, 0, 1, 1, 0])
    A = g1.adjacency().toarray()
    assert (A == A.T).all() and A[0, 1] == 2 and A[2, 1] == 1


def test_small_roadmap_graph_is_consistent(small) -> None:
    rm = small.built.roadmap
    g = rm.graph
    assert np.all(g.edges[:, 0] < g.edges[:, 1])
    assert len(np.unique(g.edges, axis=0)) == g.n_edges
    # independent recount: a Python loop over paths
    votes: dict[tuple[int, int], int] = {}
    for k in range(len(rm.path_offsets) - 1):
        lab = rm.labels[rm.path_offsets[k]:rm.path_offsets[k + 1]]
        seen = {(min(a, b), max(a, b)) for a, b in zip(lab[:-1], lab[1:], strict=True) if a != b}
        for e in seen:
            votes[e] = votes.get(e, 0) + 1
    assert {tuple(e): int(c) for e, c in zip(g.edges.tolist(), g.counts, strict=True)} == votes
    assert g.largest_connected_fraction() >= 0.8
