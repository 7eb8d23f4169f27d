"""What a robot is, as data: URDF/SRDF, arm joints, locked joints, gripper, tool frame, home.

A :class:`RobotDescription` is everything :func:`folifarm.shared.robot.load_robot` needs to
build a planning model, and nothing it computes. It comes from a problem file's ``robot:``
entry (:func:`description_from_dict`: a preset name, ``{preset: NAME}``, ``{file: PATH}`` or
the full form, docs/problem-format.md), from the preset registry
(:mod:`folifarm.shared.robot_presets`) or from a message (:meth:`RobotDescription.to_wire`).

Frames: the robot's base frame is the world frame. The tool frame (``tool_frame``) is a
frame of the URDF, optionally offset (``xyz`` m, ``rpy`` rad, fixed-axis roll-pitch-yaw as
in URDF), with z the approach axis and y the closing axis of the fingers. A parametric
parallel-jaw gripper (:class:`ParallelJaw`) is three boxes on its mount frame: the palm's
base on the mount frame, the fingers beyond the palm along z, closing along y.

The ``digest`` is a content hash: the description's fields and the bytes of the URDF, the
SRDF and every mesh the URDF names (collision and visual), so two machines with the same
digest build the same model whatever their file paths.
"""

from __future__ import annotations

import hashlib
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Any

from folifarm.shared.errors import ProblemError

Vec3 = tuple[float, float, float]


class RobotError(ProblemError):
    """A robot description names a file, frame, joint or link that is wrong. ``field`` is
    the problem-file field (``robot.tool_frame``); the message says what is wrong there."""


class GripperKind(StrEnum):
    LINKS = "links"  # links of the URDF (a hand with fingers), locked at an opening
    PARALLEL_JAW = "parallel_jaw"  # three boxes added on a mount frame


@dataclass(frozen=True)
class ToolFrame:
    """The tool frame: URDF frame ``frame`` offset by ``xyz`` (m) and ``rpy`` (rad)."""

    frame: str
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    @property
    def is_offset(self) -> bool:
        return any(self.xyz) or any(self.rpy)


@dataclass(frozen=True)
class ParallelJaw:
    """A parametric parallel-jaw gripper on ``mount_frame``: palm and finger box extents (m,
    x y z in the mount frame), fingers ``opening_m`` apart (inner faces), at most
    ``max_opening_m``."""

    mount_frame: str
    palm: Vec3
    finger: Vec3
    max_opening_m: float
    opening_m: float

    @property
    def tcp_depth(self) -> float:
        """Distance (m) along the mount frame's z from the mount frame to the pads' centre."""
        return self.palm[2] + 0.5 * self.finger[2]


@dataclass(frozen=True)
class GripperDescription:
    """``links``: the URDF links that form the hand (``LINKS``) — for ``PARALLEL_JAW`` the
    generated link names. ``opening_m``: distance between the pads as locked (m)."""

    kind: GripperKind
    opening_m: float
    links: tuple[str, ...] = ()
    jaw: ParallelJaw | None = None


JAW_LINKS = ("gripper_palm", "gripper_left_finger", "gripper_right_finger")


@dataclass(frozen=True)
class RobotDescription:
    """A robot arm with its gripper (see the module docstring). ``urdf``/``srdf`` are paths
    on this machine; ``package_dirs`` resolve ``package://`` URIs. ``arm_joints``: the
    planned joints in order (the configuration vector); every other movable joint is locked
    at ``locked_joints``' value (0 when not named). ``home`` (rad): the default start/goal.
    ``acceleration_limits`` (rad/s², per arm joint) for time parameterisation: the URDF
    has none, so a description gives them or gets ``DEFAULT_ACCELERATION`` for each.
    ``reach_m``: how far (m) the tool frame reaches from the shoulder (the second arm
    joint's origin at home), a prefilter of grasp poses before IK; ``None``: measured on the
    model. ``preset``: the registry name when the files are a preset's installed files."""

    name: str
    urdf: Path
    srdf: Path | None
    package_dirs: tuple[Path, ...]
    base_link: str
    tool_frame: ToolFrame
    arm_joints: tuple[str, ...]
    locked_joints: tuple[tuple[str, float], ...]
    gripper: GripperDescription
    home: tuple[float, ...]
    acceleration_limits: tuple[float, ...] | None = None
    reach_m: float | None = None
    preset: str | None = None
    digest: str = field(default="", compare=False)

    @property
    def dof(self) -> int:
        return len(self.arm_joints)

    def fields(self) -> dict[str, Any]:
        """The description's fields as plain data (no paths): part of the digest and of
        the wire form."""
        g = self.gripper
        return {
            "name": self.name, "base_link": self.base_link,
            "tool_frame": {"frame": self.tool_frame.frame, "xyz": list(self.tool_frame.xyz),
                           "rpy": list(self.tool_frame.rpy)},
            "arm_joints": list(self.arm_joints),
            "locked_joints": {k: v for k, v in self.locked_joints},
            "gripper": {"kind": g.kind.value, "opening_m": g.opening_m, "links": list(g.links),
                        "jaw": None if g.jaw is None else {
                            "mount_frame": g.jaw.mount_frame, "palm": list(g.jaw.palm),
                            "finger": list(g.jaw.finger), "max_opening_m": g.jaw.max_opening_m,
                            "opening_m": g.jaw.opening_m}},
            "home": list(self.home),
            "acceleration_limits": (None if self.acceleration_limits is None
                                    else list(self.acceleration_limits)),
            "reach_m": self.reach_m, "preset": self.preset,
        }

    def with_digest(self) -> RobotDescription:
        return replace(self, digest=description_digest(self))


# -- mesh files a URDF names ---------------------------------------------------------------
def mesh_uris(urdf_text: str) -> list[str]:
    """Every ``<mesh filename=…>`` of a URDF, in document order, without repeats."""
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError as exc:
        raise RobotError("robot.urdf", f"not valid XML: {exc}") from exc
    seen: dict[str, None] = {}
    for mesh in root.iter("mesh"):
        uri = mesh.get("filename")
        if uri:
            seen.setdefault(uri, None)
    return list(seen)


def resolve_uri(uri: str, urdf: Path, package_dirs: tuple[Path, ...]) -> Path:
    """The file a URDF mesh URI names: ``package://PKG/REL`` under one of ``package_dirs``
    (``DIR/PKG/REL``), ``file://ABS``, or a path relative to the URDF's folder."""
    if uri.startswith("package://"):
        rel = uri[len("package://"):]
        for d in package_dirs:
            p = d / rel
            if p.is_file():
                return p
        raise RobotError("robot.package_dirs", f"mesh {uri!r} is in none of "
                         f"{[str(d) for d in package_dirs] or 'the (empty) package_dirs'}")
    path = Path(uri[len("file://"):]) if uri.startswith("file://") else Path(uri)
    path = path if path.is_absolute() else urdf.parent / path
    if not path.is_file():
        raise RobotError("robot.urdf", f"mesh {uri!r} not found (looked at {path})")
    return path


def mesh_files(d: RobotDescription, urdf_text: str) -> list[tuple[str, Path, str]]:
    """``(uri, file, sha256 of its bytes)`` of every mesh the URDF names."""
    out = []
    for uri in mesh_uris(urdf_text):
        path = resolve_uri(uri, d.urdf, d.package_dirs)
        out.append((uri, path, hashlib.sha256(path.read_bytes()).hexdigest()))
    return out


def with_uris(urdf_text: str, names: dict[str, str]) -> str:
    """The URDF with each mesh URI (an attribute value) replaced by ``names[uri]``."""
    for uri, new in names.items():
        for q in ('"', "'"):
            urdf_text = urdf_text.replace(f"filename={q}{uri}{q}", f'filename="{new}"')
    return urdf_text


def description_digest(d: RobotDescription) -> str:
    """The content hash of a description (module docstring), 16 hex digits. Mesh URIs count
    by the content they name, so a bundle unpacked elsewhere (:func:`description_from_wire`)
    has the digest of the files it was made from."""
    h = hashlib.sha256()
    h.update(json.dumps(d.fields(), sort_keys=True).encode())
    urdf_text = read_text(d.urdf, "robot.urdf")
    meshes = mesh_files(d, urdf_text)
    h.update(b"\0urdf\0" + with_uris(urdf_text, {u: f"mesh:{sha[:16]}"
                                                    for u, _, sha in meshes}).encode())
    if d.srdf is not None:
        h.update(b"\0srdf\0" + read_text(d.srdf, "robot.srdf").encode())
    for _, _, sha in meshes:
        h.update(b"\0mesh\0" + sha.encode())
    return h.hexdigest()[:16]


def read_text(path: Path, field_name: str) -> str:
    try:
        return path.read_text()
    except FileNotFoundError:
        raise RobotError(field_name, f"file {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotError(field_name, f"cannot read {str(path)!r}: {exc}") from None


# -- parsing a problem file's ``robot:`` ----------------------------------------------------
FULL_KEYS = {"name", "urdf", "srdf", "package_dirs", "base_link", "tool_frame", "arm_joints",
             "locked_joints", "gripper", "home", "acceleration_limits", "reach_m"}


def _check_keys(d: dict[str, Any], allowed: set[str], f: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise RobotError(f"{f}.{extra[0]}",
                         f"unknown field (allowed: {', '.join(sorted(allowed))})")


def _number(v: Any, f: str, *, positive: bool = False, lo: float | None = None,
            hi: float | None = None) -> float:
    """A finite number (the messages of the rest of a problem file's checks)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise RobotError(f, f"expected a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise RobotError(f, "is NaN or inf")
    if positive and x <= 0:
        raise RobotError(f, f"expected a positive number, got {v!r}")
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        raise RobotError(f, f"{x} is outside [{lo}, {hi}]")
    return x


def _vec(v: Any, n: int, f: str, *, positive: bool = False) -> tuple[float, ...]:
    if not isinstance(v, list | tuple) or len(v) != n:
        raise RobotError(f, f"expected a list of {n} numbers, got {v!r}")
    return tuple(_number(x, f"{f}[{i}]", positive=positive) for i, x in enumerate(v))


def _name(v: Any, f: str) -> str:
    if not isinstance(v, str) or not v:
        raise RobotError(f, f"expected a non-empty name, got {v!r}")
    return v


def _path(v: Any, f: str, base_dir: Path | None) -> Path:
    p = Path(_name(v, f)).expanduser()
    p = p if p.is_absolute() or base_dir is None else base_dir / p
    if not p.is_file():
        raise RobotError(f, f"file {str(p)!r} not found")
    return p


def tool_frame_from(v: Any, f: str = "robot.tool_frame") -> ToolFrame:
    if isinstance(v, str):
        return ToolFrame(_name(v, f))
    if not isinstance(v, dict):
        raise RobotError(f, f"expected a frame name or {{frame, xyz, rpy}}, got {v!r}")
    _check_keys(v, {"frame", "xyz", "rpy"}, f)
    return ToolFrame(_name(v.get("frame"), f"{f}.frame"),
                     _vec(v.get("xyz", [0, 0, 0]), 3, f"{f}.xyz"),  # type: ignore[arg-type]
                     _vec(v.get("rpy", [0, 0, 0]), 3, f"{f}.rpy"))  # type: ignore[arg-type]


def gripper_from(v: Any, f: str = "robot.gripper") -> GripperDescription:
    if not isinstance(v, dict):
        raise RobotError(f, "expected {links: [...], opening_m} or {parallel_jaw: {...}}")
    if "parallel_jaw" in v:
        _check_keys(v, {"parallel_jaw"}, f)
        j = v["parallel_jaw"]
        fj = f"{f}.parallel_jaw"
        if not isinstance(j, dict):
            raise RobotError(fj, "expected {mount_frame, palm, finger, max_opening_m, opening_m}")
        _check_keys(j, {"mount_frame", "palm", "finger", "max_opening_m", "opening_m"}, fj)
        for k in ("mount_frame", "palm", "finger", "max_opening_m"):
            if k not in j:
                raise RobotError(f"{fj}.{k}", "missing")
        mx = _number(j["max_opening_m"], f"{fj}.max_opening_m", positive=True)
        op = _number(j.get("opening_m", mx), f"{fj}.opening_m", positive=True)
        if op > mx + 1e-12:
            raise RobotError(f"{fj}.opening_m", f"{op:g} m is more than max_opening_m {mx:g} m")
        palm = _vec(j["palm"], 3, f"{fj}.palm", positive=True)
        finger = _vec(j["finger"], 3, f"{fj}.finger", positive=True)
        if palm[1] + 1e-12 < mx + 2 * finger[1]:
            raise RobotError(f"{fj}.palm", f"the palm ({palm[1]:g} m along y) is narrower than "
                             f"the open fingers (max_opening_m + 2 finger widths = "
                             f"{mx + 2 * finger[1]:g} m)")
        jaw = ParallelJaw(_name(j["mount_frame"], f"{fj}.mount_frame"), palm, finger, mx, op)  # type: ignore[arg-type]
        return GripperDescription(GripperKind.PARALLEL_JAW, op, JAW_LINKS, jaw)
    _check_keys(v, {"links", "opening_m"}, f)
    links = v.get("links")
    if not isinstance(links, list) or not links:
        raise RobotError(f"{f}.links", "expected a non-empty list of link names")
    if "opening_m" not in v:
        raise RobotError(f"{f}.opening_m", "missing (distance between the pads, m)")
    return GripperDescription(GripperKind.LINKS,
                              _number(v["opening_m"], f"{f}.opening_m", positive=True),
                              tuple(_name(x, f"{f}.links[{i}]") for i, x in enumerate(links)))


def description_from_dict(v: Any, base_dir: Path | None = None, f: str = "robot"
                          ) -> RobotDescription:
    """A problem file's ``robot:`` entry → a checked :class:`RobotDescription` (with its
    digest). Paths are relative to ``base_dir`` (the file that names them). The model is
    not loaded here; :func:`folifarm.shared.robot.load_robot` checks frames and joints."""
    from folifarm.shared import robot_presets

    if isinstance(v, str):
        return robot_presets.preset(v, f)
    if not isinstance(v, dict):
        raise RobotError(f, f"expected a preset name or a map, got {v!r}")
    if "file" in v:
        _check_keys(v, {"file"}, f)
        path = _path(v["file"], f"{f}.file", base_dir)
        return description_from_dict(_load_file(path, f"{f}.file"), path.parent, f)
    if "preset" in v or ("urdf" not in v):
        # {preset: NAME} or the older {name: panda, finger_opening: m}
        return robot_presets.preset_from_dict(v, f)
    _check_keys(v, FULL_KEYS, f)
    for k in ("urdf", "base_link", "tool_frame", "arm_joints", "gripper", "home"):
        if k not in v:
            raise RobotError(f"{f}.{k}", "missing")
    urdf = _path(v["urdf"], f"{f}.urdf", base_dir)
    srdf = _path(v["srdf"], f"{f}.srdf", base_dir) if v.get("srdf") is not None else None
    dirs_raw = v.get("package_dirs", [])
    if not isinstance(dirs_raw, list):
        raise RobotError(f"{f}.package_dirs", "expected a list of folders")
    dirs = []
    for i, d in enumerate(dirs_raw):
        p = Path(_name(d, f"{f}.package_dirs[{i}]")).expanduser()
        p = p if p.is_absolute() or base_dir is None else base_dir / p
        if not p.is_dir():
            raise RobotError(f"{f}.package_dirs[{i}]", f"folder {str(p)!r} not found")
        dirs.append(p)
    joints = v["arm_joints"]
    if not isinstance(joints, list) or not joints:
        raise RobotError(f"{f}.arm_joints", "expected a non-empty list of joint names")
    arm = tuple(_name(x, f"{f}.arm_joints[{i}]") for i, x in enumerate(joints))
    locked_raw = v.get("locked_joints", {})
    if not isinstance(locked_raw, dict):
        raise RobotError(f"{f}.locked_joints", "expected a map {joint name: value}")
    locked = tuple((str(k), _number(x, f"{f}.locked_joints.{k}")) for k, x in locked_raw.items())
    home = _vec(v["home"], len(arm), f"{f}.home")
    acc = v.get("acceleration_limits")
    acc_t = None if acc is None else _vec(acc, len(arm), f"{f}.acceleration_limits",
                                          positive=True)
    name = _name(v.get("name", urdf.stem), f"{f}.name")
    reach = v.get("reach_m")
    reach_f = None if reach is None else _number(reach, f"{f}.reach_m", positive=True)
    d = RobotDescription(name=name, urdf=urdf, srdf=srdf, package_dirs=tuple(dirs),
                         base_link=_name(v["base_link"], f"{f}.base_link"),
                         tool_frame=tool_frame_from(v["tool_frame"], f"{f}.tool_frame"),
                         arm_joints=arm, locked_joints=locked,
                         gripper=gripper_from(v["gripper"], f"{f}.gripper"), home=home,
                         acceleration_limits=acc_t, reach_m=reach_f)
    return d.with_digest()


def _load_file(path: Path, f: str) -> Any:
    import yaml

    text = read_text(path, f)
    try:
        return json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise RobotError(f, f"{path}: not valid YAML/JSON: {str(exc).splitlines()[0]}") from None
