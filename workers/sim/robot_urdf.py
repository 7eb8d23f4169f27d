"""The robot's URDF as SAPIEN takes it, and the links a Pinocchio frame is fixed to.

SAPIEN's URDF loader takes one package folder and builds a render material for every
coloured visual; Pinocchio resolves ``package://`` over many folders. :func:`resolved_urdf`
writes the description's URDF with absolute mesh paths (and, for physics-only scenes,
without visuals); :func:`link_of_frame` finds the URDF link an offset tool frame or a jaw
part is fixed to; :func:`add_jaw` adds a parametric jaw's boxes to that link. Frames as in
:mod:`folifarm.workers.sim.scene`: 4x4 poses, metres.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.robot import Robot, frame_id
from folifarm.shared.robot_description import (
    RobotDescription,
    RobotError,
    mesh_uris,
    read_text,
    resolve_uri,
    with_uris,
)
from folifarm.shared.transforms import inverse
from folifarm.workers.sim.shapes import sapien_pose


def link_of_frame(robot: Robot, frame: str, links: set[str], field: str = "robot.tool_frame"
                  ) -> tuple[str, NDArray[np.float64]]:
    """``(link, X_LinkFrame)``: the URDF link (one of ``links``, the links SAPIEN loaded)
    that Pinocchio frame ``frame`` of ``robot`` is rigidly fixed to, and the frame's pose in
    it (4x4, m): the frame itself when it is a link, else the nearest link up its chain of
    parent frames on the same joint (an offset tool frame, the jaw's boxes). Raises
    :class:`RobotError` naming ``field`` where there is none."""
    model = robot.model
    fid = frame_id(model, frame)
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.home)
    joint = model.frames[fid].parentJoint
    f = fid
    while True:
        fr = model.frames[f]
        if fr.parentJoint != joint:
            break
        if fr.type == pin.FrameType.BODY and fr.name in links:
            return str(fr.name), inverse(data.oMf[f].homogeneous) @ data.oMf[fid].homogeneous
        if fr.parentFrame == f:
            break
        f = fr.parentFrame
    raise RobotError(field, f"frame {frame!r} is fixed to no link of the URDF")


def resolved_urdf(d: RobotDescription, folder: Path, visuals: bool = True) -> Path:
    """The description's URDF with each mesh URI replaced by the absolute path of the file it
    names (``package://`` resolved over every one of ``package_dirs``, as Pinocchio does;
    SAPIEN's loader takes one folder), written to ``folder/robot.urdf``. No SRDF lies beside
    it: SAPIEN's own SRDF reader needs a ``reason`` on every pair (the UR5's have none), and
    the pairs are applied by :func:`~folifarm.workers.sim.shapes.filter_self_collisions`.
    ``visuals=False`` drops the ``<visual>`` elements: physics needs none, and SAPIEN makes a
    render material (which needs a rendering device) for every coloured one (the xArm's)."""
    import xml.etree.ElementTree as ET

    text = read_text(d.urdf, "robot.urdf")
    paths = {u: str(resolve_uri(u, d.urdf, d.package_dirs).resolve()) for u in mesh_uris(text)}
    text = with_uris(text, paths)
    if not visuals:
        root = ET.fromstring(text)
        for link in root.iter("link"):
            for v in link.findall("visual"):
                link.remove(v)
        text = ET.tostring(root, encoding="unicode")
    out = folder / "robot.urdf"
    out.write_text(text)
    return out


def add_jaw(builder: Any, robot: Robot, material: Any, density: float, render: bool
            ) -> tuple[str, set[str]] | None:
    """Add a parametric parallel jaw's boxes (the Pinocchio model's ``gripper_*`` geometry,
    placed by :func:`folifarm.shared.robot.load_robot`) as collision (and, when rendering,
    visual) shapes of the link its mount frame is fixed to. Returns that link and the links
    fixed to the same joint (which the jaw must not collide with: the planning model never
    checks those pairs), or ``None`` without a jaw."""
    d = robot.description
    if d.gripper.jaw is None:
        return None
    import coal

    model = robot.model
    by_name = {lb.name: lb for lb in builder.link_builders}
    mount, _ = link_of_frame(robot, d.gripper.jaw.mount_frame, set(by_name),
                             "robot.gripper.parallel_jaw.mount_frame")
    link = by_name[mount]
    parts = set(d.gripper.links)
    for go in robot.geometry.geometryObjects:
        frame = model.frames[go.parentFrame]
        if frame.name not in parts:
            continue
        if not isinstance(go.geometry, coal.Box):  # pragma: no cover - load_robot adds boxes
            raise RobotError("robot.gripper", f"{go.name}: a jaw part must be a box")
        _, X_LinkFrame = link_of_frame(robot, str(frame.name), set(by_name))
        X_LinkBox = X_LinkFrame @ inverse(frame.placement.homogeneous) @ go.placement.homogeneous
        half = [float(h) for h in go.geometry.halfSide]
        link.add_box_collision(sapien_pose(X_LinkBox), half, material=material,
                               density=density)
        if render:
            link.add_box_visual(sapien_pose(X_LinkBox), half,
                                material=[float(c) for c in go.meshColor])
    joint = model.frames[frame_id(model, mount)].parentJoint
    rigid = {str(f.name) for f in model.frames if f.type == pin.FrameType.BODY
             and f.parentJoint == joint and f.name in by_name}
    return mount, rigid
