"""Side grasps of the object (the co-parameters of grasp foliations): around a cylinder's
axis, or closing on a box's parallel vertical faces.

A grasp is ``X_ObjectHand``: the robot's tool frame (midway between the pads, z the approach,
y the closing axis) in the object frame (origin at the centre of the object's base, z up
its axis). For approach yaw φ (direction from the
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

A mesh is grasped antipodally on its convex hull (its collision shape), :func:`mesh_grasps`:
for each height h of ``heights`` in turn, a seeded generator picks a point p₁ on the hull's
section at h (uniform along its outline) and a horizontal closing direction d within the
friction cone (half-angle ``atan(μ)``, :data:`FRICTION_COEFFICIENT`) of p₁'s inward normal;
the line from p₁ along d leaves the hull at p₂, and the pair is kept when d also lies within
the cone of p₂'s outward normal and ``|p₂ − p₁|`` fits the pads (:func:`pair_fits`). Each
kept pair gives the side grasps of the two approach yaws normal to d (the hand on either side
of the contact line) inside ``yaw_range_deg`` × ``pitches_deg``, with the tool origin at the
contacts' midpoint (``depth`` 0: the pads on the contacts) and tool y along ±d. ``count``
caps the grasps; the knobs are the cylinder's (heights: of the contact line; yaws: of the
approach; pitches: of the approach about the closing axis). Whether the open hand clears the
object elsewhere (the palm behind a contact line near the far side) is decided where the
robot is known: the grasp configuration of an intersection must then be free of the object
with the gripper included (:mod:`.intersections`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.scene import (
    BoxGeometry,
    CylinderGeometry,
    ManipulatedObject,
    MeshGeometry,
    convex_hull_2d,
)

DEFAULT_DEPTH_M = 0.012
BOX_SIDE_YAWS_DEG = (0.0, 90.0, 180.0, 270.0)  # approach yaws normal to a box's faces
#: Coulomb friction assumed between the pads and a mesh object: an antipodal pair's closing
#: line lies within atan(0.5) = 26.6° of both contact normals
FRICTION_COEFFICIENT = 0.5
MESH_GRASP_SEED = 0  # the sampler's default seed: a mesh's grasps depend on it and the knobs only
MESH_ATTEMPTS_PER_GRASP = 50  # contact-pair draws per requested grasp before giving up
MIN_MESH_GRASP_WIDTH = 0.002  # m: a shorter contact line is a hull edge grazed, not a pair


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
    """Distance (m) between the pads for half of it, ``finger_opening`` (m): the robot's
    ``gripper.opening_m`` is ``finger_gap(problem.finger_opening)`` (a Panda finger locked
    0.04 m from closed: 0.08 m in all)."""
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
    if isinstance(g, MeshGeometry):
        return mesh_grasps(g, count, heights, pitches_deg, yaw_range_deg, finger_opening,
                           clearance)
    assert isinstance(g, BoxGeometry)
    return box_grasps(g.size, count, heights, pitches_deg, yaw_range_deg, finger_opening,
                      clearance)


def _yaw_inside(yaw_deg: float, yaw_range_deg: tuple[float, float]) -> bool:
    lo, hi = yaw_range_deg
    return lo + (yaw_deg - lo) % 360.0 <= hi + 1e-9


def _hull_planes(mesh: MeshGeometry) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Outward unit normals ``[k, 3]`` and offsets ``[k]`` (n·x = b) of the hull's triangles."""
    T = mesh.hull_vertices[mesh.hull_faces]
    N = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    return N, (N * T[:, 0]).sum(axis=1)


def hull_section(mesh: MeshGeometry, height: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The outline of the hull's horizontal section at ``height`` (m): segments ``[s, 2, 3]``
    and the hull triangle each lies on ``[s]`` (edges crossing z = h counted half-open, so a
    vertex ring exactly at h yields the ring's own edges once)."""
    V, F = mesh.hull_vertices, mesh.hull_faces
    pts: list[list[NDArray[np.float64]]] = [[] for _ in range(len(F))]
    for a, b in ((0, 1), (1, 2), (2, 0)):
        za, zb = V[F[:, a], 2], V[F[:, b], 2]
        cross = ((za <= height) & (height < zb)) | ((zb <= height) & (height < za))
        for k in np.flatnonzero(cross):
            pa, pb = V[F[k, a]], V[F[k, b]]
            t = (height - pa[2]) / (pb[2] - pa[2])
            pts[k].append(pa + t * (pb - pa))
    seg = [(k, p) for k, p in enumerate(pts) if len(p) == 2]
    if not seg:
        return np.zeros((0, 2, 3)), np.zeros(0, dtype=np.int64)
    return (np.array([np.stack(p) for _, p in seg]),
            np.array([k for k, _ in seg], dtype=np.int64))


def section_width(mesh: MeshGeometry, height: float) -> float:
    """The narrowest width (m) of the hull's section at ``height`` over horizontal
    directions (``inf`` where there is no section)."""
    S, _ = hull_section(mesh, height)
    H = convex_hull_2d(S.reshape(-1, 3)[:, :2])
    if len(H) < 3:
        return float("inf")
    e = np.roll(H, -1, axis=0) - H
    n = np.column_stack([-e[:, 1], e[:, 0]]) / np.linalg.norm(e, axis=1, keepdims=True)
    proj = H @ n.T
    return float((proj.max(axis=0) - proj.min(axis=0)).min())


def mesh_grasps(mesh: MeshGeometry, count: int, heights: tuple[float, ...],
                pitches_deg: tuple[float, ...], yaw_range_deg: tuple[float, float],
                finger_opening: float, clearance: float, *,
                seed: int | np.random.Generator = MESH_GRASP_SEED,
                friction: float = FRICTION_COEFFICIENT) -> NDArray[np.float64]:
    """Antipodal grasps ``[n, 4, 4]`` (``X_ObjectHand``, n ≤ ``count``) of a mesh object on its
    convex hull, as the module docstring describes: contact pairs drawn by
    ``np.random.default_rng(seed)`` (or the generator given), heights in turn, at most
    :data:`MESH_ATTEMPTS_PER_GRASP` × ``count`` draws. Empty (``[0, 4, 4]``) when no pair
    fits the pads locked ``finger_opening`` m each with ``clearance`` (m)."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    N, b = _hull_planes(mesh)
    cos_cone = float(np.cos(np.arctan(friction)))
    half_angle = float(np.arctan(friction))
    sections = []
    for h in heights:
        S, tri = hull_section(mesh, float(h))
        length = np.linalg.norm(S[:, 1] - S[:, 0], axis=1) if len(S) else np.zeros(0)
        ok = length.sum() > 0
        sections.append((S, tri, length / length.sum() if ok else None))
    out: list[NDArray[np.float64]] = []
    for attempt in range(MESH_ATTEMPTS_PER_GRASP * count):
        if len(out) >= count:
            break
        h = float(heights[attempt % len(heights)])
        S, tri, p = sections[attempt % len(heights)]
        if p is None:
            continue
        k = int(rng.choice(len(S), p=p))
        p1 = S[k, 0] + rng.uniform() * (S[k, 1] - S[k, 0])
        n1 = N[tri[k]]
        d0 = -n1[:2] / max(float(np.linalg.norm(n1[:2])), 1e-12)
        a = rng.uniform(-half_angle, half_angle)
        d = np.array([np.cos(a) * d0[0] - np.sin(a) * d0[1],
                      np.sin(a) * d0[0] + np.cos(a) * d0[1], 0.0])
        if -(n1 @ d) < cos_cone:
            continue  # p1's facet is tilted: no horizontal line within its cone
        denom = N @ d
        ahead = denom > 1e-12
        t_all = np.full(len(N), np.inf)
        t_all[ahead] = (b[ahead] - N[ahead] @ p1) / denom[ahead]
        j = int(np.argmin(t_all))
        width = float(t_all[j])
        if (not np.isfinite(width) or width < MIN_MESH_GRASP_WIDTH or N[j] @ d < cos_cone
                or not pair_fits(width, finger_opening, clearance)):
            continue
        mid = p1 + 0.5 * width * d
        psi = float(np.rad2deg(np.arctan2(d[1], d[0])))
        for yaw in (psi + 90.0, psi - 90.0):
            if not _yaw_inside(yaw, yaw_range_deg):
                continue
            for pitch in pitches_deg:
                X = side_grasp(float(np.deg2rad(yaw)), float(np.deg2rad(pitch)), h, depth=0.0)
                X[:3, 3] = mid
                out.append(X)
    return np.stack(out[:count]) if out else np.zeros((0, 4, 4))


def mesh_grasp_refusal(obj: ManipulatedObject, grasp_specs: Sequence[tuple[str, Any]],
                       finger_opening: float, clearance: float) -> tuple[str, str] | None:
    """Why a mesh object has no grasp, as ``(field, message)``, or ``None`` (any other object,
    or grasps exist). ``grasp_specs``: ``(field, spec)`` per grasp foliation, ``spec`` with
    ``count``, ``heights``, ``pitches_deg`` and ``yaw_range_deg``. The object's field when
    every section at the foliation's heights is wider than the pads allow, the foliation's
    ``grasps`` field when the knobs leave no antipodal pair that fits."""
    g = obj.geometry
    if not isinstance(g, MeshGeometry):
        return None
    gap = finger_gap(finger_opening)
    for field, gs in grasp_specs:
        if len(mesh_grasps(g, gs.count, gs.heights, gs.pitches_deg, gs.yaw_range_deg,
                           finger_opening, clearance)):
            continue
        widths = [section_width(g, float(h)) for h in gs.heights]
        heights = ", ".join(f"{h:g}" for h in gs.heights)
        if not any(pair_fits(w, finger_opening, clearance) for w in widths):
            return "scene.object.mesh", (
                f"no grasp fits: at heights {heights} m the mesh is at least "
                f"{min(widths):.3g} m across, wider than the gripper's {gap:g} m opening "
                f"less {clearance:g} m clearance on each side")
        return field, (
            f"no grasp fits: no antipodal contact pair of the mesh's hull at heights "
            f"{heights} m (friction cone ±{np.rad2deg(np.arctan(FRICTION_COEFFICIENT)):.1f}°) "
            f"fits the gripper's {gap:g} m opening from an approach yaw in "
            f"{list(gs.yaw_range_deg)} deg")
    return None
