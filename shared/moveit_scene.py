"""MoveIt planning scenes and MotionBenchMaker requests (issue 11, item 3).

A MoveIt planning-scene YAML holds ``world.collision_objects[]``; each object has
``primitives`` (``type`` box: ``dimensions`` = full extents; cylinder: ``[height, radius]``;
sphere: ``[radius]``) with ``primitive_poses``, and/or ``meshes`` (inline ``vertices`` and
``triangles[].vertex_indices``) with ``mesh_poses``; poses are ``position`` (m) and
``orientation`` quaternions in **x, y, z, w** order; an object's optional ``pose`` composes
with (is applied before) its shapes' poses. The world frame is the robot's base frame.
Inline meshes are written once as OBJ files under ``meshes/`` of the folifarm cache folder
(named by their content hash) so that Coal can load them.

A MotionBenchMaker request gives ``start_state.joint_state`` (names and positions, the
finger joints included) and ``goal_constraints[0].joint_constraints``. The finger opening
is read from the start state (MotionBenchMaker: 0.065 m per finger, beyond the URDF's
0.04 m limit — a convention of that data set which the robot description honours); the arm
joints are checked against the model's limits by the caller (:func:`check_request`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import ConfigurationError, SceneError
from folifarm.shared.robot import Robot
from folifarm.shared.scene import ManipulatedObject, Obstacle, Scene, Shape
from folifarm.shared.sphere_model import cache_folder

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
# A MoveIt scene has no manipulated object; free-arm planning never uses this one.
NO_OBJECT = ManipulatedObject.cylinder("none", 0.01, 0.01)


def _read_yaml(path: Path | str) -> Any:
    import yaml

    p = Path(path)
    try:
        return yaml.safe_load(p.read_text())
    except OSError as exc:
        raise SceneError(str(p), f"cannot read: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise SceneError(str(p), f"not valid YAML: {exc}".splitlines()[0]) from exc


def _numbers(value: Any, n: int | None, field: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise SceneError(field, f"expected numbers, got {value!r}") from exc
    if (n is not None and arr.size != n) or not np.all(np.isfinite(arr)):
        raise SceneError(field, f"expected {n or 'some'} finite numbers, got {value!r}")
    return arr


def pose_from_moveit(entry: Any, field: str) -> NDArray[np.float64]:
    """4x4 pose of a MoveIt ``Pose`` mapping (position; orientation x, y, z, w)."""
    if not isinstance(entry, dict):
        raise SceneError(field, "expected a pose mapping (position, orientation)")
    from scipy.spatial.transform import Rotation

    X = np.eye(4)
    X[:3, 3] = _numbers(entry.get("position", [0, 0, 0]), 3, f"{field}.position")
    quat = _numbers(entry.get("orientation", [0, 0, 0, 1]), 4, f"{field}.orientation")
    if not 0.9 < np.linalg.norm(quat) < 1.1:
        raise SceneError(f"{field}.orientation", f"not a unit quaternion (x, y, z, w): {quat}")
    X[:3, :3] = Rotation.from_quat(quat / np.linalg.norm(quat)).as_matrix()  # x, y, z, w
    return X


def _primitive(entry: Any, field: str) -> Shape:
    if not isinstance(entry, dict):
        raise SceneError(field, "expected a mapping with type and dimensions")
    kind = str(entry.get("type", "")).lower()
    dims = entry.get("dimensions")
    if kind == "box":
        d = _numbers(dims, 3, f"{field}.dimensions")
        shape = Shape(kind="box", size=(float(d[0]), float(d[1]), float(d[2])))
    elif kind == "cylinder":
        d = _numbers(dims, 2, f"{field}.dimensions")  # [height, radius]
        shape = Shape(kind="cylinder", length=float(d[0]), radius=float(d[1]))
    elif kind == "sphere":
        d = _numbers(dims, 1, f"{field}.dimensions")
        shape = Shape(kind="sphere", radius=float(d[0]))
    else:
        raise SceneError(f"{field}.type", f"unsupported primitive {kind!r} "
                         "(box, cylinder, sphere)")
    if np.any(d <= 0):
        raise SceneError(f"{field}.dimensions", f"must be positive, got {list(d)}")
    return shape


def _mesh(entry: Any, field: str) -> Shape:
    if not isinstance(entry, dict):
        raise SceneError(field, "expected a mapping with vertices and triangles")
    V = _numbers(entry.get("vertices"), None, f"{field}.vertices").reshape(-1, 3)
    try:
        T = np.asarray([t["vertex_indices"] if isinstance(t, dict) else t
                        for t in entry.get("triangles") or []], dtype=np.int64)
    except (KeyError, TypeError, ValueError) as exc:
        raise SceneError(f"{field}.triangles", "expected vertex_indices triples") from exc
    if T.ndim != 2 or T.shape[1] != 3 or len(T) == 0 or T.min() < 0 or T.max() >= len(V):
        raise SceneError(f"{field}.triangles", "expected triples of valid vertex indices")
    text = "".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V.tolist())
    text += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in T.tolist())
    file = cache_folder() / "meshes" / f"{hashlib.sha256(text.encode()).hexdigest()[:20]}.obj"
    if not file.is_file():
        file.parent.mkdir(parents=True, exist_ok=True)
        file.write_text(text)
    return Shape(kind="mesh", mesh=str(file))


def scene_from_moveit(raw: Any, field: str = "scene") -> Scene:
    """A :class:`Scene` (obstacles only) from a parsed MoveIt planning scene; raises
    :class:`SceneError` naming the offending entry."""
    if not isinstance(raw, dict):
        raise SceneError(field, "expected a MoveIt planning scene mapping")
    world = raw.get("world") or {}
    objects = world.get("collision_objects") or [] if isinstance(world, dict) else None
    if not isinstance(objects, list):
        raise SceneError(f"{field}.world.collision_objects", "expected a list")
    obstacles: list[Obstacle] = []
    for i, obj in enumerate(objects):
        f = f"{field}.world.collision_objects[{i}]"
        if not isinstance(obj, dict):
            raise SceneError(f, "expected a mapping")
        name = str(obj.get("id") or f"object{i}")
        X_obj = pose_from_moveit(obj["pose"], f"{f}.pose") if "pose" in obj else np.eye(4)
        for key, pose_key, make in (("primitives", "primitive_poses", _primitive),
                                    ("meshes", "mesh_poses", _mesh)):
            shapes = obj.get(key) or []
            poses = obj.get(pose_key) or []
            if len(shapes) != len(poses):
                raise SceneError(f"{f}.{pose_key}", f"{len(shapes)} {key} but {len(poses)} poses")
            for k, (sh, po) in enumerate(zip(shapes, poses, strict=True)):
                shape = make(sh, f"{f}.{key}[{k}]")
                X = X_obj @ pose_from_moveit(po, f"{f}.{pose_key}[{k}]")
                label = name if len(shapes) == 1 and key == "primitives" else f"{name}/{key}{k}"
                obstacles.append(Obstacle(label, shape, X))
    return Scene(tuple(obstacles), (), NO_OBJECT)


def load_moveit_scene(path: Path | str) -> Scene:
    return scene_from_moveit(_read_yaml(path), str(path))


@dataclass(frozen=True)
class MbmRequest:
    """A joint-goal request: ``q_start``/``q_goal`` (rad, the 7 arm joints in order) and the
    finger opening of its start state (m per finger)."""

    name: str
    q_start: NDArray[np.float64]
    q_goal: NDArray[np.float64]
    finger_opening: float


def request_from_moveit(raw: Any, name: str = "request") -> MbmRequest:
    if not isinstance(raw, dict):
        raise ConfigurationError(f"{name}: expected a MoveIt motion plan request mapping")
    try:
        js = raw["start_state"]["joint_state"]
        pos = dict(zip(js["name"], js["position"], strict=True))
        goal = {c["joint_name"]: c["position"]
                for c in raw["goal_constraints"][0]["joint_constraints"]}
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name}: needs start_state.joint_state (name, position) and "
                                 "goal_constraints[0].joint_constraints") from exc
    missing = [j for j in ARM_JOINTS if j not in pos or j not in goal]
    if missing:
        raise ConfigurationError(f"{name}: arm joints missing from start or goal: {missing}")
    fingers = [float(pos[j]) for j in FINGER_JOINTS if j in pos]
    opening = fingers[0] if fingers else 0.04
    if len(set(fingers)) > 1:
        raise ConfigurationError(f"{name}: the two finger joints differ ({fingers})")
    return MbmRequest(name, np.array([float(pos[j]) for j in ARM_JOINTS]),
                      np.array([float(goal[j]) for j in ARM_JOINTS]), opening)


def load_mbm_request(path: Path | str) -> MbmRequest:
    p = Path(path)
    try:
        raw = _read_yaml(p)
    except SceneError as exc:
        raise ConfigurationError(str(exc)) from exc
    return request_from_moveit(raw, p.name)


def check_request(robot: Robot, request: MbmRequest) -> None:
    """Raise :class:`ConfigurationError` naming the joint, its value and the model's limit
    when the start or goal is outside the robot's joint limits."""
    for label, q in (("start", request.q_start), ("goal", request.q_goal)):
        low = q < robot.lower - 1e-9
        high = q > robot.upper + 1e-9
        if low.any() or high.any():
            parts = [f"{robot.joint_names[i]} = {q[i]:.4f} "
                     f"{'<' if low[i] else '>'} {'lower' if low[i] else 'upper'} limit "
                     f"{(robot.lower if low[i] else robot.upper)[i]:.4f}"
                     for i in np.flatnonzero(low | high)]
            raise ConfigurationError(f"{request.name}: {label} outside the model's joint "
                                     f"limits: {'; '.join(parts)}")
        robot.check_configuration(q, f"{request.name}.{label}", limits=False)
