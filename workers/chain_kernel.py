"""Compiled (numba) projected extension steps with their sphere verdicts (issue 27).

One call of :func:`projected_chain` runs what the planner's constrained extension loop
(:meth:`~folifarm.workers.search.Search._extend`, and the shortcuts' steer) did one Python
round trip per step: a move of 0.9 step sizes along the manifold's tangent space at the
current configuration (``d − Jᵀ (J Jᵀ + λ² I)⁻¹ J d``, the constraint Jacobian ``J`` kept
from the projection that made it), the damped-Newton projection of
:mod:`folifarm.workers.projection_kernel`, the step-length and progress tests, and the
conservative sphere test of :mod:`folifarm.shared.sphere_kernel` on the new configuration,
repeated until the target is within a step, a step fails, or ``max_steps`` steps were made.

The kernel decides no collision: each step's row of uncertain pairs is returned with it and
the caller asks Coal about the rows that have any (**lazy within a chain**: later steps are
computed before Coal has confirmed an earlier one; the caller keeps the prefix up to the
first step Coal refuses, so the accepted steps and their tags are the sequential loop's).

Joint values in rad; step lengths L2 in joint space (rad); the world frame is the robot's
base frame. Arrays are packed (:func:`pack_projection`, :func:`~folifarm.shared.sphere_kernel.pack`)
so that a call's dispatch costs a few µs.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from folifarm.shared.sphere_kernel import uncertain_pairs_packed
from folifarm.workers.projection_kernel import project

REACHED, BLOCKED, LIMIT = 0, 1, 2  # why a chain stopped (see :func:`projected_chain`)


def pack_projection(compiled: tuple, lower: NDArray[np.float64], upper: NDArray[np.float64],
                    tolerance: float, max_iterations: int, lam2: float, max_step: float,
                    cos_tol: float, height_tol: float, yaw_tan: float
                    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """``(PF, PI)`` for :func:`projected_chain` from a
    :class:`~folifarm.workers.constraints.ConstraintProjector`'s compiled arguments
    (``_compiled``: kinematic chain, ancestors, tool joint, tool placement, constraint
    vectors, flags, region) and its projection options (rad, m)."""
    (_, _, _, _, _, ancestors, tool_joint, tR, tt, a, o, sliding, h, bx, yawed, region,
     bounded) = compiled
    PF = np.concatenate([np.ravel(tR), tt, a, o, [h], bx, region, lower, upper,
                         [tolerance, lam2, max_step, cos_tol, height_tol, yaw_tan]]
                        ).astype(np.float64)
    PI = np.concatenate([np.asarray(ancestors, np.int64),
                         [tool_joint, int(sliding), int(yawed), int(bounded),
                          max_iterations]]).astype(np.int64)
    return PF, PI


@njit(cache=True, nogil=True)
def tangent_step(J, s, lam2):
    """``s − Jᵀ (J Jᵀ + λ² I)⁻¹ J s`` (``lam2`` = λ²) by a written-out Cholesky
    factorisation of the ``m × m`` system (``m`` ≤ 5 rows)."""
    m, n = J.shape
    Js = np.zeros(m)
    for i in range(m):
        acc = 0.0
        for c in range(n):
            acc += J[i, c] * s[c]
        Js[i] = acc
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for c in range(n):
                acc += J[i, c] * J[j, c]
            if i == j:
                acc += lam2
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(acc) if i == j else acc / L[j, j]
    y = np.zeros(m)
    for i in range(m):
        acc = Js[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    x = np.zeros(m)
    for i in range(m - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, m):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]
    out = s.copy()
    for c in range(n):
        acc = 0.0
        for i in range(m):
            acc += J[i, c] * x[i]
        out[c] -= acc
    return out


@njit(cache=True, nogil=True)
def projected_chain(q0, J0, has_J, target, step, max_steps, max_uncertain, PF, PI, F, I,
                    off, margin, spheres, out_Q, out_J, out_U):
    """Projected steps from ``q0`` (on the manifold, Jacobian ``J0`` if ``has_J``) toward
    ``target``, written to ``out_Q[:n]`` (rad), their Jacobians to ``out_J[:n]`` and, when
    ``spheres``, their uncertain-pair rows to ``out_U[:n]`` (1: Coal must decide the pair;
    all ones when not ``spheres``). Returns ``(n, why, evaluations)``: ``why`` is
    ``REACHED`` (the last configuration, or ``q0`` when ``n == 0``, is within ``step`` of
    ``target``), ``BLOCKED`` (the next projection failed, landed more than ``step`` away or
    made no progress: that configuration is not returned) or ``LIMIT`` (``max_steps``
    steps, or the ``max_uncertain``-th row with an uncertain pair: Coal should decide it
    before more steps are spent beyond it); ``evaluations``: residual evaluations of the
    projections."""
    nj = off[0]
    f = 0
    jR = F[f:f + 9 * nj].reshape((nj, 3, 3))
    f += 9 * nj
    jt = F[f:f + 3 * nj].reshape((nj, 3))
    parent = I[0:nj]
    axis = I[nj:2 * nj]
    iq = I[2 * nj:3 * nj]
    dof = q0.shape[0]
    tR = PF[0:9].reshape((3, 3))
    tt = PF[9:12]
    a = PF[12:15]
    o = PF[15:18]
    h = PF[18]
    bx = PF[19:22]
    region = PF[22:26]
    lower = PF[26:26 + dof]
    upper = PF[26 + dof:26 + 2 * dof]
    g = 26 + 2 * dof
    tol, lam2, max_step = PF[g], PF[g + 1], PF[g + 2]
    cos_tol, height_tol, yaw_tan = PF[g + 3], PF[g + 4], PF[g + 5]
    ancestors = PI[0:nj] != 0
    tool_joint = PI[nj]
    sliding = PI[nj + 1] != 0
    yawed = PI[nj + 2] != 0
    bounded = PI[nj + 3] != 0
    max_iterations = PI[nj + 4]

    q = q0.copy()
    J = J0.copy()
    use_J = has_J
    d = target - q
    dist = np.sqrt(d @ d)
    evaluations = 0
    n = 0
    uncertain = 0
    Q1 = np.empty((1, dof))
    while n < max_steps:
        if dist <= step:
            return n, REACHED, evaluations
        s = d * (0.9 * step / dist)
        if use_J:
            t = tangent_step(J, s, lam2)
            nt = np.sqrt(t @ t)
            if nt > 1e-9:
                s = t * (0.9 * step / nt)
        q_new, ok, J_new, ev = project(q + s, parent, jR, jt, axis, iq, ancestors,
                                       tool_joint, tR, tt, a, o, sliding, h, bx, yawed,
                                       region, bounded, lower, upper, tol, max_iterations,
                                       lam2, max_step, cos_tol, height_tol, yaw_tan)
        evaluations += ev
        if not ok:
            return n, BLOCKED, evaluations
        dn = q_new - q
        if dn @ dn > step * step:
            return n, BLOCKED, evaluations
        d_new = target - q_new
        dist_new = np.sqrt(d_new @ d_new)
        if dist_new >= dist - 1e-9:
            return n, BLOCKED, evaluations
        out_Q[n] = q_new
        out_J[n] = J_new
        if spheres:
            Q1[0] = q_new
            row = uncertain_pairs_packed(Q1, F, I, off, margin)[0]
            out_U[n] = row
            if row.any():
                uncertain += 1
        else:
            out_U[n] = 1
            uncertain += 1
        n += 1
        q, d, dist, J, use_J = q_new, d_new, dist_new, J_new, True
        if uncertain >= max_uncertain:
            break
    return n, LIMIT, evaluations
