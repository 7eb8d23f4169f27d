"""Declarative scene description: obstacles, named supports and the manipulated object.

One description builds both the Coal collision world (:mod:`folifarm.shared.collision`) and
a SAPIEN physics scene (:mod:`folifarm.workers.sim.scene`). Frames: every pose is
``X_WorldShape`` (the shape's centre in the world frame, which is the robot base frame);
a box's ``size`` is its full extent (m); a cylinder's axis is its local z. The object's frame
is at the centre of its base, z along its axis (up when it stands).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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


@dataclass(frozen=True)
class ManipulatedObject:
    """The held object: an upright cylinder (a cup). Radius and height in m."""

    name: str
    radius: float
    height: float

    @property
    def shape(self) -> Shape:
        return Shape(kind="cylinder", radius=self.radius, length=self.height)

    @property
    def X_ObjectShape(self) -> NDArray[np.float64]:
        """The cylinder's centre in the object (base) frame."""
        X = np.eye(4)
        X[2, 3] = self.height / 2.0
        return X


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
            "object": {"name": self.object.name, "radius": self.object.radius,
                       "height": self.object.height},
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
    obj = raw.get("object")
    f = f"{field_name}.object"
    if not isinstance(obj, dict):
        raise SceneError(f, "expected a mapping (name, radius, height)")
    cup = ManipulatedObject(name=str(obj.get("name", "cup")),
                            radius=_number(obj.get("radius"), f"{f}.radius", True),
                            height=_number(obj.get("height"), f"{f}.height", True))
    return Scene(tuple(obstacles), tuple(supports), cup)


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
