"""Declarative scene description: obstacles, named supports and the manipulated object.

One description builds both the Coal collision world (:mod:`folifarm.shared.collision`) and
a SAPIEN physics scene (:mod:`folifarm.workers.sim.scene`). Frames: every pose is
``X_WorldShape`` (the shape's centre in the world frame, which is the robot base frame);
a box's ``size`` is its full extent (m); a cylinder's axis is its local z. The object's frame
is at the centre of its base, z along its axis (up when it stands); a mesh object's at the
centre of its x/y bounding box at its lowest z.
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
    ``radius``: sphere; ``mesh``: file path with ``scale`` (obstacles); ``convex``: a solid
    convex polyhedron given by its ``points`` and outward triangles ``faces`` (indices into
    ``points``), the collision shape of a mesh object (:class:`MeshGeometry`)."""

    kind: str
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0
    mesh: str = ""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    points: tuple[tuple[float, float, float], ...] = field(default=(), repr=False)
    faces: tuple[tuple[int, int, int], ...] = field(default=(), repr=False)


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
    MESH = "mesh"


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


#: tolerance (m) of a mesh object's frame and of its resting face: vertices this close to the
#: lowest z lie on the face the mesh rests on
MESH_FLAT_TOLERANCE = 1e-5
#: the most vertices, and faces (coplanar triangles counted once), of a mesh object's convex
#: hull: PhysX cooks a convex mesh of at most 255 of each and simplifies a larger one, which
#: would make SAPIEN's shape differ from Coal's
MAX_HULL_VERTICES = 255
MAX_MESH_FACES = 200_000  # triangles of a mesh object (its vertices travel in problem bytes)


@dataclass(frozen=True, eq=False)
class MeshGeometry:
    """A watertight triangle mesh standing in its resting pose: ``vertices`` ``[n, 3]`` (m,
    in the object frame: origin at the centre of the mesh's x/y bounding box at its lowest
    z, so its base is at z = 0) and ``faces`` ``[m, 3]`` (vertex indices).

    Its collision shape, in construction, the worker's world, verification, SAPIEN, the
    viewer and the plots alike, is its **convex hull** (:attr:`hull_vertices`,
    :attr:`hull_faces`, outward triangles): a solid ``coal.Convex`` for Coal, a PhysX convex
    mesh cooked from the same vertices for SAPIEN. A concave object is so treated as its
    hull (a mug's handle hole is filled). It rests on the hull's face at z = 0 (normal -z),
    which :func:`mesh_geometry` checks is a face, not an edge or a point, under its centre of
    mass. Build it with :func:`mesh_geometry` (which checks all this and names the field);
    arrays are read-only, equality and hashing go by their content."""

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    hull_vertices: NDArray[np.float64] = field(init=False, repr=False)
    hull_faces: NDArray[np.int64] = field(init=False, repr=False)

    kind: ClassVar[ObjectShapeKind] = ObjectShapeKind.MESH

    def __post_init__(self) -> None:
        V = np.array(self.vertices, dtype=np.float64).reshape(-1, 3)
        F = np.array(self.faces, dtype=np.int64).reshape(-1, 3)
        HV, HF = convex_hull(V)
        for name, a in (("vertices", V), ("faces", F), ("hull_vertices", HV),
                        ("hull_faces", HF)):
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    @property
    def digest(self) -> str:
        """sha256 of the vertex and face arrays (little-endian float64 / int64)."""
        import hashlib

        h = hashlib.sha256(np.ascontiguousarray(self.vertices, "<f8").tobytes())
        h.update(np.ascontiguousarray(self.faces, "<i8").tobytes())
        return h.hexdigest()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MeshGeometry):
            return NotImplemented
        return (self.vertices.shape == other.vertices.shape
                and self.faces.shape == other.faces.shape
                and bool(np.array_equal(self.vertices, other.vertices))
                and bool(np.array_equal(self.faces, other.faces)))

    def __hash__(self) -> int:
        return hash(self.digest)

    @property
    def height(self) -> float:
        return float(self.vertices[:, 2].max())

    @property
    def footprint_radius(self) -> float:
        """The largest horizontal distance (m) of the hull from the frame's z axis."""
        return float(np.hypot(self.hull_vertices[:, 0], self.hull_vertices[:, 1]).max())

    @property
    def shape(self) -> Shape:
        """The convex hull as a :class:`Shape` (``convex``) centred at half the height, like
        the cylinder's and box's (:attr:`ManipulatedObject.X_ObjectShape`)."""
        P = self.hull_vertices - np.array([0.0, 0.0, self.height / 2.0])
        return Shape(kind="convex", points=tuple(map(tuple, P.tolist())),
                     faces=tuple(map(tuple, self.hull_faces.tolist())))


ObjectGeometry = CylinderGeometry | BoxGeometry | MeshGeometry


def convex_hull(V: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The convex hull of points ``V`` ``[n, 3]``: its vertices ``[h, 3]`` and outward
    triangles ``[k, 3]`` (trimesh's hull, qhull underneath). Raises ``ValueError`` for flat
    or degenerate points."""
    import trimesh

    if len(V) < 4:
        raise ValueError("fewer than 4 vertices")
    try:
        hull = trimesh.convex.convex_hull(V)
    except Exception as exc:  # qhull's QhullError for flat input, and the like
        raise ValueError(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from exc
    if not hull.is_volume or hull.volume <= 0.0:
        raise ValueError("its convex hull has no volume (the points are flat)")
    return np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)


@dataclass(frozen=True)
class ManipulatedObject:
    """The held object, standing upright on its base. Frame: the centre of its base, z up
    (a cylinder's axis; a box's ``size[2]`` edge; a mesh's vertical); a box's faces are
    normal to the frame's axes. The one collision shape of construction, the worker,
    verification, SAPIEN and the viewer is :attr:`shape` at :attr:`X_ObjectShape` (a mesh's:
    its convex hull)."""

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

    @staticmethod
    def mesh(name: str, vertices: Any, faces: Any) -> ManipulatedObject:
        """A mesh object from its ``vertices`` (m, already in the object frame) and
        ``faces``; checked as :func:`mesh_geometry` checks (``SceneError``)."""
        return ManipulatedObject(name, mesh_geometry(vertices, faces, "object.mesh"))

    @property
    def kind(self) -> ObjectShapeKind:
        return self.geometry.kind

    @property
    def height(self) -> float:
        """Vertical extent (m) of the standing object."""
        g = self.geometry
        if isinstance(g, CylinderGeometry | MeshGeometry):
            return g.height
        return g.size[2]

    @property
    def radius(self) -> float:
        """A cylinder's radius (m); a box or a mesh has none (:attr:`footprint_radius` is
        what placements use for any)."""
        g = self.geometry
        if not isinstance(g, CylinderGeometry):
            raise AttributeError(f"a {g.kind.value} object has no radius (see "
                                 "footprint_radius, geometry)")
        return g.radius

    @property
    def footprint_radius(self) -> float:
        """Radius (m) of the circle about the base centre that holds the object's footprint
        under any yaw: a cylinder's radius, a box's half-diagonal (x, y), a mesh hull's
        farthest vertex from the z axis. Placements and slides keep the base centre this far
        inside a support's edge."""
        g = self.geometry
        if isinstance(g, CylinderGeometry):
            return g.radius
        if isinstance(g, MeshGeometry):
            return g.footprint_radius
        return float(np.hypot(g.size[0], g.size[1]) / 2.0)

    @property
    def shape(self) -> Shape:
        """The collision shape (centred at :attr:`X_ObjectShape`)."""
        g = self.geometry
        if isinstance(g, CylinderGeometry):
            return Shape(kind="cylinder", radius=g.radius, length=g.height)
        if isinstance(g, MeshGeometry):
            return g.shape
        return Shape(kind="box", size=g.size)

    @property
    def content_digest(self) -> str:
        """What a problem's cache key adds for the object beyond the problem file's text:
        a mesh's :attr:`MeshGeometry.digest` (the file may change under the same path);
        ``""`` for a cylinder or a box, whose sizes are in the file."""
        g = self.geometry
        return g.digest if isinstance(g, MeshGeometry) else ""

    @property
    def X_ObjectShape(self) -> NDArray[np.float64]:
        """The collision shape's centre in the object (base) frame."""
        X = np.eye(4)
        X[2, 3] = self.height / 2.0
        return X

    def to_dict(self) -> dict[str, Any]:
        """Plain data: a cylinder in the original ``{name, radius, height}`` layout (so
        cylinder problems serialise as before), a box as ``{name, box: [x, y, z]}``, a mesh
        as ``{name, mesh: {vertices: [[x, y, z], ...], faces: [[i, j, k], ...]}}`` (the
        vertices in the object frame: what a problem carries to a farm, never a path)."""
        g = self.geometry
        if isinstance(g, CylinderGeometry):
            return {"name": self.name, "radius": g.radius, "height": g.height}
        if isinstance(g, MeshGeometry):
            return {"name": self.name, "mesh": {"vertices": g.vertices.tolist(),
                                                "faces": g.faces.tolist()}}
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
    cup = object_from_dict(raw.get("object"), f"{field_name}.object", base_dir)
    return Scene(tuple(obstacles), tuple(supports), cup)


def object_from_dict(obj: Any, field_name: str = "scene.object",
                     base_dir: Path | None = None) -> ManipulatedObject:
    """The manipulated object from plain data: ``{name, radius, height}`` (a cylinder, the
    original form), ``{name, cylinder: {radius, height}}``, ``{name, box: [x, y, z]}`` (full
    extents, m) or ``{name, mesh: {file, scale}}`` (a mesh file read with trimesh, relative
    to ``base_dir``; see :func:`load_mesh_file`) / ``{name, mesh: {vertices, faces}}`` (the
    mesh itself, in the object frame, as :meth:`ManipulatedObject.to_dict` writes it).
    Raises :class:`SceneError` naming the field."""
    f = field_name
    if not isinstance(obj, dict):
        raise SceneError(f, "expected a mapping (name, and radius/height, cylinder, box or "
                         "mesh)")
    name = str(obj.get("name", "cup"))
    forms = [k for k in ("cylinder", "box", "mesh") if k in obj]
    if "radius" in obj or "height" in obj:
        forms.insert(0, "radius/height")
    if len(forms) > 1:
        raise SceneError(f, f"the object is both a {forms[0]} and a {forms[1]}: give one "
                         "shape (radius/height, cylinder, box or mesh)")
    extra = sorted(set(obj) - {"name", "radius", "height", "cylinder", "box", "mesh"})
    if extra:
        raise SceneError(f"{f}.{extra[0]}",
                         "unknown key (allowed: name, radius, height, cylinder, box, mesh)")
    if "box" in obj:
        size = _vector(obj["box"], 3, f"{f}.box", positive=True)
        return ManipulatedObject.box(name, size)  # type: ignore[arg-type]
    if "mesh" in obj:
        return ManipulatedObject(name, _mesh_object(obj["mesh"], f"{f}.mesh", base_dir))
    spec, g = (obj["cylinder"], f"{f}.cylinder") if "cylinder" in obj else (obj, f)
    if not isinstance(spec, dict):
        raise SceneError(g, "expected a mapping (radius, height)")
    if g != f:
        bad = sorted(set(spec) - {"radius", "height"})
        if bad:
            raise SceneError(f"{g}.{bad[0]}", "unknown key (allowed: radius, height)")
    return ManipulatedObject.cylinder(name, _number(spec.get("radius"), f"{g}.radius", True),
                                      _number(spec.get("height"), f"{g}.height", True))


def _mesh_object(spec: Any, f: str, base_dir: Path | None) -> MeshGeometry:
    """``mesh: {file, scale}`` (read now) or ``mesh: {vertices, faces}`` (inline)."""
    if not isinstance(spec, dict):
        raise SceneError(f, "expected a mapping (file and scale, or vertices and faces)")
    if "file" in spec:
        bad = sorted(set(spec) - {"file", "scale"})
        if bad:
            raise SceneError(f"{f}.{bad[0]}", "unknown key (allowed: file, scale)")
        path = spec["file"]
        if not isinstance(path, str) or not path:
            raise SceneError(f"{f}.file", "expected a file path")
        scale_raw = spec.get("scale", 1.0)
        if isinstance(scale_raw, list | tuple):
            scale = _vector(scale_raw, 3, f"{f}.scale", positive=True)
        else:
            scale = (_number(scale_raw, f"{f}.scale", positive=True),) * 3
        p = Path(path)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        V, F = load_mesh_file(p, scale, f"{f}.file")  # type: ignore[arg-type]
        return mesh_geometry(V, F, f, in_object_frame=False)
    bad = sorted(set(spec) - {"vertices", "faces"})
    if bad or "vertices" not in spec or "faces" not in spec:
        key = f"{f}.{bad[0]}" if bad else f
        raise SceneError(key, "expected {file, scale} or {vertices, faces}")
    try:
        V = np.asarray(spec["vertices"], dtype=np.float64)
        F = np.asarray(spec["faces"])
    except (TypeError, ValueError) as exc:
        raise SceneError(f, f"vertices and faces must be numeric arrays: {exc}") from None
    if V.ndim != 2 or V.shape[1] != 3 or not np.all(np.isfinite(V)):
        raise SceneError(f"{f}.vertices", "expected a list of finite [x, y, z] (m)")
    if (F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer)
            or len(F) == 0 or F.min() < 0 or F.max() >= len(V)):
        raise SceneError(f"{f}.faces", f"expected a list of [i, j, k] vertex indices in "
                         f"[0, {len(V) - 1}]")
    return mesh_geometry(V, F, f)


def load_mesh_file(path: Path, scale: tuple[float, float, float], field_name: str
                   ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertices (m, scaled per axis) and triangles of the mesh file ``path`` (any format
    trimesh reads: STL, OBJ, PLY, OFF, GLB, ...; a scene's meshes are concatenated;
    duplicate vertices merged). Raises :class:`SceneError` naming ``field_name`` when the
    file is missing or unreadable."""
    import trimesh

    if not path.is_file():
        raise SceneError(field_name, f"mesh file {str(path)!r} does not exist")
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # trimesh raises many kinds for a broken file
        why = (str(exc).splitlines() or [""])[0][:200] or type(exc).__name__
        raise SceneError(field_name, f"cannot read mesh file {str(path)!r}: {why}") from None
    faces = getattr(mesh, "faces", None)
    if faces is None or len(faces) == 0:
        raise SceneError(field_name, f"cannot read mesh file {str(path)!r}: no triangles in "
                         "it (not a mesh file trimesh can parse, or an empty one)")
    V = np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(scale, dtype=np.float64)
    return V, np.asarray(faces, dtype=np.int64)


def mesh_geometry(vertices: Any, faces: Any, field_name: str, *,
                  in_object_frame: bool = True) -> MeshGeometry:
    """A checked :class:`MeshGeometry`. ``in_object_frame=False`` (a file's mesh) first
    moves the vertices so the origin is at the centre of their x/y bounding box at their
    lowest z; otherwise (inline vertices, as a problem carries them) they must already be
    so, within :data:`MESH_FLAT_TOLERANCE`. Refused, naming ``field_name``: a mesh that is
    not watertight (grasps are sampled on a closed surface; its inside, centre of mass and
    hull must be defined), one whose hull is flat or larger than PhysX keeps
    (:data:`MAX_HULL_VERTICES`), or one that does not rest on a face at its lowest z with
    its centre of mass over that face (give the file in its resting pose)."""
    import trimesh

    f = field_name
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    if len(F) > MAX_MESH_FACES:
        raise SceneError(f, f"{len(F)} triangles, more than the {MAX_MESH_FACES} a problem "
                         "may carry: decimate the mesh")
    lo, hi = V.min(axis=0), V.max(axis=0)
    origin = np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    if not in_object_frame:
        V = V - origin
    elif np.abs(origin).max() > MESH_FLAT_TOLERANCE:
        raise SceneError(f"{f}.vertices", "not in the object frame: the lowest z must be 0 "
                         "and the x/y bounding box centred on 0 (a file's mesh is moved so)")
    mesh = trimesh.Trimesh(V, F, process=False)
    if not mesh.is_watertight:
        open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        raise SceneError(f, (
            f"the mesh is not watertight ({open_edges} open edges, {len(F)} triangles): "
            "antipodal grasps are sampled on a closed surface and its centre of mass needs "
            "an inside; close its holes (e.g. trimesh.repair.fill_holes) or export a solid"))
    try:
        HV, HF = convex_hull(V)
    except ValueError as exc:
        raise SceneError(f, f"the mesh is flat or degenerate ({exc})") from None
    hull = trimesh.Trimesh(HV, HF, process=False)
    n_polygons = len(hull.facets) + len(HF) - sum(len(x) for x in hull.facets)
    if len(HV) > MAX_HULL_VERTICES or n_polygons > MAX_HULL_VERTICES:
        raise SceneError(f, (
            f"its convex hull (the object's collision shape) has {len(HV)} vertices and "
            f"{n_polygons} faces, more than the {MAX_HULL_VERTICES} of each that SAPIEN's "
            "PhysX keeps without simplifying it; decimate the mesh"))
    base = HV[HV[:, 2] <= MESH_FLAT_TOLERANCE][:, :2]
    area = _polygon_area(base)
    if area <= 1e-8:  # m²: 0.1 mm x 0.1 mm
        raise SceneError(f, (
            "the mesh does not rest on a face at its lowest z (only a point or an edge "
            "touches the support there): give the mesh in its resting pose, the face it "
            "stands on at the lowest z with its normal along -z"))
    com = np.asarray(mesh.center_mass, dtype=float) if mesh.is_volume else HV.mean(axis=0)
    if not _inside_polygon(com[:2], base):
        raise SceneError(f, (
            f"the mesh would tip over: its centre of mass (x, y = {com[0]:.4f}, "
            f"{com[1]:.4f} m in the object frame) is not over the face it rests on at its "
            "lowest z; give the mesh in its resting pose"))
    return MeshGeometry(V, F)


def convex_hull_2d(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """The convex hull of points ``P`` ``[n, 2]``, counter-clockwise (empty when degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    if len(P) < 3:
        return np.zeros((0, 2))
    try:
        h = ConvexHull(P)
    except (QhullError, ValueError):
        return np.zeros((0, 2))
    return P[h.vertices]


def _polygon_area(P: NDArray[np.float64]) -> float:
    H = convex_hull_2d(P)
    if len(H) < 3:
        return 0.0
    x, y = H[:, 0], H[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _inside_polygon(p: NDArray[np.float64], P: NDArray[np.float64]) -> bool:
    """Whether ``p`` lies inside (or on) the convex hull of ``P`` ``[n, 2]``."""
    H = convex_hull_2d(P)
    if len(H) < 3:
        return False
    e = np.roll(H, -1, axis=0) - H
    r = p - H
    return bool((e[:, 0] * r[:, 1] - e[:, 1] * r[:, 0] >= -1e-12).all())


def footprint_polygon(obj: ManipulatedObject) -> NDArray[np.float64]:
    """The object's top-view outline ``[k, 2]`` (m, object frame, counter-clockwise): a
    box's rectangle, a mesh hull's x/y convex hull; a cylinder's is its circle (a 64-gon)."""
    g = obj.geometry
    if isinstance(g, MeshGeometry):
        return convex_hull_2d(g.hull_vertices[:, :2])
    if isinstance(g, BoxGeometry):
        hx, hy = g.size[0] / 2.0, g.size[1] / 2.0
        return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    a = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    return g.radius * np.column_stack([np.cos(a), np.sin(a)])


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
