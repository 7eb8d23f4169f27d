"""Placements of the object on a support (the co-parameters of placement foliations).

A placement is ``X_WorldObject``: the object stands upright (its z = world z) with its base
``lift`` m above the support surface, at (x, y) with a yaw. Grid placements keep only the
cells inside the support where the standing object is clear of every other obstacle.
"""

from __future__ import annotations

import coal
import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.construction.spec import PlacementSpec
from folifarm.shared.collision import coal_geometry
from folifarm.shared.errors import ProblemError
from folifarm.shared.scene import Scene
from folifarm.shared.transforms import make_pose, rot_z


def _transform(X: NDArray[np.float64]) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(X[:3, :3]), np.ascontiguousarray(X[:3, 3]))


def object_clear(scene: Scene, X_WorldObject: NDArray[np.float64], ignore: str,
                 margin: float = 0.005) -> bool:
    """Whether the standing object at ``X_WorldObject`` is clear of every obstacle other than
    ``ignore`` (its support), by at least ``margin`` m."""
    cup = scene.object
    cup_geom = coal_geometry(cup.shape)
    X_cup = _transform(X_WorldObject @ cup.X_ObjectShape)
    req = coal.CollisionRequest()
    req.security_margin = margin
    for o in scene.obstacles:
        if o.name == ignore:
            continue
        res = coal.CollisionResult()
        if coal.collide(cup_geom, X_cup, coal_geometry(o.shape), _transform(o.X_WorldShape),
                        req, res):
            return False
    return True


def placements(scene: Scene, spec: PlacementSpec, field: str) -> NDArray[np.float64]:
    """Every placement of ``spec`` as ``[n, 4, 4]`` ``X_WorldObject``; explicit poses are
    checked (an unusable one is an error: off the support, overhanging its edge, or in
    collision), grid cells are filtered (the same edge margin: the object's footprint radius,
    a cylinder's radius or a box's half-diagonal, as :func:`support_region` insets slides)."""
    support = scene.support(spec.support, f"{field}.support")
    z = support.height + spec.lift
    out = []
    r = scene.object.footprint_radius  # the footprint under any yaw, as the slide region
    for i, (x, y, yaw) in enumerate(spec.poses):
        X = make_pose((x, y, z), rot_z(yaw))
        if not support.contains_xy(x, y):
            raise ProblemError(f"{field}.poses[{i}].xy",
                               f"({x}, {y}) is not on support {support.name!r}")
        if not support.contains_xy(x, y, margin=r):
            inside = min(x - support.x_range[0], support.x_range[1] - x,
                         y - support.y_range[0], support.y_range[1] - y)
            raise ProblemError(f"{field}.poses[{i}].xy",
                               f"the object (footprint radius {r:g} m) at ({x}, {y}) overhangs "
                               f"support {support.name!r} by {(r - inside) * 1e3:.1f} mm; keep its "
                               f"centre at least {r:g} m inside the support's edge")
        if not object_clear(scene, X, support.obstacle):
            raise ProblemError(f"{field}.poses[{i}]", "the object collides with an obstacle there")
        out.append(X)
    if spec.grid is not None:
        x0, x1, y0, y1, sp = spec.grid
        for x in np.arange(x0, x1 + 1e-9, sp):
            for y in np.arange(y0, y1 + 1e-9, sp):
                X = make_pose((float(x), float(y), z))
                if support.contains_xy(x, y, margin=r) and object_clear(scene, X,
                                                                        support.obstacle):
                    out.append(X)
    if not out:
        raise ProblemError(field, "no usable placement")
    return np.stack(out)
