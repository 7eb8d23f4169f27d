"""Side grasps of the object (the co-parameters of grasp foliations): around a cylinder's
axis, or closing on a box's parallel vertical faces.

A grasp is ``X_ObjectHand``: the tool frame (``panda_hand_tcp``) in the object frame (origin
at the centre of the object's base, z up its axis). For approach yaw φ (direction from the
object's axis to the hand, around object z), pitch β (approach tilted downward by β) and
height h (m along the axis):

* tool z (approach) ``= −(cos β cos φ, cos β sin φ, sin β)``: toward the axis;
* tool y (finger closing axis) ``= (−sin φ, cos φ, 0)``: horizontal, tangent;
* tool x ``= y × z``; tool origin ``depth`` m short of the axis at height h (the axis sits
  slightly toward the finger tips, clear of the palm), so the pads close antipodally.

A box (full extents ``sx, sy, sz`` along object x, y, z) is grasped the same way from the
yaws of its face normals only (0°, 90°, 180°, 270°): the approach is then normal to a
vertical face and the fingers close along the other horizontal axis, onto the two faces
``sy`` apart (yaw 0°, 180°) or ``sx`` apart (yaw 90°, 270°). A face pair is used only when
its separation plus twice the construction clearance fits between the locked finger pads
(:func:`pair_fits`), so each pad clears its face by the clearance on the approach.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.scene import BoxGeometry, CylinderGeometry, ManipulatedObject

DEFAULT_DEPTH_M = 0.012
BOX_SIDE_YAWS_DEG = (0.0, 90.0, 180.0, 270.0)  # approach yaws normal to a box's faces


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


def finger_gap(finger_opening: float) -> float:
    """Distance (m) between the finger pads when each finger is locked ``finger_opening``
    (m) from closed: the Panda's fingers open 0.04 m each, 0.08 m in all."""
    return 2.0 * float(finger_opening)


def pair_fits(separation: float, finger_opening: float, clearance: float) -> bool:
    """Whether two parallel faces ``separation`` m apart fit between the pads with
    ``clearance`` (m) on each side."""
    return separation + 2.0 * clearance <= finger_gap(finger_opening) + 1e-12


def box_closing_separation(size: tuple[float, float, float], yaw_deg: float) -> float:
    """The separation (m) of the faces the fingers close on from side ``yaw_deg`` (a
    multiple of 90°): ``sy`` from 0°/180°, ``sx`` from 90°/270°."""
    return float(size[1] if round(yaw_deg / 90.0) % 2 == 0 else size[0])


def box_sides(size: tuple[float, float, float], yaw_range_deg: tuple[float, float],
              finger_opening: float, clearance: float) -> tuple[float, ...]:
    """The face-normal approach yaws (deg, of :data:`BOX_SIDE_YAWS_DEG`) inside
    ``yaw_range_deg`` (taken modulo 360°) whose closing face pair fits the gripper."""
    lo, hi = yaw_range_deg
    out = []
    for yaw in BOX_SIDE_YAWS_DEG:
        inside = lo + (yaw - lo) % 360.0 <= hi + 1e-9
        if inside and pair_fits(box_closing_separation(size, yaw), finger_opening, clearance):
            out.append(yaw)
    return tuple(out)


def box_grasps(size: tuple[float, float, float], count: int, heights: tuple[float, ...],
               pitches_deg: tuple[float, ...], yaw_range_deg: tuple[float, float],
               finger_opening: float, clearance: float) -> NDArray[np.float64]:
    """Grasps ``[n, 4, 4]`` of a box of full extents ``size`` (m): every fitting side of
    :func:`box_sides` × ``heights`` × pitches (as :func:`side_grasps` orders them), cut to
    ``count``. Empty (``[0, 4, 4]``) when no side fits."""
    sides = box_sides(size, yaw_range_deg, finger_opening, clearance)
    out = [side_grasp(float(np.deg2rad(yaw)), float(np.deg2rad(p)), float(h))
           for yaw in sides for h in heights for p in pitches_deg]
    return np.stack(out[:count]) if out else np.zeros((0, 4, 4))


def object_grasps(obj: ManipulatedObject, count: int, heights: tuple[float, ...],
                  pitches_deg: tuple[float, ...], yaw_range_deg: tuple[float, float],
                  finger_opening: float, clearance: float) -> NDArray[np.float64]:
    """The grasps of ``obj``: :func:`side_grasps` around a cylinder (the opening is not
    consulted: that is how cylinder problems were always built), :func:`box_grasps` on a
    box's face pairs that fit the pads locked ``finger_opening`` m each with ``clearance``."""
    g = obj.geometry
    if isinstance(g, CylinderGeometry):
        return side_grasps(count, heights, pitches_deg, yaw_range_deg)
    assert isinstance(g, BoxGeometry)
    return box_grasps(g.size, count, heights, pitches_deg, yaw_range_deg, finger_opening,
                      clearance)
