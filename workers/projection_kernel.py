"""Compiled (numba) damped-Newton projection onto a grasp manifold (issue 11, item 2).

The same algorithm as :meth:`ConstraintProjector.project_with_jacobian`
(:mod:`folifarm.workers.constraints`: residual ``R a − e_z`` plus the sliding height row
plus the yaw row ``b_y`` of a bounded heading (the slide region, an inequality, is only
checked), damped least-squares steps with the active
set at joint limits, step bound, clipping) with
the forward kinematics of :mod:`folifarm.shared.sphere_kernel` and the tool frame's
``LOCAL_WORLD_ALIGNED`` Jacobian written out for revolute joints: for an ancestor joint
``j`` of the tool, ``J_w[:, j] = R_j[:, axis_j]`` and ``J_v[:, j] = J_w[:, j] × (p_tool −
p_j)``. One call replaces ~5 Pinocchio round trips per Newton iteration; the results agree
with Pinocchio's to rounding (~1e-15).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from folifarm.shared.sphere_kernel import _fk


@njit(cache=True, nogil=True)
def _evaluate(q, kin_parent, kin_R, kin_t, kin_axis, kin_iq, ancestors, tool_joint, tR, tt,
              a, o, sliding, h, bx, yawed, oR, ot, r, J, aux, jacobian):
    """Fill ``r`` (and ``J`` when ``jacobian``) and ``aux`` = (``b_x``, the object's world
    x, y): the heading check needs the sign of ``b_x``, the region check the position."""
    _fk(q, kin_parent, kin_R, kin_t, kin_axis, kin_iq, oR, ot)
    j = tool_joint
    R = np.empty((3, 3))
    p = np.empty(3)
    for u in range(3):
        acc = ot[j, u]
        for v in range(3):
            acc += oR[j, u, v] * tt[v]
            s = 0.0
            for k in range(3):
                s += oR[j, u, k] * tR[k, v]
            R[u, v] = s
        p[u] = acc
    x = R[0, 0] * a[0] + R[0, 1] * a[1] + R[0, 2] * a[2]
    y = R[1, 0] * a[0] + R[1, 1] * a[1] + R[1, 2] * a[2]
    z = R[2, 0] * a[0] + R[2, 1] * a[1] + R[2, 2] * a[2]
    wx = R[0, 0] * o[0] + R[0, 1] * o[1] + R[0, 2] * o[2]
    wy = R[1, 0] * o[0] + R[1, 1] * o[1] + R[1, 2] * o[2]
    wz = R[2, 0] * o[0] + R[2, 1] * o[1] + R[2, 2] * o[2]
    b0 = R[0, 0] * bx[0] + R[0, 1] * bx[1] + R[0, 2] * bx[2]
    b1 = R[1, 0] * bx[0] + R[1, 1] * bx[1] + R[1, 2] * bx[2]
    b2 = R[2, 0] * bx[0] + R[2, 1] * bx[1] + R[2, 2] * bx[2]
    r[0] = x
    r[1] = y
    r[2] = z - 1.0
    iy = 3
    if sliding:
        r[3] = p[2] + wz - h
        iy = 4
    if yawed:
        r[iy] = b1
    aux[0] = b0
    aux[1] = p[0] + wx
    aux[2] = p[1] + wy
    if not jacobian:
        return
    J[:, :] = 0.0
    for jj in range(1, kin_parent.shape[0]):
        if not ancestors[jj]:
            continue
        ax = kin_axis[jj]
        w0 = oR[jj, 0, ax]
        w1 = oR[jj, 1, ax]
        w2 = oR[jj, 2, ax]
        d0 = p[0] - ot[jj, 0]
        d1 = p[1] - ot[jj, 1]
        vz = w0 * d1 - w1 * d0
        c = kin_iq[jj]
        # rows 0-2: ω × (R a); row 3: v_z + (ω × R o)_z
        J[0, c] = z * w1 - y * w2
        J[1, c] = -z * w0 + x * w2
        J[2, c] = y * w0 - x * w1
        if sliding:
            J[3, c] = vz + wy * w0 - wx * w1
        if yawed:  # (ω × b)_y
            J[iy, c] = b0 * w2 - b2 * w0


@njit(cache=True, nogil=True)
def _within(r, aux, sliding, yawed, region, bounded, cos_tol, height_tol, yaw_tan):
    """The constraint's own tolerances: tilt, height, heading (``b_x > 0`` and
    ``|b_y| ≤ tan(yaw_tolerance) b_x``), the object's base centre over ``region``."""
    b0 = aux[0]
    if r[2] + 1.0 < cos_tol:
        return False
    if bounded and not (region[0] <= aux[1] <= region[1] and region[2] <= aux[2] <= region[3]):
        return False
    if sliding and abs(r[3]) > height_tol:
        return False
    return not (yawed and (b0 <= 0.0 or abs(r[r.shape[0] - 1]) > yaw_tan * b0))


@njit(cache=True, nogil=True)
def _dls(J, r, lam2):
    """``Jᵀ (J Jᵀ + λ² I)⁻¹ r``."""
    m = J.shape[0]
    A = J @ J.T
    for i in range(m):
        A[i, i] += lam2
    return J.T @ np.linalg.solve(A, r)


@njit(cache=True, nogil=True)
def project(q0, kin_parent, kin_R, kin_t, kin_axis, kin_iq, ancestors, tool_joint, tR, tt,
            a, o, sliding, h, bx, yawed, region, bounded, lower, upper, tol, max_iterations,
            lam2, max_step, cos_tol, height_tol, yaw_tan):
    """``(q, converged, J, evaluations)``; ``J`` is meaningful only when converged."""
    nj = kin_parent.shape[0]
    m = 3 + int(sliding) + int(yawed)
    oR = np.empty((nj, 3, 3))
    ot = np.empty((nj, 3))
    r = np.zeros(m)
    aux = np.zeros(3)
    J = np.zeros((m, q0.shape[0]))
    q = np.minimum(np.maximum(q0.copy(), lower), upper)
    tol2 = tol * tol
    max_step2 = max_step * max_step
    evaluations = 0
    for _ in range(max_iterations):
        _evaluate(q, kin_parent, kin_R, kin_t, kin_axis, kin_iq, ancestors, tool_joint,
                  tR, tt, a, o, sliding, h, bx, yawed, oR, ot, r, J, aux, True)
        evaluations += 1
        if r @ r <= tol2:
            ok = _within(r, aux, sliding, yawed, region, bounded, cos_tol, height_tol, yaw_tan)
            return q, ok, J, evaluations
        dq = _dls(J, r, lam2)
        q_new = q - dq
        out = (q_new < lower) | (q_new > upper)
        if out.any():
            J2 = J.copy()
            for c in range(J2.shape[1]):
                if out[c]:
                    J2[:, c] = 0.0
            dq = _dls(J2, r, lam2)
            q_new = np.minimum(np.maximum(q - dq, lower), upper)
            dq = q - q_new
        n2 = dq @ dq
        if n2 > max_step2:
            q_new = np.minimum(np.maximum(q - dq * (max_step / np.sqrt(n2)), lower), upper)
        q = q_new
    _evaluate(q, kin_parent, kin_R, kin_t, kin_axis, kin_iq, ancestors, tool_joint, tR, tt,
              a, o, sliding, h, bx, yawed, oR, ot, r, J, aux, False)
    evaluations += 1
    ok = (r @ r <= tol2) and _within(r, aux, sliding, yawed, region, bounded, cos_tol,
                                     height_tol, yaw_tan)
    return q, ok, J, evaluations


@njit(cache=True, nogil=True)
def first_unsatisfied(Q, kin_parent, kin_R, kin_t, kin_axis, kin_iq, ancestors, tool_joint,
                      tR, tt, a, o, sliding, h, bx, yawed, region, bounded, cos_tol, height_tol,
                      yaw_tan):
    """Index of the first row of ``Q`` off the manifold (tilt beyond ``cos_tol``, height
    beyond ``height_tol`` when sliding, heading beyond ``atan(yaw_tan)`` when bounded), or
    -1 when every row satisfies the constraint (the object over ``region`` when bounded)."""
    nj = kin_parent.shape[0]
    oR = np.empty((nj, 3, 3))
    ot = np.empty((nj, 3))
    r = np.zeros(3 + int(sliding) + int(yawed))
    aux = np.zeros(3)
    J = np.zeros((1, 1))
    for i in range(Q.shape[0]):
        _evaluate(Q[i], kin_parent, kin_R, kin_t, kin_axis, kin_iq, ancestors, tool_joint,
                  tR, tt, a, o, sliding, h, bx, yawed, oR, ot, r, J, aux, False)
        if not _within(r, aux, sliding, yawed, region, bounded, cos_tol, height_tol, yaw_tan):
            return i
    return -1
