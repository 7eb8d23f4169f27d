"""Rigid transforms as 4x4 homogeneous numpy arrays.

Naming: ``X_AB`` is the pose of frame B expressed in frame A, so
``X_WorldHand = X_WorldObject @ X_ObjectHand``. Quaternions are always in (w, x, y, z)
order when this module takes or returns one; positions are in metres, angles in radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Mat4 = NDArray[np.float64]


def rot_x(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy: ArrayLike) -> NDArray[np.float64]:
    """Roll-pitch-yaw (fixed axes x, then y, then z; URDF convention) to a rotation matrix."""
    r, p, y = np.asarray(rpy, dtype=float)
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def make_pose(xyz: ArrayLike = (0.0, 0.0, 0.0), rotation: ArrayLike | None = None) -> Mat4:
    """4x4 pose from a translation (m) and an optional 3x3 rotation."""
    X = np.eye(4)
    X[:3, 3] = np.asarray(xyz, dtype=float)
    if rotation is not None:
        X[:3, :3] = np.asarray(rotation, dtype=float)
    return X


def pose_from_xyz_rpy(xyz: ArrayLike, rpy: ArrayLike = (0.0, 0.0, 0.0)) -> Mat4:
    return make_pose(xyz, rpy_to_matrix(rpy))


def quat_wxyz_to_matrix(q_wxyz: ArrayLike) -> NDArray[np.float64]:
    w, x, y, z = np.asarray(q_wxyz, dtype=float) / np.linalg.norm(q_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_wxyz(R: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix to a unit quaternion (w, x, y, z) with w >= 0."""
    R = np.asarray(R, dtype=float)
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s,
                      (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.empty(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def inverse(X: Mat4) -> Mat4:
    Xi = np.eye(4)
    R = X[:3, :3]
    Xi[:3, :3] = R.T
    Xi[:3, 3] = -R.T @ X[:3, 3]
    return Xi


def rotation_angle(R_a: ArrayLike, R_b: ArrayLike) -> float:
    """Geodesic angle (rad) between two rotation matrices."""
    c = (np.trace(np.asarray(R_a).T @ np.asarray(R_b)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def translate(X: Mat4, offset_local: ArrayLike) -> Mat4:
    """Pose moved by ``offset_local`` expressed in its own frame."""
    Y = X.copy()
    Y[:3, 3] = X[:3, 3] + X[:3, :3] @ np.asarray(offset_local, dtype=float)
    return Y


def as_pose(value: ArrayLike, field: str = "pose") -> Mat4:
    """Validate and return a 4x4 homogeneous pose."""
    X = np.asarray(value, dtype=float)
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise ValueError(f"{field}: expected a finite 4x4 pose")
    R = X[:3, :3]
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError(f"{field}: rotation block is not a proper rotation")
    return X
