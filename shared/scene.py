"""Declarative scene description: obstacles, named supports and the manipulated object.

One description builds both the Coal collision world (:mod:`folifarm.shared.collision`) and
a SAPIEN physics scene (:mod:`folifarm.workers.sim.scene`). Frames: every pose is
``X_WorldShape`` (the shape's centre in the world frame, which is the robot base frame);
a box's ``size`` is its full extent (m); a cylinder's axis is its local z. The object's frame
is at the centre of its base, z along its axis (up when it stands).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import SceneError
from folifarm.shared.transforms import pose_from_xyz_rpy

SHAPE_KINDS = ("box", "cylinder", "sphere", "mesh")


@dataclass(frozen=True)
class Shape:
    """A primitive or mesh. ``size``: box full extents; ``radius``/``length``: cylinder;
    ``radius``: sphere; ``mesh``: file path with ``scale``."""

    kind: str
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0
    mesh: str = ""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True, eq=False)
class Obstacle:
    name: str
    shape: Shape
    X_WorldShape: NDArray[np.float64] = field(repr=False)


@dataclass(frozen=True)
class Support:
    """A horizontal surface objects can stand on: the top face of a box obstacle.

    ``height`` is the surface's world z (m); ``x_range``/``y_range`` its world extent.
    """

    name: str
    obstacle: str
    height: float
    x_range: tuple[float, float]
    y_range: tuple[float, float]

    def contains_xy(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (self.x_range[0] + margin <= x <= self.x_range[1] - margin
                and self.y_range[0] + margin <= y <= self.y_range[1] - margin)


class ObjectShapeKind(Enum):
    """The shape of the manipulated object (its tag in :class:`ManipulatedObject`)."""

    CYLINDER = "cylinder"
    BOX = "box"


@dataclass(frozen=True)
class CylinderGeometry:
    """An upright cylinder (a cup): ``radius`` and ``height`` in m, axis along object z."""

    radius: float
    height: float

    kind: ClassVar[ObjectShapeKind] = ObjectShapeKind.CYLINDER


@dataclass(frozen=True)
class BoxGeometry:
    """An upright box: full extents ``size`` (x, y, z) in m along the object frame's axes."""

    size: tuple[float, float, float]

    kind: ClassVar[ObjectShapeKind] = ObjectShapeKind.BOX


ObjectGeometry = CylinderGeometry | BoxGeometry


@dataclass(frozen=True)
class ManipulatedObject:
    """The held object, standing upright on its base. Frame: the centre of its base, z up
    (a cylinder's axis; a box's ``size[2]`` edge); a box's faces are normal to the frame's
    axes. The one collision shape of construction, the worker, verification, SAPIEN and the
    viewer is :attr:`shape` at :attr:`X_ObjectShape`."""

    name: str
    geometry: ObjectGeometry

    @staticmethod
    def cylinder(name: str, radius: float, height: float) -> ManipulatedObject:
        """An upright cylinder of ``radius`` and ``height`` (m)."""
        return ManipulatedObject(name, CylinderGeometry(float(radius), float(height)))

    @staticmethod
    def box(name: str, size: tuple[float, float, float]) -> ManipulatedObject:
        """An upright box of full extents ``size`` (m)."""
        return ManipulatedObject(name, BoxGeometry(tuple(float(v) for v in size)))  # type: ignore[arg-type]

    @property
    def kind(self) -> ObjectShapeKind:
        return self.geometry.kind

    @property
    def height(self) -> float:
        """Vertical extent (m) of the standing object."""
        g = self.geometry
        return g.height if isinstance(g, CylinderGeometry) else g.size[2]

    @property
    def radius(self) -> float:
        """A cylinder's radius (m); a box has none (:attr:`footprint_radius` is what
        placements use for either)."""
        g = self.geometry
        if not isinstance(g, CylinderGeometry):
            raise AttributeError("a box object has no radius (see footprint_radius, geometry)")
        return g.radius

    @property
    def footprint_radius(self) -> float:
        """Radius (m) of the circle about the base centre that holds the object's footprint
        under any yaw: a cylinder's radius, a box's half-diagonal (x, y). Placements and
        slides keep the base centre this far inside a support's edge."""
        g = self.geometry
        if isinstance(g, CylinderGeometry):
            return g.radius
        return float(np.hypot(g.size[0], g.size[1]) / 2.0)

    @property
    def shape(self) -> Shape:
        """The collision shape (centred at :attr:`X_ObjectShape`)."""
        g = self.geometry
        if isinstance(g, CylinderGeometry):
            return Shape(kind="cylinder", radius=g.radius, length=g.height)
        return Shape(kind="box", size=g.size)

    @property
    def X_ObjectShape(self) -> NDArray[np.float64]:
        """The collision shape's centre in the object (base) frame."""
        X = np.eye(4)
        X[2, 3] = self.height / 2.0
        return X

    def to_dict(self) -> dict[str, Any]:
        """Plain data: a cylinder in the original ``{name, radius, height}`` layout (so
        cylinder problems serialise as before), a box as ``{name, box: [x, y, z]}``."""
        g = self.geometry
        if isinstance(g, CylinderGeometry):
            return {"name": self.name, "radius": g.radius, "height": g.height}
        return {"name": self.name, "box": list(g.size)}


@dataclass(frozen=True)
class Scene:
    obstacles: tuple[Obstacle, ...]
    supports: tuple[Support, ...]
    object: ManipulatedObject

    def support(self, name: str, field_name: str = "support") -> Support:
        for s in self.supports:
            if s.name == name:
                return s
        known = ", ".join(s.name for s in self.supports) or "none"
        raise SceneError(field_name, f"support {name!r} does not exist (known: {known})")

    def obstacle(self, name: str) -> Obstacle:
        for o in self.obstacles:
            if o.name == name:
                return o
        raise SceneError("scene.obstacles", f"obstacle {name!r} does not exist")

    def to_dict(self) -> dict[str, Any]:
        """Plain data (the same layout :func:`scene_from_dict` reads)."""
        obstacles = []
        for o in self.obstacles:
            entry: dict[str, Any] = {"name": o.name, "pose": o.X_WorldShape.tolist()}
            s = o.shape
            if s.kind == "box":
                entry["box"] = list(s.size)
            elif s.kind == "cylinder":
                entry["cylinder"] = {"radius": s.radius, "length": s.length}
            elif s.kind == "sphere":
                entry["sphere"] = {"radius": s.radius}
            else:
                entry["mesh"] = {"file": s.mesh, "scale": list(s.scale)}
            obstacles.append(entry)
        return {
            "obstacles": obstacles,
            "supports": [{"name": s.name, "top_of": s.obstacle} for s in self.supports],
            "object": self.object.to_dict(),
        }


def _number(value: Any, field_name: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SceneError(field_name, f"expected a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise SceneError(field_name, "is NaN or inf")
    if positive and v <= 0:
        raise SceneError(field_name, f"must be positive, got {v}")
    return v


def _vector(value: Any, n: int, field_name: str, positive: bool = False) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or len(value) != n:
        raise SceneError(field_name, f"expected a list of {n} numbers, got {value!r}")
    return tuple(_number(v, f"{field_name}[{i}]", positive) for i, v in enumerate(value))


def _pose(entry: dict[str, Any], field_name: str) -> NDArray[np.float64]:
    if "pose" in entry:
        X = np.asarray(entry["pose"], dtype=float)
        if X.shape != (4, 4) or not np.all(np.isfinite(X)):
            raise SceneError(f"{field_name}.pose", "expected a finite 4x4 matrix")
        return X
    xyz = _vector(entry.get("xyz", [0.0, 0.0, 0.0]), 3, f"{field_name}.xyz")
    rpy = _vector(entry.get("rpy", [0.0, 0.0, 0.0]), 3, f"{field_name}.rpy")
    return pose_from_xyz_rpy(xyz, rpy)


def _shape(entry: dict[str, Any], field_name: str, base_dir: Path | None) -> Shape:
    kinds = [k for k in SHAPE_KINDS if k in entry]
    if len(kinds) != 1:
        raise SceneError(field_name, f"needs exactly one shape key of {', '.join(SHAPE_KINDS)}")
    kind = kinds[0]
    spec = entry[kind]
    f = f"{field_name}.{kind}"
    if kind == "box":
        return Shape(kind="box", size=_vector(spec, 3, f, positive=True))  # type: ignore[arg-type]
    if not isinstance(spec, dict):
        raise SceneError(f, "expected a mapping")
    if kind == "cylinder":
        return Shape(kind="cylinder", radius=_number(spec.get("radius"), f"{f}.radius", True),
                     length=_number(spec.get("length"), f"{f}.length", True))
    if kind == "sphere":
        return Shape(kind="sphere", radius=_number(spec.get("radius"), f"{f}.radius", True))
    path = spec.get("file")
    if not isinstance(path, str):
        raise SceneError(f"{f}.file", "expected a file path")
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.is_file():
        raise SceneError(f"{f}.file", f"mesh file {str(p)!r} does not exist")
    scale = _vector(spec.get("scale", [1.0, 1.0, 1.0]), 3, f"{f}.scale", positive=True)
    return Shape(kind="mesh", mesh=str(p), scale=scale)  # type: ignore[arg-type]


def _support_of(name: str, obstacle: Obstacle, field_name: str) -> Support:
    if obstacle.shape.kind != "box":
        raise SceneError(field_name, f"support {name!r} must lie on a box obstacle")
    X = obstacle.X_WorldShape
    R = X[:3, :3]
    if abs(R[2, 2] - 1.0) > 1e-6:
        raise SceneError(field_name, f"support {name!r}: its box must not be tilted")
    half = np.asarray(obstacle.shape.size) / 2.0
    corners = np.array([[sx * half[0], sy * half[1]] for sx in (-1, 1) for sy in (-1, 1)])
    xy = corners @ R[:2, :2].T + X[:2, 3]
    return Support(name=name, obstacle=obstacle.name, height=float(X[2, 3] + half[2]),
                   x_range=(float(xy[:, 0].min()), float(xy[:, 0].max())),
                   y_range=(float(xy[:, 1].min()), float(xy[:, 1].max())))


def scene_from_dict(raw: Any, field_name: str = "scene",
                    base_dir: Path | None = None) -> Scene:
    """Validate and build a :class:`Scene` from plain data (parsed YAML/JSON).

    Raises :class:`SceneError` naming the offending field.
    """
    if not isinstance(raw, dict):
        raise SceneError(field_name, "expected a mapping")
    obstacles: list[Obstacle] = []
    raw_obs = raw.get("obstacles", [])
    if not isinstance(raw_obs, list):
        raise SceneError(f"{field_name}.obstacles", "expected a list")
    for i, entry in enumerate(raw_obs):
        f = f"{field_name}.obstacles[{i}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise SceneError(f, "expected a mapping with a 'name'")
        if any(o.name == entry["name"] for o in obstacles):
            raise SceneError(f"{f}.name", f"duplicate obstacle name {entry['name']!r}")
        obstacles.append(Obstacle(entry["name"], _shape(entry, f, base_dir), _pose(entry, f)))
    supports: list[Support] = []
    raw_sup = raw.get("supports", [])
    if not isinstance(raw_sup, list):
        raise SceneError(f"{field_name}.supports", "expected a list")
    by_name = {o.name: o for o in obstacles}
    for i, entry in enumerate(raw_sup):
        f = f"{field_name}.supports[{i}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise SceneError(f, "expected a mapping with a 'name'")
        on = entry.get("top_of")
        if on not in by_name:
            raise SceneError(f"{f}.top_of", f"obstacle {on!r} does not exist")
        supports.append(_support_of(entry["name"], by_name[on], f))
    cup = object_from_dict(raw.get("object"), f"{field_name}.object")
    return Scene(tuple(obstacles), tuple(supports), cup)


def object_from_dict(obj: Any, field_name: str = "scene.object") -> ManipulatedObject:
    """The manipulated object from plain data: ``{name, radius, height}`` (a cylinder, the
    original form), ``{name, cylinder: {radius, height}}`` or ``{name, box: [x, y, z]}``
    (full extents, m). Raises :class:`SceneError` naming the field."""
    f = field_name
    if not isinstance(obj, dict):
        raise SceneError(f, "expected a mapping (name, and radius/height, cylinder or box)")
    name = str(obj.get("name", "cup"))
    forms = [k for k in ("cylinder", "box") if k in obj]
    if "radius" in obj or "height" in obj:
        forms.insert(0, "radius/height")
    if len(forms) > 1:
        raise SceneError(f, f"the object is both a {forms[0]} and a {forms[1]}: give one "
                         "shape (radius/height, cylinder or box)")
    extra = sorted(set(obj) - {"name", "radius", "height", "cylinder", "box"})
    if extra:
        raise SceneError(f"{f}.{extra[0]}",
                         "unknown key (allowed: name, radius, height, cylinder, box)")
    if "box" in obj:
        size = _vector(obj["box"], 3, f"{f}.box", positive=True)
        return ManipulatedObject.box(name, size)  # type: ignore[arg-type]
    spec, g = (obj["cylinder"], f"{f}.cylinder") if "cylinder" in obj else (obj, f)
    if not isinstance(spec, dict):
        raise SceneError(g, "expected a mapping (radius, height)")
    if g != f:
        bad = sorted(set(spec) - {"radius", "height"})
        if bad:
            raise SceneError(f"{g}.{bad[0]}", "unknown key (allowed: radius, height)")
    return ManipulatedObject.cylinder(name, _number(spec.get("radius"), f"{g}.radius", True),
                                      _number(spec.get("height"), f"{g}.height", True))


def load_scene(path: Path | str) -> Scene:
    """Read a scene description from a YAML (``.yaml``/``.yml``) or JSON file.

    The file holds the ``scene`` mapping of a problem file (obstacles, supports, object);
    relative mesh paths are resolved against the file's folder.
    """
    import json

    import yaml

    p = Path(path)
    try:
        text = p.read_text()
        raw = json.loads(text) if p.suffix == ".json" else yaml.safe_load(text)
    except OSError as exc:
        raise SceneError(str(p), f"cannot read scene file: {exc.strerror}") from exc
    except (ValueError, yaml.YAMLError) as exc:
        raise SceneError(str(p), f"not valid YAML/JSON: {exc}".splitlines()[0]) from exc
    return scene_from_dict(raw, "scene", base_dir=p.parent)
