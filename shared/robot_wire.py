"""A robot description on the wire (docs/protocol.md, ``problem.robot``).

A preset travels as its fields and digest only: the receiver builds its own installed
preset (:mod:`folifarm.shared.robot_presets`) and refuses a digest that differs. Any other
robot travels as the bytes of its URDF, SRDF and every mesh the URDF names (mesh URIs
rewritten to ``package://folifarm_robot/NAME``), unpacked by the receiver under its cache
folder, content-keyed, and checked against the sender's digest: a farm never reads a path a
client names.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

from folifarm.shared.robot_description import (
    GripperKind,
    RobotDescription,
    RobotError,
    description_digest,
    description_from_dict,
    mesh_files,
    read_text,
    with_uris,
)

BUNDLE_PACKAGE = "folifarm_robot"
MAX_BUNDLE_BYTES = 256 << 20


def description_to_wire(d: RobotDescription) -> dict[str, Any]:
    """The description as plain data for a message: its fields and digest, and either
    the preset it is (the receiver uses its own installed files and checks the digest) or
    the bytes of its URDF, SRDF and meshes (a farm never reads a path a client names)."""
    out: dict[str, Any] = {"fields": d.fields(), "digest": d.digest or description_digest(d)}
    if d.preset is not None:
        return out
    urdf_text = read_text(d.urdf, "robot.urdf")
    meshes = mesh_files(d, urdf_text)
    names = {u: f"{sha[:16]}_{_safe(Path(u).name)}" for u, _, sha in meshes}
    out["bundle"] = {
        "urdf": with_uris(urdf_text, {u: f"package://{BUNDLE_PACKAGE}/{n}"
                                       for u, n in names.items()}),
        "srdf": None if d.srdf is None else read_text(d.srdf, "robot.srdf"),
        "meshes": {names[u]: p.read_bytes() for u, p, _ in meshes},
    }
    return out


def _safe(name: str) -> str:
    keep = "".join(c if c.isalnum() or c in "._-" else "_" for c in name)[-80:]
    return keep.lstrip(".") or "mesh"


def description_from_wire(body: Any, cache: Path, f: str = "problem.robot"
                          ) -> RobotDescription:
    """The description a message carries (:func:`description_to_wire`). A bundle's files
    are written under ``cache/robots/<digest>/`` (content-keyed, atomic). Raises
    :class:`RobotError` naming the field when anything is malformed or the rebuilt digest
    differs from the sender's."""
    from folifarm.shared import robot_presets

    if not isinstance(body, dict) or not isinstance(body.get("fields"), dict):
        raise RobotError(f, "expected {fields, digest, bundle?}")
    fields, digest = body["fields"], body.get("digest")
    if not isinstance(digest, str) or len(digest) != 16 or not all(
            c in "0123456789abcdef" for c in digest):
        raise RobotError(f"{f}.digest", f"expected 16 hex digits, got {digest!r}")
    bundle = body.get("bundle")
    if bundle is None:
        d = robot_presets.preset_from_fields(fields, f)
    else:
        d = _unpack(fields, bundle, digest, cache, f)
    if d.digest != digest:
        raise RobotError(f"{f}.digest", f"the robot {fields.get('name')!r} built here has "
                         f"digest {d.digest}, the sender's {digest} (different robot files; "
                         "for a preset: another example-robot-data version?)")
    return d


def _unpack(fields: dict[str, Any], bundle: Any, digest: str, cache: Path, f: str
            ) -> RobotDescription:
    if not isinstance(bundle, dict) or not isinstance(bundle.get("urdf"), str):
        raise RobotError(f"{f}.bundle", "expected {urdf, srdf, meshes}")
    meshes = bundle.get("meshes") or {}
    if not isinstance(meshes, dict) or not all(
            isinstance(k, str) and isinstance(v, bytes) for k, v in meshes.items()):
        raise RobotError(f"{f}.bundle.meshes", "expected a map of file name to bytes")
    if sum(len(v) for v in meshes.values()) > MAX_BUNDLE_BYTES:
        raise RobotError(f"{f}.bundle.meshes", f"more than {MAX_BUNDLE_BYTES >> 20} MiB")
    srdf = bundle.get("srdf")
    if srdf is not None and not isinstance(srdf, str):
        raise RobotError(f"{f}.bundle.srdf", "expected the SRDF's text")
    root = cache / "robots" / digest
    if not (root / "robot.urdf").is_file():
        tmp = cache / "robots" / f".{digest}.tmp{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        (tmp / BUNDLE_PACKAGE).mkdir(parents=True)
        for name, data in meshes.items():
            (tmp / BUNDLE_PACKAGE / _safe(name)).write_bytes(data)
        if srdf is not None:
            (tmp / "robot.srdf").write_text(srdf)
        (tmp / "robot.urdf").write_text(bundle["urdf"])
        try:
            tmp.rename(root)
        except OSError:  # another process unpacked it first
            shutil.rmtree(tmp, ignore_errors=True)
    spec = dict(fields)
    spec.pop("preset", None)
    tf = spec.get("tool_frame")
    g = spec.get("gripper") or {}
    gripper: dict[str, Any] = ({"parallel_jaw": {k: v for k, v in (g.get("jaw") or {}).items()}}
                               if g.get("kind") == GripperKind.PARALLEL_JAW.value
                               else {"links": g.get("links"), "opening_m": g.get("opening_m")})
    raw = {**spec, "tool_frame": tf, "gripper": gripper, "urdf": str(root / "robot.urdf"),
           "srdf": str(root / "robot.srdf") if srdf is not None else None,
           "package_dirs": [str(root)]}
    return description_from_dict(raw, None, f)
