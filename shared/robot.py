"""A loaded robot: the reduced Pinocchio model of a :class:`RobotDescription` with its Coal
collision geometry.

:func:`load_robot` builds it from any description (``folifarm.shared.robot_description``;
the shipped presets are in ``folifarm.shared.robot_presets``): the URDF's movable joints
other than ``arm_joints`` are locked (at ``locked_joints``' values, else 0), the SRDF's
disabled self-collision pairs are removed, a parametric parallel-jaw gripper is added as
three boxes on its mount frame (pairs with geometry on the mount's own joint skipped), and
an offset tool frame is added as an operational frame ``folifarm_tool``. The robot's base
frame is the world frame; the tool frame's z is the approach axis, y the fingers' closing
axis, origin midway between the pads.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from folifarm.shared.errors import ConfigurationError
from folifarm.shared.robot_description import (
    GripperKind,
    RobotDescription,
    RobotError,
)
from folifarm.shared.robot_presets import (
    PANDA_FINGER_OPENING_M as FINGER_OPENING_M,
)
from folifarm.shared.robot_presets import (
    PANDA_MAX_FINGER_OPENING_M as MAX_FINGER_OPENING_M,
)
from folifarm.shared.robot_presets import panda as panda_preset

__all__ = ["FINGER_OPENING_M", "MAX_FINGER_OPENING_M", "Robot", "RobotError", "load_panda",
           "load_robot"]

DEFAULT_ACCELERATION = 10.0  # rad/s² per joint when a description gives none
TOOL_FRAME_NAME = "folifarm_tool"  # the operational frame of an offset tool frame


@dataclass
class Robot:
    """A loaded robot model (:func:`load_robot`; cached per description digest).

    ``model`` is Pinocchio's (never modified after loading); ``geometry`` is the robot's
    own collision model (self pairs already filtered by the SRDF). ``fixed_joints``: the
    joints locked out of the model with their values (m or rad). ``hand_links``: the links
    whose geometry may touch a grasped object (the gripper); ``base_link`` never moves.
    ``finger_gap`` (m): distance between the locked pads. ``velocity_limits`` (rad/s, from
    the URDF) and ``acceleration_limits`` (rad/s², from the description) per arm joint.
    ``data``, the default scratch of :meth:`fk` and friends, is private to each thread, so
    one cached robot is safe to share between threads; use :meth:`new_data` for a private
    one in each world.
    """

    description: RobotDescription
    model: pin.Model
    geometry: pin.GeometryModel
    tool_frame: str
    visual: pin.GeometryModel | None = field(default=None, repr=False)
    fixed_joints: tuple[tuple[str, float], ...] = ()  # (joint name, locked value: m or rad)
    tool_frame_id: int = field(init=False)
    _local: threading.local = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.tool_frame_id = frame_id(self.model, self.tool_frame)
        self._local = threading.local()

    @property
    def name(self) -> str:
        return self.description.name

    @property
    def digest(self) -> str:
        return self.description.digest

    @property
    def base_link(self) -> str:
        return self.description.base_link

    @property
    def hand_links(self) -> tuple[str, ...]:
        return self.description.gripper.links

    @property
    def finger_gap(self) -> float:
        return float(self.description.gripper.opening_m)

    @property
    def home(self) -> NDArray[np.float64]:
        return np.array(self.description.home, dtype=float)

    @property
    def velocity_limits(self) -> NDArray[np.float64]:
        return np.asarray(self.model.velocityLimit, dtype=float).copy()

    @property
    def acceleration_limits(self) -> NDArray[np.float64]:
        a = self.description.acceleration_limits
        return np.full(self.dof, DEFAULT_ACCELERATION) if a is None else np.array(a, float)

    @property
    def data(self) -> pin.Data:
        """This thread's Pinocchio data (created on first use in each thread)."""
        d = getattr(self._local, "data", None)
        if d is None:
            d = self._local.data = self.model.createData()
        return d

    @property
    def dof(self) -> int:
        return int(self.model.nq)

    @property
    def joint_names(self) -> list[str]:
        return [str(n) for n in self.model.names[1:]]

    @property
    def lower(self) -> NDArray[np.float64]:
        return np.asarray(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper(self) -> NDArray[np.float64]:
        return np.asarray(self.model.upperPositionLimit, dtype=float)

    @cached_property
    def reach(self) -> tuple[NDArray[np.float64], float]:
        """``(shoulder, radius)``: the world position (m) of the second arm joint at home and
        how far the tool frame reaches from it (m): the description's ``reach_m``, else the
        largest distance over 4000 seeded random configurations, plus 2 %."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.home)
        shoulder = np.array(data.oMi[min(2, self.model.njoints - 1)].translation)
        r = self.description.reach_m
        if r is None:
            far = 0.0
            for q in self.random_configurations(np.random.default_rng(0), 4000):
                pin.framesForwardKinematics(self.model, data, q)
                far = max(far, float(np.linalg.norm(
                    data.oMf[self.tool_frame_id].translation - shoulder)))
            r = 1.02 * far
        return shoulder, float(r)

    def nearest_equivalent(self, q: NDArray[np.float64], ref: NDArray[np.float64]
                           ) -> NDArray[np.float64]:
        """``q`` with each joint whose range spans more than a turn moved by whole turns
        (2π) to the value nearest ``ref`` within the limits: the same pose, not the far side
        of a ±2π joint range (a UR arm's)."""
        q = np.array(q, dtype=float)
        wide = (self.upper - self.lower) > 2.0 * np.pi
        if not wide.any():
            return q
        k = np.round((ref - q) / (2.0 * np.pi))
        cand = q + 2.0 * np.pi * k
        ok = (cand >= self.lower - 1e-9) & (cand <= self.upper + 1e-9)
        return np.where(wide & ok, cand, q)

    def new_data(self) -> pin.Data:
        return self.model.createData()

    def check_configuration(self, q: ArrayLike, field: str = "q", *,
                            limits: bool = True) -> NDArray[np.float64]:
        """Return ``q`` as a float array or raise :class:`ConfigurationError` naming ``field``."""
        try:
            arr = np.asarray(q, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"{field}: not a numeric vector") from exc
        if arr.shape != (self.dof,):
            raise ConfigurationError(f"{field}: expected {self.dof} joint values, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ConfigurationError(f"{field}: contains NaN or inf")
        if limits and not self.within_limits(arr):
            bad = [self.joint_names[i] for i in np.flatnonzero(
                (arr < self.lower - 1e-9) | (arr > self.upper + 1e-9))]
            raise ConfigurationError(f"{field}: outside joint limits ({', '.join(bad)})")
        return arr

    def within_limits(self, q: NDArray[np.float64], eps: float = 1e-9) -> bool:
        return bool(np.all(q >= self.lower - eps) and np.all(q <= self.upper + eps))

    def random_configurations(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """``n`` configurations drawn uniformly within joint limits, shape ``[n, dof]``."""
        return rng.uniform(self.lower, self.upper, size=(n, self.dof))

    def fk(self, q: ArrayLike, data: pin.Data | None = None) -> NDArray[np.float64]:
        """Pose of the tool frame in the world, ``X_WorldTool`` (4x4)."""
        d = self.data if data is None else data
        pin.framesForwardKinematics(self.model, d, np.asarray(q, dtype=float))
        return d.oMf[self.tool_frame_id].homogeneous.copy()

    def frame_pose(self, q: ArrayLike, frame: str) -> NDArray[np.float64]:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[frame_id(self.model, frame)].homogeneous.copy()

    def tool_jacobian(self, q: ArrayLike, data: pin.Data | None = None,
                      frame: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED) -> NDArray[np.float64]:
        """6 x dof Jacobian of the tool frame (linear rows first)."""
        d = self.data if data is None else data
        return pin.computeFrameJacobian(self.model, d, np.asarray(q, dtype=float),
                                        self.tool_frame_id, frame)

    def geometry_link(self, geometry_index: int) -> str:
        go = self.geometry.geometryObjects[geometry_index]
        return str(self.model.frames[go.parentFrame].name)


def load_panda(finger_opening: float = FINGER_OPENING_M) -> Robot:
    """The ``panda`` preset with both fingers locked ``finger_opening`` m (per finger) from
    closed; an opening beyond the finger joint's limit (a data set's convention, e.g.
    MotionBenchMaker's 0.065 m) is honoured as given."""
    v = float(finger_opening)
    if not (np.isfinite(v) and 0.0 <= v <= MAX_FINGER_OPENING_M):
        raise ConfigurationError(f"finger opening must be in [0, {MAX_FINGER_OPENING_M}] m, "
                                 f"got {finger_opening!r}")
    return load_robot(panda_preset(round(v, 9)))


_DESCRIPTIONS: dict[str, RobotDescription] = {}
_LOCK = threading.Lock()


def load_robot(description: RobotDescription) -> Robot:
    """The robot of ``description``, built once per process and digest. Raises
    :class:`RobotError` naming the field for a frame, joint or link the model lacks, a
    home configuration outside the limits or in self-collision."""
    if not description.digest:
        description = description.with_digest()
    with _LOCK:
        _DESCRIPTIONS.setdefault(description.digest, description)
    return _load(description.digest)


@lru_cache(maxsize=8)
def _load(digest: str) -> Robot:
    d = _DESCRIPTIONS[digest]
    dirs = [str(p) for p in d.package_dirs]
    try:
        full, collision, visual = pin.buildModelsFromUrdf(
            str(d.urdf), package_dirs=dirs, geometry_types=[pin.COLLISION, pin.VISUAL])
    except (RuntimeError, ValueError) as exc:
        raise RobotError("robot.urdf", f"cannot load {str(d.urdf)!r}: "
                         f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                         ) from None
    names = [str(n) for n in full.names]
    locked = dict(d.locked_joints)
    for k in locked:
        if k not in names:
            raise RobotError(f"robot.locked_joints.{k}", f"no joint {k!r} in the URDF")
    for i, j in enumerate(d.arm_joints):
        if j not in names:
            raise RobotError(f"robot.arm_joints[{i}]",
                             f"no joint {j!r} in the URDF (joints: {', '.join(names[1:])})")
        if j in locked:
            raise RobotError(f"robot.locked_joints.{j}", f"{j!r} is also an arm joint")
        jm = full.joints[full.getJointId(j)]
        if jm.nq != 1:
            raise RobotError(f"robot.arm_joints[{i}]", f"{j!r} has {jm.nq} configuration "
                             "values; arm joints must be revolute or prismatic")
    lock_ids = [full.getJointId(n) for n in names[1:] if n not in d.arm_joints]
    q_ref = pin.neutral(full)
    for jid in lock_ids:
        jm = full.joints[jid]
        if jm.nq == 1:
            q_ref[jm.idx_q] = locked.get(names[jid], 0.0)
    model, (geometry, vis) = pin.buildReducedModel(full, [collision, visual], lock_ids, q_ref)
    order = [str(n) for n in model.names[1:]]
    if order != list(d.arm_joints):
        raise RobotError("robot.arm_joints", f"list them in the URDF's chain order: {order}")
    fixed = tuple((names[j], float(q_ref[full.joints[j].idx_q])) for j in lock_ids
                  if full.joints[j].nq == 1)
    _check_frame(model, d.base_link, "robot.base_link")
    for i, link in enumerate(d.gripper.links if d.gripper.kind is GripperKind.LINKS else ()):
        _check_frame(model, link, f"robot.gripper.links[{i}]")
    if d.gripper.jaw is not None:
        _add_jaw(model, geometry, vis, d)
    tool = _tool_frame(model, d)
    geometry.addAllCollisionPairs()
    if d.srdf is not None:
        try:
            pin.removeCollisionPairs(model, geometry, str(d.srdf))
        except (RuntimeError, ValueError) as exc:
            raise RobotError("robot.srdf", f"cannot read {str(d.srdf)!r}: {exc}") from None
    robot = Robot(description=d, model=model, geometry=geometry, tool_frame=tool, visual=vis,
                  fixed_joints=fixed)
    _check_home(robot)
    return robot


def _check_frame(model: pin.Model, name: str, field_name: str) -> int:
    if not model.existFrame(name):
        raise RobotError(field_name, f"no frame or link {name!r} in the model")
    return frame_id(model, name)


def frame_id(model: pin.Model, name: str) -> int:
    """The id of frame ``name``: the link's (a body frame) where a joint of the URDF has
    the same name (Z1's ``gripperStator``), else an operational frame, else any. Raises
    ``ValueError`` when there is none."""
    for kind in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
        if model.existFrame(name, kind):
            return int(model.getFrameId(name, kind))
    return int(model.getFrameId(name))


def _tool_frame(model: pin.Model, d: RobotDescription) -> str:
    t = d.tool_frame
    fid = _check_frame(model, t.frame, "robot.tool_frame")
    if not t.is_offset:
        return t.frame
    base = model.frames[fid]
    offset = pin.SE3(pin.rpy.rpyToMatrix(*t.rpy), np.asarray(t.xyz, float))
    model.addFrame(pin.Frame(TOOL_FRAME_NAME, base.parentJoint, fid, base.placement * offset,
                             pin.FrameType.OP_FRAME))
    return TOOL_FRAME_NAME


def _add_jaw(model: pin.Model, geometry: pin.GeometryModel, visual: pin.GeometryModel,
             d: RobotDescription) -> None:
    """The parametric parallel jaw (:class:`~folifarm.shared.robot_description.ParallelJaw`)
    as three boxes, each on a frame of its own on the mount frame's joint."""
    import coal

    jaw = d.gripper.jaw
    assert jaw is not None
    fid = _check_frame(model, jaw.mount_frame, "robot.gripper.parallel_jaw.mount_frame")
    mount = model.frames[fid]
    px, py, pz = jaw.palm
    fx, fy, fz = jaw.finger
    half = 0.5 * jaw.opening_m + 0.5 * fy
    parts = (("gripper_palm", jaw.palm, (0.0, 0.0, 0.5 * pz)),
             ("gripper_left_finger", jaw.finger, (0.0, half, pz + 0.5 * fz)),
             ("gripper_right_finger", jaw.finger, (0.0, -half, pz + 0.5 * fz)))
    for name, size, xyz in parts:
        placement = mount.placement * pin.SE3(np.eye(3), np.asarray(xyz, float))
        frame = model.addFrame(pin.Frame(name, mount.parentJoint, fid, placement,
                                         pin.FrameType.OP_FRAME))
        for gm in (geometry, visual):
            go = pin.GeometryObject(f"{name}_0", mount.parentJoint, frame, placement,
                                    coal.Box(*size))
            go.meshColor = np.array([0.35, 0.35, 0.38, 1.0])
            gm.addGeometryObject(go)


def _check_home(robot: Robot) -> None:
    d = robot.description
    q = np.asarray(d.home, float)
    if q.shape != (robot.dof,):
        raise RobotError("robot.home", f"expected {robot.dof} joint values, got {q.size}")
    bad = np.flatnonzero((q < robot.lower - 1e-9) | (q > robot.upper + 1e-9))
    if bad.size:
        j = int(bad[0])
        raise RobotError(f"robot.home[{j}]", f"{q[j]:g} is outside the limits of "
                         f"{robot.joint_names[j]} [{robot.lower[j]:g}, {robot.upper[j]:g}]")
    data = robot.model.createData()
    gdata = pin.GeometryData(robot.geometry)
    pin.computeCollisions(robot.model, data, robot.geometry, gdata, q, True)
    for k, res in enumerate(gdata.collisionResults):
        if res.isCollision():
            pair = robot.geometry.collisionPairs[k]
            a, b = (robot.geometry_link(pair.first), robot.geometry_link(pair.second))
            raise RobotError("robot.home", f"the home configuration is in self-collision "
                             f"({a} / {b})")


def home_configuration(robot: Robot | None = None) -> NDArray[np.float64]:
    """The robot's home configuration (rad; the Panda's ready pose by default)."""
    return (robot if robot is not None else load_panda()).home


def default_robot() -> Robot:
    """The robot a process loads before it knows which problems come (the default
    ``panda`` preset): workers warm up on it; another problem's robot is loaded on use."""
    return load_panda()
