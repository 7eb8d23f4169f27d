"""Side grasps around a cylindrical object (the co-parameters of grasp foliations).

A grasp is ``X_ObjectHand``: the tool frame (``panda_hand_tcp``) in the object frame (origin
at the centre of the object's base, z up its axis). For approach yaw φ (direction from the
object's axis to the hand, around object z), pitch β (approach tilted downward by β) and
height h (m along the axis):

* tool z (approach) ``= −(cos β cos φ, cos β sin φ, sin β)``: toward the axis;
* tool y (finger closing axis) ``= (−sin φ, cos φ, 0)``: horizontal, tangent;
* tool x ``= y × z``; tool origin ``depth`` m short of the axis at height h (the axis sits
  slightly toward the finger tips, clear of the palm), so the pads close antipodally.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

DEFAULT_DEPTH_M = 0.012


def side_grasp(yaw: float, pitch: float, height: float,
               depth: float = DEFAULT_DEPTH_M) -> NDArray[np.float64]:
    """One grasp ``X_ObjectHand`` (angles in rad, height and depth in m)."""
    z = -np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
    y = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    x = np.cross(y, z)
    X = np.eye(4)
    X[:3, 0], X[:3, 1], X[:3, 2] = x, y, z
    X[:3, 3] = np.array([0.0, 0.0, height]) - depth * z
    return X


def side_grasps(count: int, heights: tuple[float, ...], pitches_deg: tuple[float, ...],
                yaw_range_deg: tuple[float, float] = (0.0, 360.0)) -> NDArray[np.float64]:
    """``count`` grasps ``[count, 4, 4]``: evenly spaced yaws × ``heights`` × pitches.

    The number of yaws is ``ceil(count / (len(heights) * len(pitches)))``; the list is cut
    to ``count``, interleaving heights and pitches so that a cut keeps every height.
    """
    per_yaw = len(heights) * len(pitches_deg)
    n_yaw = -(-count // per_yaw)
    lo, hi = np.deg2rad(yaw_range_deg)
    full_circle = np.isclose(hi - lo, 2 * np.pi)
    yaws = np.linspace(lo, hi, n_yaw, endpoint=not full_circle) if n_yaw > 1 else np.array([lo])
    out = [side_grasp(float(yaw), float(np.deg2rad(p)), float(h))
           for yaw in yaws for h in heights for p in pitches_deg]
    return np.stack(out[:count])
