"""What the plan viewer draws: meshes, obstacles and per-frame poses of a timed plan.

Frames: world = the Panda's base frame, z up, metres. Poses go to the page as position +
quaternion (x, y, z, qx, qy, qz, qw; three.js order). The robot's visual meshes are the
Panda's own (``example-robot-data`` DAE files, loaded by Pinocchio/Coal at view time, never
downloaded); every task is timed with TOPP-RA (:mod:`folifarm.shared.timing`) exactly as
``folifarm validate`` times it, and the cup follows the plan kinematically (standing at the
task's ``X_WorldObject``, or held at ``X_ObjectHand`` during grasp tasks). The fingers are
drawn at the plan's opening (its ``fixed_joints``, else the problem's ``finger_opening``).
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.plan_file import Plan, PlanError, StepKind
from folifarm.shared.robot import FINGER_OPENING_M, MAX_FINGER_OPENING_M, panda_files
from folifarm.shared.scene import ManipulatedObject, Scene
from folifarm.shared.timing import TimingOptions, task_start_times, time_plan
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


FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")


def finger_opening_of(plan: Plan, default: float = FINGER_OPENING_M) -> float:
    """The finger opening a plan was planned with (m per finger): its ``fixed_joints``
    entry of ``panda_finger_joint1`` (plan-format.md), else ``default`` (the problem's
    ``finger_opening`` for plans written before plans carried it)."""
    fixed = plan.raw.get("fixed_joints")
    if fixed is None:
        return float(default)
    if not isinstance(fixed, dict):
        raise PlanError("fixed_joints", "expected an object of joint name -> value")
    for name in FINGER_JOINTS:
        if name in fixed:
            v = fixed[name]
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    np.isfinite(v) and 0.0 <= v <= MAX_FINGER_OPENING_M):
                raise PlanError(f"fixed_joints.{name}", f"expected a finger opening in [0, "
                                f"{MAX_FINGER_OPENING_M}] m, got {v!r}")
            return float(v)
    return float(default)


class _PandaVisual:
    """The full Panda model (arm + fingers at ``finger_opening`` m each) with its visual
    geometry."""

    def __init__(self, finger_opening: float = FINGER_OPENING_M) -> None:
        files = panda_files()
        self.model, _, self.visual = pin.buildModelsFromUrdf(
            str(files.urdf), package_dirs=[str(files.package_dir)])
        self.data = self.model.createData()
        self.vdata = pin.GeometryData(self.visual)
        self.q_rest = np.zeros(self.model.nq)
        for name in FINGER_JOINTS:
            if self.model.existJointName(name):
                j = self.model.joints[self.model.getJointId(name)]
                self.q_rest[j.idx_q] = finger_opening

    def meshes(self) -> list[dict[str, Any]]:
        out = []
        for g in self.visual.geometryObjects:
            geo = g.geometry
            V = np.asarray(geo.vertices(), dtype=float) * np.asarray(g.meshScale)
            T = np.array([[t[0], t[1], t[2]] for t in
                          (geo.tri_indices(i) for i in range(geo.num_tris))], dtype=np.uint32)
            dtype = "<u2" if len(V) < 65536 else "<u4"
            out.append({"name": g.name, "color": [float(c) for c in g.meshColor[:3]],
                        "positions": _b64(V, "<f4"), "indices": _b64(T, dtype),
                        "index_bytes": 2 if dtype == "<u2" else 4})
        return out

    def poses(self, Q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``[frames, geometries, 7]`` world poses of the visual geometries for arm configs Q."""
        out = np.empty((len(Q), len(self.visual.geometryObjects), 7))
        full = self.q_rest.copy()
        for k, q in enumerate(Q):
            full[:7] = q
            pin.forwardKinematics(self.model, self.data, full)
            pin.updateGeometryPlacements(self.model, self.data, self.visual, self.vdata)
            for j, M in enumerate(self.vdata.oMg):
                out[k, j] = _pose7(M.homogeneous)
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
              finger_opening: float = FINGER_OPENING_M) -> dict[str, Any]:
    """Everything the page needs, as one JSON-able dict (arrays base64 little-endian);
    the fingers at ``finger_opening`` (m per finger: :func:`finger_opening_of`)."""
    o = options or ViewOptions()
    steps = plan.steps
    trajs = time_plan([s.path for s in steps], o.timing)
    starts = task_start_times(trajs)
    total = float(starts[-1])
    n = max(int(np.ceil(total * o.fps)) + 1, 2)
    times = np.linspace(0.0, total, n)
    task_of = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(steps) - 1)
    Q = np.empty((n, 7))
    cup = np.empty((n, 7))
    from folifarm.shared.robot import load_panda

    robot = load_panda(finger_opening)
    for k, (t, i) in enumerate(zip(times, task_of, strict=True)):
        q, _, _ = trajs[i].sample(t - starts[i])
        Q[k] = q[0]
        step = steps[i]
        if step.kind is StepKind.GRASP:
            cup[k] = _pose7(robot.fk(Q[k]) @ inverse(step.X_ObjectHand))
        else:
            cup[k] = _pose7(step.X_WorldObject)
    panda = _PandaVisual(finger_opening)
    raw = plan.raw
    return {
        "title": f"{plan.problem} · {raw.get('planner', '?')} · seed {raw.get('seed', '?')}",
        "duration": total,
        "times": _b64(times, "<f4"),
        "n_frames": n,
        "meshes": panda.meshes(),
        "robot_poses": _b64(panda.poses(Q), "<f4"),
        "cup": {**_object_shape(scene.object), "poses": _b64(cup, "<f4"),
                "goal": _pose7(next(s.X_WorldObject for s in reversed(steps)
                                    if s.X_WorldObject is not None)).tolist()},
        "obstacles": [_obstacle(ob) for ob in scene.obstacles],
        "finger_opening": finger_opening,
        "tasks": [{"kind": s.kind.value, "foliation": s.foliation, "manifold": s.manifold,
                   "coparam": _coparam_label(s), "start": float(starts[i]),
                   "end": float(starts[i + 1])} for i, s in enumerate(steps)],
    }
