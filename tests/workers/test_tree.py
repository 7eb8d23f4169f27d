"""The search tree: nearest neighbours, branches, pruning."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.workers.tree import Tree


def test_nearest_branch_and_growth():
    t = Tree(np.zeros(3), capacity=2)
    a = t.add(np.array([1.0, 0, 0]), 0)
    b = t.add(np.array([2.0, 0, 0]), a)
    c = t.add(np.array([0, 1.0, 0]), 0)  # beyond the initial capacity
    assert t.n == 4 and t.nearest(np.array([1.9, 0.1, 0])) == b
    assert t.branch(b) == [0, a, b]
    assert t.nearest(np.array([0, 0.8, 0])) == c


def test_removed_subtree_is_never_nearest():
    t = Tree(np.zeros(2))
    a = t.add(np.array([1.0, 0]), 0)
    b = t.add(np.array([2.0, 0]), a)
    c = t.add(np.array([-1.0, 0]), 0)
    assert t.remove_subtree(a) == 2
    assert t.n_alive == 2
    assert not t.alive[a] and not t.alive[b]
    assert t.nearest(np.array([2.0, 0])) in (0, c)
    assert t.nearest(np.array([2.0, 0])) == 0
    with pytest.raises(ValueError):
        t.remove_subtree(0)


def test_compiled_nearest_matches_numpy_argmin():
    rng = np.random.default_rng(4)
    t = Tree(rng.uniform(-3, 3, 7), capacity=8)
    for _ in range(300):
        t.add(rng.uniform(-3, 3, 7), int(rng.integers(t.n)))
    q5 = t.Q[5].copy()
    t.remove_subtree(5)
    for q in rng.uniform(-3, 3, (50, 7)):
        d = t.Q[:t.n] - q
        assert t.nearest(q) == int(np.einsum("ij,ij->i", d, d).argmin())
    assert t.alive[t.nearest(q5)]  # a removed node is never the nearest


def test_add_chain_links_rows_in_order():
    t = Tree(np.zeros(2), capacity=2)
    a = t.add(np.array([1.0, 0]), 0)
    last = t.add_chain(np.array([[1.0, 1], [1.0, 2], [1.0, 3]]), a)  # grows past capacity
    assert t.n == 5 and last == 4 and t.n_alive == 5
    assert t.branch(last) == [0, a, 2, 3, 4]
    assert t.children(a) == [2] and t.children(2) == [3] and t.children(4) == []
    assert not t.verified[2:5].any() and t.alive[2:5].all()
    assert t.remove_subtree(3) == 2 and t.children(2) == [] and t.n_alive == 3


def test_subtree_removal_matches_a_reference_traversal():
    rng = np.random.default_rng(9)
    t = Tree(np.zeros(3))
    for _ in range(200):
        t.add(rng.normal(size=3), int(rng.integers(t.n)))
    kids = {k: [c for c in range(t.n) if t.parent[c] == k] for k in range(t.n)}
    for i in (7, 3, 150):
        expected, stack = [], [i]
        while stack:
            k = stack.pop()
            if t.alive[k]:
                expected.append(k)
                stack.extend(kids[k])
        assert t.remove_subtree(i) == len(expected)
        assert not t.alive[expected].any() and np.all(t.Q[expected] == 1e6)
    assert t.n_alive == int(t.alive[:t.n].sum())
    assert t.remove_subtree(7) == 0  # already gone
