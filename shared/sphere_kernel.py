"""Compiled (numba) batched forward kinematics and conservative sphere tests.

:func:`uncertain_pairs` takes a batch of configurations ``Q`` ``[n, nq]`` (rad) and
returns, per row and collision pair, 1 where the spheres cannot prove the pair free and 0
where they do. Tests are exact for the environment's primitives: the distance from a
sphere's centre to a solid box, solid cylinder (axis: local z) or sphere, compared with the
sphere's radius plus ``margin`` (the clearance plus a numerical allowance), and for two
spheres the distance of their centres against the sum of radii plus ``margin``. Each
geometry carries a bounding sphere of its spheres so that a far obstacle costs one test.

Forward kinematics: revolute joints about a local axis (``axis`` 0/1/2 = x/y/z), joint
``j``'s pose ``oMi[j] = oMi[parent[j]] · jointPlacement[j] · R_axis(q[iq[j]])`` with
joint 0 the world (identity). All arrays are float64/int64, world frame = robot base frame.
"""

from __future__ import annotations

import numpy as np
from numba import njit

BOX, CYLINDER, SPHERE = 0, 1, 2
_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


def chain_arrays(model) -> tuple[np.ndarray, ...] | None:
    """``(parent, jR, jt, axis, iq)`` of a Pinocchio model for :func:`_fk`, or ``None`` when
    a joint is not revolute about a local axis (then callers fall back to Pinocchio)."""
    nj = model.njoints
    parent = np.zeros(nj, dtype=np.int64)
    jR = np.zeros((nj, 3, 3))
    jt = np.zeros((nj, 3))
    axis = np.zeros(nj, dtype=np.int64)
    iq = np.zeros(nj, dtype=np.int64)
    jR[0] = np.eye(3)
    for j in range(1, nj):
        kind = model.joints[j].shortname()
        if kind not in _AXES:
            return None
        parent[j], axis[j], iq[j] = model.parents[j], _AXES[kind], model.joints[j].idx_q
        jR[j] = model.jointPlacements[j].rotation
        jt[j] = model.jointPlacements[j].translation
    return parent, jR, jt, axis, iq


@njit(cache=True, fastmath=False, nogil=True)
def _fk(q, parent, jR, jt, axis, iq, oR, ot):
    nj = parent.shape[0]
    for a in range(3):
        for b in range(3):
            oR[0, a, b] = 1.0 if a == b else 0.0
        ot[0, a] = 0.0
    for j in range(1, nj):
        c = np.cos(q[iq[j]])
        s = np.sin(q[iq[j]])
        p = parent[j]
        # Rl = jR[j] @ R_axis(q)
        Rl = np.empty((3, 3))
        ax = axis[j]
        for a in range(3):
            r0 = jR[j, a, 0]
            r1 = jR[j, a, 1]
            r2 = jR[j, a, 2]
            if ax == 2:
                Rl[a, 0] = r0 * c + r1 * s
                Rl[a, 1] = -r0 * s + r1 * c
                Rl[a, 2] = r2
            elif ax == 1:
                Rl[a, 0] = r0 * c - r2 * s
                Rl[a, 1] = r1
                Rl[a, 2] = r0 * s + r2 * c
            else:
                Rl[a, 0] = r0
                Rl[a, 1] = r1 * c + r2 * s
                Rl[a, 2] = -r1 * s + r2 * c
        for a in range(3):
            acc = ot[p, a]
            for b in range(3):
                acc += oR[p, a, b] * jt[j, b]
            ot[j, a] = acc
            for b in range(3):
                v = 0.0
                for k in range(3):
                    v += oR[p, a, k] * Rl[k, b]
                oR[j, a, b] = v


@njit(cache=True, nogil=True)
def _place(oR, ot, joint, local, out):
    for i in range(joint.shape[0]):
        j = joint[i]
        for a in range(3):
            out[i, a] = (ot[j, a] + oR[j, a, 0] * local[i, 0] + oR[j, a, 1] * local[i, 1]
                         + oR[j, a, 2] * local[i, 2])


@njit(cache=True, nogil=True)
def _obstacle_distance(kind, R, t, dims, x, y, z):
    """Distance from the point (world) to the solid obstacle (0 inside)."""
    dx = x - t[0]
    dy = y - t[1]
    dz = z - t[2]
    px = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
    py = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
    pz = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
    if kind == 0:
        ex = max(abs(px) - dims[0], 0.0)
        ey = max(abs(py) - dims[1], 0.0)
        ez = max(abs(pz) - dims[2], 0.0)
        return np.sqrt(ex * ex + ey * ey + ez * ez)
    if kind == 1:
        er = max(np.sqrt(px * px + py * py) - dims[0], 0.0)
        ez = max(abs(pz) - dims[1], 0.0)
        return np.sqrt(er * er + ez * ez)
    return max(np.sqrt(px * px + py * py + pz * pz) - dims[0], 0.0)


@njit(cache=True, nogil=True)
def uncertain_pairs(Q, parent, jR, jt, axis, iq,
                    s_joint, s_local, s_radius,
                    g_start, g_end, g_joint, g_local, g_radius,
                    o_kind, o_R, o_t, o_dims,
                    go_geom, go_obst, gg_a, gg_b, margin):
    """``[n, P]`` uint8: 1 where the spheres cannot prove pair ``p`` of row ``i`` of ``Q``
    farther apart than ``margin``; the geometry–obstacle pairs come first, then the
    geometry–geometry pairs."""
    n = Q.shape[0]
    nj = parent.shape[0]
    n_go = go_geom.shape[0]
    out = np.zeros((n, n_go + gg_a.shape[0]), dtype=np.uint8)
    oR = np.empty((nj, 3, 3))
    ot = np.empty((nj, 3))
    S = s_joint.shape[0]
    G = g_joint.shape[0]
    sw = np.empty((S, 3))
    gw = np.empty((G, 3))
    for i in range(n):
        _fk(Q[i], parent, jR, jt, axis, iq, oR, ot)
        _place(oR, ot, s_joint, s_local, sw)
        _place(oR, ot, g_joint, g_local, gw)
        for p in range(n_go):
            g = go_geom[p]
            o = go_obst[p]
            d = _obstacle_distance(o_kind[o], o_R[o], o_t[o], o_dims[o],
                                   gw[g, 0], gw[g, 1], gw[g, 2])
            if d > g_radius[g] + margin:
                continue
            for s in range(g_start[g], g_end[g]):
                d = _obstacle_distance(o_kind[o], o_R[o], o_t[o], o_dims[o],
                                       sw[s, 0], sw[s, 1], sw[s, 2])
                if d <= s_radius[s] + margin:
                    out[i, p] = 1
                    break
        for p in range(gg_a.shape[0]):
            a = gg_a[p]
            b = gg_b[p]
            dx = gw[a, 0] - gw[b, 0]
            dy = gw[a, 1] - gw[b, 1]
            dz = gw[a, 2] - gw[b, 2]
            rr = g_radius[a] + g_radius[b] + margin
            if dx * dx + dy * dy + dz * dz > rr * rr:
                continue
            # spheres of a that reach b's bounding sphere, each against b's spheres
            hit = False
            for s in range(g_start[a], g_end[a]):
                dx = sw[s, 0] - gw[b, 0]
                dy = sw[s, 1] - gw[b, 1]
                dz = sw[s, 2] - gw[b, 2]
                rr = s_radius[s] + g_radius[b] + margin
                if dx * dx + dy * dy + dz * dz > rr * rr:
                    continue
                for u in range(g_start[b], g_end[b]):
                    dx = sw[s, 0] - sw[u, 0]
                    dy = sw[s, 1] - sw[u, 1]
                    dz = sw[s, 2] - sw[u, 2]
                    rr = s_radius[s] + s_radius[u] + margin
                    if dx * dx + dy * dy + dz * dz <= rr * rr:
                        hit = True
                        break
                if hit:
                    break
            if hit:
                out[i, n_go + p] = 1
    return out


@njit(cache=True, nogil=True)
def uncertain_pairs_packed(Q, F, I, off, margin):
    """:func:`uncertain_pairs` with its arrays packed into one float64 array ``F`` and one
    int64 array ``I`` (see :func:`pack`): one call costs a few µs of dispatch instead of
    ~20 µs for 23 separate arrays."""
    nj = off[0]
    S = off[1]
    G = off[2]
    O = off[3]
    P = off[4]
    R = off[5]
    f = 0
    jR = F[f:f + 9 * nj].reshape((nj, 3, 3))
    f += 9 * nj
    jt = F[f:f + 3 * nj].reshape((nj, 3))
    f += 3 * nj
    s_local = F[f:f + 3 * S].reshape((S, 3))
    f += 3 * S
    s_radius = F[f:f + S]
    f += S
    g_local = F[f:f + 3 * G].reshape((G, 3))
    f += 3 * G
    g_radius = F[f:f + G]
    f += G
    o_R = F[f:f + 9 * O].reshape((O, 3, 3))
    f += 9 * O
    o_t = F[f:f + 3 * O].reshape((O, 3))
    f += 3 * O
    o_dims = F[f:f + 3 * O].reshape((O, 3))
    k = 0
    parent = I[k:k + nj]
    k += nj
    axis = I[k:k + nj]
    k += nj
    iq = I[k:k + nj]
    k += nj
    s_joint = I[k:k + S]
    k += S
    g_start = I[k:k + G]
    k += G
    g_end = I[k:k + G]
    k += G
    g_joint = I[k:k + G]
    k += G
    o_kind = I[k:k + O]
    k += O
    go_geom = I[k:k + P]
    k += P
    go_obst = I[k:k + P]
    k += P
    gg_a = I[k:k + R]
    k += R
    gg_b = I[k:k + R]
    return uncertain_pairs(Q, parent, jR, jt, axis, iq, s_joint, s_local, s_radius,
                           g_start, g_end, g_joint, g_local, g_radius, o_kind, o_R, o_t,
                           o_dims, go_geom, go_obst, gg_a, gg_b, margin)


def pack(parent, jR, jt, axis, iq, s_joint, s_local, s_radius, g_start, g_end, g_joint,
         g_local, g_radius, o_kind, o_R, o_t, o_dims, go_geom, go_obst, gg_a, gg_b):
    """``(F, I, off)`` for :func:`uncertain_pairs_packed` (same argument order as
    :func:`uncertain_pairs` without ``Q`` and ``margin``)."""
    F = np.concatenate([np.ravel(a).astype(np.float64) for a in
                        (jR, jt, s_local, s_radius, g_local, g_radius, o_R, o_t, o_dims)])
    I = np.concatenate([np.ravel(a).astype(np.int64) for a in
                        (parent, axis, iq, s_joint, g_start, g_end, g_joint, o_kind, go_geom,
                         go_obst, gg_a, gg_b)])
    off = np.array([len(parent), len(s_joint), len(g_joint), len(o_kind), len(go_geom),
                    len(gg_a)], dtype=np.int64)
    return F, I, off
