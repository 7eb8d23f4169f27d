"""Similarity of co-parameters within one foliation (SPEC §1).

``d`` combines the position distance of two poses (m) and their rotation angle scaled by
``length_per_radian`` (m/rad), ``d² = |Δp|² + (ℓ·Δθ)²``. Then
``S = (exp(−d²/2σ²) − exp(−dmax²/2σ²)) / (1 − exp(−dmax²/2σ²))``, ``dmax`` the largest
distance in the foliation, values below ``floor`` zeroed. ``S`` is symmetric, 1 on the
diagonal and in [0, 1].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

DEFAULT_SIGMA_M = 0.05
DEFAULT_LENGTH_PER_RADIAN = 0.05
DEFAULT_FLOOR = 1e-3


def pose_distances(poses: NDArray[np.float64],
                   length_per_radian: float = DEFAULT_LENGTH_PER_RADIAN) -> NDArray[np.float64]:
    """Pairwise distances of ``[n, 4, 4]`` poses, ``[n, n]`` (m)."""
    P = poses[:, :3, 3]
    dp2 = ((P[:, None, :] - P[None, :, :]) ** 2).sum(-1)
    R = poses[:, :3, :3]
    # trace(Ra^T Rb) for every pair, as one contraction
    tr = np.einsum("aij,bij->ab", R, R)
    ang = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
    return np.sqrt(dp2 + (length_per_radian * ang) ** 2)


def similarity_matrix(poses: NDArray[np.float64], sigma: float = DEFAULT_SIGMA_M,
                      length_per_radian: float = DEFAULT_LENGTH_PER_RADIAN,
                      floor: float = DEFAULT_FLOOR) -> NDArray[np.float64]:
    """The ``[n, n]`` similarity matrix of a foliation's co-parameters."""
    poses = np.asarray(poses, dtype=float)
    n = len(poses)
    if n == 0:
        return np.zeros((0, 0))
    d = pose_distances(poses, length_per_radian)
    dmax = float(d.max())
    if dmax <= 0.0:
        return np.ones((n, n))
    g = np.exp(-(d**2) / (2 * sigma**2))
    gmax = np.exp(-(dmax**2) / (2 * sigma**2))
    S = (g - gmax) / (1.0 - gmax)
    S[floor > S] = 0.0
    S = np.clip((S + S.T) / 2.0, 0.0, 1.0)
    np.fill_diagonal(S, 1.0)
    return S
