"""The Panda arm: 7-DoF reduced Pinocchio model with its Coal collision geometry.

The URDF/SRDF come from the installed ``example-robot-data`` package (located through
``importlib.metadata``, never a hard-coded path). The two finger joints are locked open at
``finger_opening`` m each (default 0.04 m, the URDF's upper limit: 8 cm opening; a data
set may use another, e.g. MotionBenchMaker's 0.065 m, see :func:`load_panda`), the SRDF's
disabled self-collision pairs are removed, and the
tool frame is ``panda_hand_tcp`` (z: approach axis, y: finger closing axis, origin midway
between the finger pads). The robot base frame is the world frame.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from folifarm.shared.errors import ConfigurationError

FINGER_OPENING_M = 0.04
MAX_FINGER_OPENING_M = 0.1  # the largest opening load_panda accepts (m per finger)
TOOL_FRAME = "panda_hand_tcp"
# Links whose geometry may touch a grasped object (the gripper itself).
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
# The base link never moves; it rests on the support the robot stands on.
BASE_LINK = "panda_link0"
HOME_Q = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)


@dataclass(frozen=True)
class RobotFiles:
    """Paths of the robot's description files inside the installed package."""

    urdf: Path
    srdf: Path
    package_dir: Path


def panda_files() -> RobotFiles:
    """Locate the Panda's URDF/SRDF inside the installed ``example-robot-data``."""
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:  # pragma: no cover - install problem
        raise ConfigurationError("the example-robot-data package is not installed") from exc
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    root = share / "example-robot-data" / "robots" / "panda_description"
    files = RobotFiles(root / "urdf" / "panda.urdf", root / "srdf" / "panda.srdf", share)
    if not files.urdf.is_file():  # pragma: no cover - broken install
        raise ConfigurationError(f"Panda URDF not found at {files.urdf}")
    return files


@dataclass
class Robot:
    """A loaded robot model. One instance per process is enough (see :func:`load_panda`).

    ``model`` is Pinocchio's (never modified after loading); ``geometry`` is the robot's
    own collision model (self pairs already filtered by the SRDF). ``fixed_joints``: the
    joints locked out of the model with their values (Panda: both finger joints at 0.04 m).
    ``data``, the default scratch of :meth:`fk` and friends, is private to each thread, so one
    cached robot is safe to share between threads; use :meth:`new_data` for a private one in
    each world.
    """

    name: str
    model: pin.Model
    geometry: pin.GeometryModel
    tool_frame: str
    files: RobotFiles
    fixed_joints: tuple[tuple[str, float], ...] = ()  # (joint name, locked value: m or rad)
    finger_opening: float = FINGER_OPENING_M  # m per finger (locked)
    tool_frame_id: int = field(init=False)
    _local: threading.local = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.tool_frame_id = self.model.getFrameId(self.tool_frame)
        self._local = threading.local()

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
        return self.data.oMf[self.model.getFrameId(frame)].homogeneous.copy()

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
    """The reduced 7-DoF Panda with both fingers locked at ``finger_opening`` (m per
    finger), built once per process and opening. The arm's joint limits stay the model's;
    an opening beyond the finger joint's limit (a data set's convention) is honoured as
    given — the finger geometry is placed there."""
    v = float(finger_opening)
    if not (np.isfinite(v) and 0.0 <= v <= MAX_FINGER_OPENING_M):
        raise ConfigurationError(f"finger opening must be in [0, {MAX_FINGER_OPENING_M}] m, "
                                 f"got {finger_opening!r}")
    return _load_panda(round(v, 9))


@lru_cache(maxsize=4)
def _load_panda(finger_opening: float) -> Robot:
    files = panda_files()
    full, collision, _visual = pin.buildModelsFromUrdf(
        str(files.urdf), package_dirs=[str(files.package_dir)],
        geometry_types=[pin.COLLISION, pin.VISUAL])
    finger_ids = [full.getJointId(n) for n in full.names if "finger" in n]
    q_ref = pin.neutral(full)
    for jid in finger_ids:
        q_ref[full.joints[jid].idx_q] = finger_opening
    model, geometry = pin.buildReducedModel(full, collision, finger_ids, q_ref)
    geometry.addAllCollisionPairs()
    pin.removeCollisionPairs(model, geometry, str(files.srdf))
    fixed = tuple((str(full.names[jid]), float(finger_opening)) for jid in finger_ids)
    return Robot(name="panda", model=model, geometry=geometry, tool_frame=TOOL_FRAME, files=files,
                 fixed_joints=fixed, finger_opening=finger_opening)


def home_configuration() -> NDArray[np.float64]:
    """The Panda's ready pose (rad), used as default start/goal configuration."""
    return np.array(HOME_Q, dtype=float)
