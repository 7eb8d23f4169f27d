"""A joint-space search tree with linear nearest-neighbour queries and subtree removal.

Nodes are rows of a preallocated ``[capacity, dof]`` array (rad) that doubles when full;
the nearest-neighbour scan over them is compiled (numba: one pass, no temporary arrays;
it was 37 % of the free-arm planner's time on MotionBenchMaker requests as NumPy).
Each node knows its parent and whether the edge to its parent has been checked densely (the
planner checks edges lazily, only on candidate solution paths); all of it lives in arrays,
no Python object per node (a parent's index is always below its children's, so a subtree is
one forward pass over the parent array). A removed subtree's rows are moved far away so
that :meth:`nearest` never returns them.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

_FAR = 1e6  # rad: where removed nodes are parked


@njit(cache=True, nogil=True)
def nearest_row(Q, n, q):
    """Index of the row of ``Q[:n]`` closest to ``q`` (squared L2; first of equals)."""
    best, arg = np.inf, 0
    m = q.shape[0]
    for i in range(n):
        s = 0.0
        for j in range(m):
            t = Q[i, j] - q[j]
            s += t * t
        if s < best:
            best, arg = s, i
    return arg


@njit(cache=True, nogil=True)
def subtree_mask(parent, alive, n, i):
    """Live nodes of ``[:n]`` in the subtree of node ``i`` (parents precede children)."""
    mask = np.zeros(n, dtype=np.bool_)
    mask[i] = True
    for k in range(i + 1, n):
        p = parent[k]
        if p >= 0 and mask[p] and alive[k]:
            mask[k] = True
    return mask


class Tree:
    """Rooted at ``root`` (``[dof]``, rad)."""

    def __init__(self, root: NDArray[np.float64], capacity: int = 1024) -> None:
        root = np.asarray(root, dtype=float)
        self.dof = root.size
        self.Q = np.full((capacity, self.dof), _FAR)
        self.parent = np.full(capacity, -1, dtype=np.int64)
        self.verified = np.zeros(capacity, dtype=bool)
        self.alive = np.zeros(capacity, dtype=bool)
        # Constraint Jacobian at a node, when the projection that made it gave one (the
        # planner's tangent steps start from it).
        self.jacobians: dict[int, NDArray[np.float64]] = {}
        self.Q[0] = root
        self.verified[0] = True
        self.alive[0] = True
        self.n = 1
        self.n_alive = 1

    def _grow(self) -> None:
        cap = 2 * len(self.Q)
        Q = np.full((cap, self.dof), _FAR)
        Q[:self.n] = self.Q[:self.n]
        self.Q = Q
        for name, fill in (("parent", -1), ("verified", False), ("alive", False)):
            old = getattr(self, name)
            new = np.full(cap, fill, dtype=old.dtype)
            new[:self.n] = old[:self.n]
            setattr(self, name, new)

    def add(self, q: NDArray[np.float64], parent: int, verified: bool = False,
            jacobian: NDArray[np.float64] | None = None) -> int:
        """Append ``q`` as a child of node ``parent`` (``jacobian``: the constraint's at
        ``q``, if known); returns its index."""
        if self.n == len(self.Q):
            self._grow()
        i = self.n
        self.Q[i] = q
        self.parent[i] = parent
        self.verified[i] = verified
        self.alive[i] = True
        if jacobian is not None:
            self.jacobians[i] = jacobian
        self.n += 1
        self.n_alive += 1
        return i

    def nearest(self, q: NDArray[np.float64]) -> int:
        """Index of the live node closest to ``q`` (joint-space L2)."""
        return int(nearest_row(self.Q, self.n, np.asarray(q, dtype=np.float64)))

    def add_chain(self, Q: NDArray[np.float64], parent: int) -> int:
        """Append the rows of ``Q`` ``[m, dof]`` as a chain below node ``parent`` (row 0 its
        child, row 1 row 0's, ...; no Jacobians: the free arm); returns the last index."""
        m = len(Q)
        while self.n + m > len(self.Q):
            self._grow()
        i = self.n
        idx = np.arange(i, i + m)
        self.Q[i:i + m] = Q
        self.parent[i] = parent
        self.parent[i + 1:i + m] = idx[:-1]
        self.verified[i:i + m] = False
        self.alive[i:i + m] = True
        self.n += m
        self.n_alive += m
        return i + m - 1

    def branch(self, i: int) -> list[int]:
        """Node indices from the root to node ``i``."""
        out = [i]
        while self.parent[i] >= 0:
            i = int(self.parent[i])
            out.append(i)
        out.reverse()
        return out

    def children(self, i: int) -> list[int]:
        """Live children of node ``i``."""
        return np.flatnonzero((self.parent[:self.n] == i) & self.alive[:self.n]).tolist()

    def remove_subtree(self, i: int) -> int:
        """Remove node ``i`` (not the root) and its descendants; returns how many (0 when
        ``i`` was already removed)."""
        if i == 0:
            raise ValueError("the root cannot be removed")
        if not self.alive[i]:
            return 0
        gone = np.flatnonzero(subtree_mask(self.parent, self.alive, self.n, i))
        self.alive[gone] = False
        self.Q[gone] = _FAR
        for k in gone.tolist():
            self.jacobians.pop(k, None)
        self.n_alive -= len(gone)
        return len(gone)
