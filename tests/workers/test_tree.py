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
