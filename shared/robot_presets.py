"""The robot descriptions folifarm ships: ``panda`` and ``ur5``, from ``example-robot-data``.

The files are the installed package's (located through ``importlib.metadata``, never a
hard-coded path). This registry and the MotionBenchMaker importer are the only places that
may name a particular robot's links and joints (``tests/test_robot_agnostic.py``).

- ``panda``: Franka Emika Panda, 7 DoF, its own hand; both finger joints locked at
  ``finger_opening`` m each (default 0.04 m, the URDF's upper limit: 8 cm between the
  pads); tool frame ``panda_hand_tcp``. Acceleration limits (rad/s²) from Franka's
  published joint limits.
- ``ur5``: Universal Robots UR5 (``ur5_robot.urdf`` + ``ur5.srdf``), 6 DoF, whose URDF ends
  at the ``tool0`` flange: a parametric parallel-jaw gripper on ``tool0`` (palm 4 × 11 ×
  3 cm, fingers 2 × 1 × 5 cm, 8 cm between the pads, 8.5 cm at most), the tool frame
  between the pads. Acceleration limits: 10 rad/s² per joint, a value chosen here (the URDF
  and UR's data sheet give none per joint).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any

from folifarm.shared.robot_description import (
    GripperDescription,
    GripperKind,
    ParallelJaw,
    RobotDescription,
    RobotError,
    ToolFrame,
    _check_keys,
    _number,
)

PANDA_FINGER_OPENING_M = 0.04  # m per finger (URDF upper limit)
PANDA_MAX_FINGER_OPENING_M = 0.1  # the largest locked opening accepted (m per finger)
PANDA_HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
PANDA_ACCELERATION = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
UR5_HOME = (0.0, -1.571, 1.571, -1.571, -1.571, 0.0)
UR5_JAW = ParallelJaw(mount_frame="tool0", palm=(0.04, 0.11, 0.03), finger=(0.02, 0.01, 0.05),
                      max_opening_m=0.085, opening_m=0.08)

PRESETS = ("panda", "ur5")


def _share() -> Path:
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:  # pragma: no cover - install problem
        raise RobotError("robot", "the example-robot-data package is not installed") from exc
    return Path(str(dist.locate_file("cmeel.prefix/share")))


def _files(description: str, urdf: str, srdf: str) -> tuple[Path, Path, Path]:
    share = _share()
    root = share / "example-robot-data" / "robots" / description
    u, s = root / "urdf" / urdf, root / "srdf" / srdf
    if not u.is_file():  # pragma: no cover - broken install
        raise RobotError("robot", f"preset URDF not found at {u}")
    return u, s, share


@lru_cache(maxsize=8)
def panda(finger_opening: float = PANDA_FINGER_OPENING_M) -> RobotDescription:
    """The Panda with both fingers locked ``finger_opening`` m from closed."""
    urdf, srdf, share = _files("panda_description", "panda.urdf", "panda.srdf")
    fo = float(finger_opening)
    return RobotDescription(
        name="panda", urdf=urdf, srdf=srdf, package_dirs=(share,), base_link="panda_link0",
        tool_frame=ToolFrame("panda_hand_tcp"),
        arm_joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        locked_joints=(("panda_finger_joint1", fo), ("panda_finger_joint2", fo)),
        gripper=GripperDescription(GripperKind.LINKS, 2.0 * fo,
                                   ("panda_hand", "panda_leftfinger", "panda_rightfinger")),
        home=PANDA_HOME, acceleration_limits=PANDA_ACCELERATION, reach_m=0.88, preset="panda",
    ).with_digest()


@lru_cache(maxsize=2)
def ur5() -> RobotDescription:
    urdf, srdf, share = _files("ur_description", "ur5_robot.urdf", "ur5.srdf")
    return RobotDescription(
        name="ur5", urdf=urdf, srdf=srdf, package_dirs=(share,), base_link="base_link",
        tool_frame=ToolFrame("tool0", (0.0, 0.0, UR5_JAW.tcp_depth)),
        arm_joints=("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                    "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"),
        locked_joints=(),
        gripper=GripperDescription(GripperKind.PARALLEL_JAW, UR5_JAW.opening_m,
                                   ("gripper_palm", "gripper_left_finger",
                                    "gripper_right_finger"), UR5_JAW),
        home=UR5_HOME, acceleration_limits=(10.0,) * 6, preset="ur5",
    ).with_digest()


def preset(name: Any, f: str = "robot") -> RobotDescription:
    """The preset ``name`` (``panda``, ``ur5``)."""
    if name == "panda":
        return panda()
    if name == "ur5":
        return ur5()
    raise RobotError(f, f"unknown robot preset {name!r} (presets: {', '.join(PRESETS)}; "
                     "or give a full description: urdf, srdf, tool_frame, gripper, ...)")


def preset_from_dict(v: dict[str, Any], f: str = "robot") -> RobotDescription:
    """``{preset: NAME}``, and the Panda's ``{preset|name: panda, finger_opening: m}``."""
    _check_keys(v, {"preset", "name", "finger_opening"}, f)
    key = "preset" if "preset" in v else "name"
    name = v.get(key, "panda")
    if "finger_opening" in v:
        if name != "panda":
            raise RobotError(f"{f}.finger_opening", "only the panda preset takes a finger "
                             "opening (other robots: give a full description)")
        fo = _number(v["finger_opening"], f"{f}.finger_opening", lo=0.0,
                     hi=PANDA_MAX_FINGER_OPENING_M)
        return panda(round(fo, 9))
    return preset(name, f"{f}.{key}")


def preset_from_fields(fields: dict[str, Any], f: str = "problem.robot") -> RobotDescription:
    """The preset a wire description names (its ``preset`` field), with the Panda's locked
    finger opening taken from its ``locked_joints``."""
    name = fields.get("preset")
    if name == "panda":
        locked = fields.get("locked_joints") or {}
        fo = locked.get("panda_finger_joint1", PANDA_FINGER_OPENING_M) if isinstance(
            locked, dict) else PANDA_FINGER_OPENING_M
        return preset_from_dict({"preset": "panda", "finger_opening": fo}, f)
    if not isinstance(name, str):
        raise RobotError(f"{f}.fields.preset", "neither a preset nor a bundle of files")
    return preset(name, f"{f}.fields.preset")
