"""What the plan viewer draws: meshes, obstacles and per-frame poses of a timed plan.

Frames: world = the robot's base frame, z up, metres. Poses go to the page as position +
quaternion (x, y, z, qx, qy, qz, qw; three.js order). The robot is the problem's
(:class:`~folifarm.shared.robot_description.RobotDescription`, loaded by
:func:`~folifarm.shared.robot.load_robot`): its URDF's visual meshes (STL, DAE, OBJ: the
files the URDF names, loaded by Pinocchio/Coal's mesh loader at view time, never downloaded),
its URDF primitives and a parametric jaw's boxes (as triangle meshes made by ``trimesh``),
each placed at its link's pose by Pinocchio's forward kinematics over the plan. Every task is
timed with TOPP-RA (:mod:`folifarm.shared.timing`) under the robot's limits exactly as
``folifarm validate`` times it, and the cup follows the plan kinematically (standing at the
task's ``X_WorldObject``, or held at ``X_ObjectHand`` during grasp tasks). Locked joints
(the Panda's fingers) are drawn at the plan's values (its ``fixed_joints``, else the
description's); the fingers at ``finger_opening`` where one is given.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.plan_file import Plan, PlanError, StepKind
from folifarm.shared.robot import MAX_FINGER_OPENING_M, Robot, load_robot
from folifarm.shared.robot_description import GripperKind, RobotDescription
from folifarm.shared.scene import ManipulatedObject, Scene
from folifarm.shared.timing import TimingOptions, limits_of, task_start_times, time_plan
from folifarm.shared.transforms import inverse, matrix_to_quat_wxyz


@dataclass(frozen=True)
class ViewOptions:
    """``fps``: animation frames per second of trajectory time."""

    fps: float = 30.0
    timing: TimingOptions = TimingOptions()


def _b64(a: NDArray[Any], dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _pose7(X: NDArray[np.float64]) -> NDArray[np.float64]:
    w, x, y, z = matrix_to_quat_wxyz(X[:3, :3])
    return np.array([X[0, 3], X[1, 3], X[2, 3], x, y, z, w])


def plan_robot(plan: Plan) -> RobotDescription:
    """The robot a plan names when no problem gives one: the preset of its ``robot`` field
    (plans written before plans carried one: the default ``panda``)."""
    from folifarm.shared import robot_presets

    return robot_presets.preset(plan.raw.get("robot", "panda"), "robot")


def finger_joints(description: RobotDescription) -> tuple[str, ...]:
    """The locked joints that move a gripper link (a URDF gripper's finger joints, e.g. the
    Panda's two; none for a parametric jaw), in the description's order."""
    if description.gripper.kind is not GripperKind.LINKS:
        return ()
    model = load_robot(description).model
    links = set(description.gripper.links)
    moving = {str(model.frames[f.parentFrame].name) for f in model.frames
              if f.type == pin.FrameType.BODY and f.name in links}
    return tuple(name for name, _ in description.locked_joints if name in moving)


def _fixed_joints(plan: Plan) -> dict[str, Any]:
    fixed = plan.raw.get("fixed_joints")
    if fixed is None:
        return {}
    if not isinstance(fixed, dict):
        raise PlanError("fixed_joints", "expected an object of joint name -> value")
    return fixed


def finger_opening_of(plan: Plan, default: float | None = None,
                      robot: RobotDescription | None = None) -> float | None:
    """The finger opening a plan was planned with (m per finger): its ``fixed_joints`` entry
    of the first finger joint of ``robot`` (:func:`finger_joints`; default: the plan's robot,
    :func:`plan_robot`), else ``default`` (the problem's ``finger_opening`` for plans
    written before plans carried it)."""
    fixed = _fixed_joints(plan)
    for name in finger_joints(robot if robot is not None else plan_robot(plan)):
        if name in fixed:
            v = fixed[name]
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    np.isfinite(v) and 0.0 <= v <= MAX_FINGER_OPENING_M):
                raise PlanError(f"fixed_joints.{name}", f"expected a finger opening in [0, "
                                f"{MAX_FINGER_OPENING_M}] m, got {v!r}")
            return float(v)
    return None if default is None else float(default)


def drawn_robot(description: RobotDescription, plan: Plan,
                finger_opening: float | None = None) -> Robot:
    """The robot as the page draws it: ``description`` with its locked joints at the plan's
    ``fixed_joints`` values, the finger joints at ``finger_opening`` (m) where given."""
    fixed = _fixed_joints(plan)
    fingers = set(finger_joints(description)) if finger_opening is not None else set()
    locked = []
    for name, value in description.locked_joints:
        v = fixed.get(name, value)
        if name in fingers:
            v = finger_opening
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise PlanError(f"fixed_joints.{name}", f"expected a joint value, got {v!r}")
        locked.append((name, float(v)))
    d = replace(description, locked_joints=tuple(locked))
    return load_robot(description if d == description else d.with_digest())


def _primitive(geo: Any) -> tuple[NDArray[np.float64], NDArray[np.int64]] | None:
    """A URDF primitive or a jaw box as a triangle mesh (``trimesh.creation``), in its own
    frame (a cylinder's axis along z, as in URDF); ``None`` for a kind the page cannot draw."""
    import coal
    import trimesh

    if isinstance(geo, coal.Box):
        m = trimesh.creation.box(extents=2.0 * np.asarray(geo.halfSide, dtype=float))
    elif isinstance(geo, coal.Cylinder):
        m = trimesh.creation.cylinder(radius=geo.radius, height=2.0 * geo.halfLength,
                                      sections=32)
    elif isinstance(geo, coal.Sphere):
        m = trimesh.creation.icosphere(subdivisions=2, radius=geo.radius)
    elif isinstance(geo, coal.Capsule):
        m = trimesh.creation.capsule(height=2.0 * geo.halfLength, radius=geo.radius)
    else:
        return None
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


class _RobotVisual:
    """A robot's visual geometry (:attr:`~folifarm.shared.robot.Robot.visual`: the URDF's
    visual meshes and primitives, a parametric jaw's boxes) and its poses along a plan."""

    def __init__(self, robot: Robot) -> None:
        if robot.visual is None:  # pragma: no cover - load_robot always loads it
            raise ValueError(f"robot {robot.name!r} has no visual model")
        self.robot = robot
        self.model = robot.model
        self.visual = robot.visual
        self.data = self.model.createData()
        self.vdata = pin.GeometryData(self.visual)
        self.drawn: list[int] = []  # indices of the geometry objects the page draws
        self._meshes: list[dict[str, Any]] = []
        for j, g in enumerate(self.visual.geometryObjects):
            geo = g.geometry
            if hasattr(geo, "vertices"):  # a mesh file, loaded by Coal
                V = np.asarray(geo.vertices(), dtype=float) * np.asarray(g.meshScale)
                T = np.array([[t[0], t[1], t[2]] for t in
                              (geo.tri_indices(i) for i in range(geo.num_tris))],
                             dtype=np.uint32)
            else:
                prim = _primitive(geo)
                if prim is None:
                    continue
                V, T = prim
            dtype = "<u2" if len(V) < 65536 else "<u4"
            self.drawn.append(j)
            self._meshes.append({"name": g.name, "color": [float(c) for c in g.meshColor[:3]],
                                 "positions": _b64(V, "<f4"), "indices": _b64(T, dtype),
                                 "index_bytes": 2 if dtype == "<u2" else 4})

    def meshes(self) -> list[dict[str, Any]]:
        return self._meshes

    def poses(self, Q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``[frames, meshes, 7]`` world poses of the drawn geometries for arm configs Q."""
        out = np.empty((len(Q), len(self.drawn), 7))
        for k, q in enumerate(Q):
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateGeometryPlacements(self.model, self.data, self.visual, self.vdata)
            for i, j in enumerate(self.drawn):
                out[k, i] = _pose7(self.vdata.oMg[j].homogeneous)
        return out


def _obstacle(ob: Any) -> dict[str, Any]:
    s = ob.shape
    d: dict[str, Any] = {"name": ob.name, "kind": s.kind, "pose": _pose7(ob.X_WorldShape).tolist()}
    if s.kind == "box":
        d["size"] = list(s.size)
    elif s.kind == "cylinder":
        d["radius"], d["length"] = s.radius, s.length
    elif s.kind == "sphere":
        d["radius"] = s.radius
    else:  # a mesh obstacle: drawn as its Coal mesh
        import coal

        loader = coal.MeshLoader()
        geo = loader.load(str(s.mesh), np.asarray(s.scale, dtype=float))
        V = np.asarray(geo.vertices(), dtype=float)
        T = np.array([[t[0], t[1], t[2]] for t in
                      (geo.tri_indices(i) for i in range(geo.num_tris))], dtype=np.uint32)
        d.update(kind="mesh", positions=_b64(V, "<f4"), indices=_b64(T, "<u4"), index_bytes=4)
    return d


def _object_shape(obj: ManipulatedObject) -> dict[str, Any]:
    """The object's collision shape for the page: ``kind`` (``cylinder``: ``radius``;
    ``box``: ``size``, full extents; ``mesh``: a mesh object's convex hull, ``positions``
    and ``indices`` as the obstacles' meshes, centred at half the height like the box) and
    ``height`` (m); drawn from its base centre, z up."""
    s = obj.shape
    d: dict[str, Any] = {"kind": s.kind, "height": obj.height}
    if s.kind == "box":
        d["size"] = list(s.size)
    elif s.kind == "convex":
        d.update(kind="mesh", positions=_b64(np.asarray(s.points, float), "<f4"),
                 indices=_b64(np.asarray(s.faces, np.uint32), "<u4"), index_bytes=4)
    else:
        d["radius"] = s.radius
    return d


def _coparam_label(step: Any) -> str:
    if step.kind is StepKind.GRASP:
        return f"grasp {step.manifold}"
    X = step.X_WorldObject
    return f"cup at ({X[0, 3]:.2f}, {X[1, 3]:.2f}, {X[2, 3]:.2f}) m"


def view_data(plan: Plan, scene: Scene, options: ViewOptions | None = None,
              finger_opening: float | None = None, *,
              robot: RobotDescription | None = None) -> dict[str, Any]:
    """Everything the page needs, as one JSON-able dict (arrays base64 little-endian).
    ``robot``: the problem's (default: the plan's, :func:`plan_robot`); ``finger_opening``
    (m per finger, :func:`finger_opening_of`): where its finger joints are drawn (default:
    the plan's ``fixed_joints``, else the description's)."""
    o = options or ViewOptions()
    description = robot if robot is not None else plan_robot(plan)
    model = drawn_robot(description, plan, finger_opening)
    steps = plan.steps
    for i, s in enumerate(steps):
        if s.path.shape[1] != model.dof:
            raise PlanError(f"tasks[{i}].path", f"{s.path.shape[1]} joints per waypoint; "
                            f"the robot {description.name!r} has {model.dof}")
    trajs = time_plan([s.path for s in steps], o.timing, limits_of(model))
    starts = task_start_times(trajs)
    total = float(starts[-1])
    n = max(int(np.ceil(total * o.fps)) + 1, 2)
    times = np.linspace(0.0, total, n)
    task_of = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(steps) - 1)
    Q = np.empty((n, model.dof))
    cup = np.empty((n, 7))
    for k, (t, i) in enumerate(zip(times, task_of, strict=True)):
        q, _, _ = trajs[i].sample(t - starts[i])
        Q[k] = q[0]
        step = steps[i]
        if step.kind is StepKind.GRASP:
            cup[k] = _pose7(model.fk(Q[k]) @ inverse(step.X_ObjectHand))
        else:
            cup[k] = _pose7(step.X_WorldObject)
    visual = _RobotVisual(model)
    raw = plan.raw
    fingers = finger_joints(model.description)
    drawn_opening = (dict(model.fixed_joints)[fingers[0]] if fingers
                     else 0.5 * model.finger_gap)
    return {
        "title": f"{plan.problem} · {raw.get('planner', '?')} · seed {raw.get('seed', '?')}",
        "duration": total,
        "times": _b64(times, "<f4"),
        "n_frames": n,
        "robot": {"name": description.name, "digest": model.digest},
        "meshes": visual.meshes(),
        "robot_poses": _b64(visual.poses(Q), "<f4"),
        "cup": {**_object_shape(scene.object), "poses": _b64(cup, "<f4"),
                "goal": _pose7(next(s.X_WorldObject for s in reversed(steps)
                                    if s.X_WorldObject is not None)).tolist()},
        "obstacles": [_obstacle(ob) for ob in scene.obstacles],
        "finger_opening": drawn_opening,
        "tasks": [{"kind": s.kind.value, "foliation": s.foliation, "manifold": s.manifold,
                   "coparam": _coparam_label(s), "start": float(starts[i]),
                   "end": float(starts[i + 1])} for i, s in enumerate(steps)],
    }
