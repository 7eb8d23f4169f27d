"""Robot descriptions (issue 24): presets, the full form from a file, checks that name the
field, the content digest and the wire form. Real URDFs from example-robot-data."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from folifarm.shared.errors import ProblemError
from folifarm.shared.robot import load_robot
from folifarm.shared.robot_description import (
    GripperKind,
    description_digest,
    description_from_dict,
)
from folifarm.shared.robot_presets import _share, panda, ur5
from folifarm.shared.robot_wire import description_from_wire, description_to_wire


def xarm_description(folder: Path, **overrides) -> Path:
    """A description file of the xArm7 (not a preset) with a parametric jaw, as a user would
    write it: absolute paths of the installed package, written into ``folder``."""
    share = _share()
    root = share / "example-robot-data" / "robots" / "xarm_description"
    raw = {
        "name": "xarm7", "urdf": str(root / "urdf" / "xarm7.urdf"),
        "srdf": str(root / "srdf" / "xarm7.srdf"), "package_dirs": [str(share)],
        "base_link": "link_base",
        "arm_joints": [f"joint{i}" for i in range(1, 8)],
        "gripper": {"parallel_jaw": {"mount_frame": "link_eef", "palm": [0.04, 0.11, 0.03],
                                     "finger": [0.02, 0.01, 0.05], "max_opening_m": 0.085,
                                     "opening_m": 0.08}},
        "tool_frame": {"frame": "link_eef", "xyz": [0, 0, 0.055]},
        "home": [0.0, -0.3, 0.0, 0.9, 0.0, 1.2, 0.0],
    }
    raw.update(overrides)
    path = folder / "xarm7.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_presets_and_their_forms() -> None:
    assert description_from_dict("panda") is panda()
    assert description_from_dict({"preset": "ur5"}) is ur5()
    assert description_from_dict({"name": "panda", "finger_opening": 0.05}).gripper.opening_m \
        == pytest.approx(0.10)
    u = load_robot(ur5())
    assert (u.dof, u.name) == (6, "ur5")
    assert ur5().gripper.kind is GripperKind.PARALLEL_JAW
    # the jaw's boxes are in the collision model; the tool frame lies between the pads
    links = {u.geometry_link(i) for i in range(len(u.geometry.geometryObjects))}
    assert set(u.hand_links) <= links
    X = u.fk(u.home)
    left = u.frame_pose(u.home, "gripper_left_finger")[:3, 3]
    right = u.frame_pose(u.home, "gripper_right_finger")[:3, 3]
    np.testing.assert_allclose(0.5 * (left + right), X[:3, 3], atol=1e-9)
    assert np.linalg.norm(left - right) == pytest.approx(0.08 + 0.01)  # pad gap + a finger
    with pytest.raises(ProblemError, match=r"robot: unknown robot preset 'kuka'"):
        description_from_dict("kuka")
    with pytest.raises(ProblemError, match=r"robot.finger_opening: only the panda"):
        description_from_dict({"preset": "ur5", "finger_opening": 0.03})


def test_a_description_file_loads_with_paths_relative_to_it(tmp_path: Path) -> None:
    path = xarm_description(tmp_path)
    d = description_from_dict({"file": path.name}, tmp_path)
    robot = load_robot(d)
    assert (robot.name, robot.dof, robot.tool_frame) == ("xarm7", 7, "folifarm_tool")
    assert d.digest == description_digest(d) and len(d.digest) == 16
    # the same description from another file location has the same digest
    other = tmp_path / "other"
    other.mkdir()
    assert description_from_dict({"file": str(xarm_description(other))}).digest == d.digest
    # a change of any field changes it
    assert description_from_dict({"file": str(xarm_description(
        other, home=[0.0, -0.3, 0.0, 0.9, 0.0, 1.1, 0.0]))}).digest != d.digest


@pytest.mark.parametrize(("override", "field", "why"), [
    ({"urdf": "missing.urdf"}, r"robot\.urdf", "not found"),
    ({"urdf": "BAD_URDF"}, r"robot\.urdf", "not valid XML"),
    ({"srdf": "missing.srdf"}, r"robot\.srdf", "not found"),
    ({"srdf": "BAD_SRDF"}, r"robot\.srdf", "cannot read"),
    ({"tool_frame": "tcp"}, r"robot\.tool_frame", "no frame or link 'tcp'"),
    ({"arm_joints": [f"joint{i}" for i in range(1, 7)] + ["joint9"]},
     r"robot\.arm_joints\[6\]", "no joint 'joint9'"),
    ({"gripper": {"links": ["link7", "hand"], "opening_m": 0.08}},
     r"robot\.gripper\.links\[1\]", "no frame or link 'hand'"),
    ({"gripper": {"parallel_jaw": {"mount_frame": "link_eef", "palm": [0.04, 0.11, 0.03],
                                   "finger": [0.02, 0.01, 0.05], "max_opening_m": 0.05,
                                   "opening_m": 0.08}}},
     r"robot\.gripper\.parallel_jaw\.opening_m", "more than max_opening_m"),
    ({"home": [0.0, -0.3, 0.0, -3.0, 0.0, 1.2, 0.0]}, r"robot\.home\[3\]",
     "outside the limits of joint4"),
    ({"home": [0.0, 0.0]}, r"robot\.home", "expected a list of 7 numbers"),
    ({"locked_joints": {"jointZ": 0.0}}, r"robot\.locked_joints\.jointZ", "no joint"),
    ({"colour": "red"}, r"robot\.colour", "unknown field"),
])
def test_bad_descriptions_name_the_field(tmp_path: Path, override, field, why) -> None:
    (tmp_path / "BAD_URDF").write_text("<robot name='x'><link name='a'>")
    (tmp_path / "BAD_SRDF").write_text("<robot name='x'><disable_collisions link1=")
    path = xarm_description(tmp_path, **override)
    with pytest.raises(ProblemError, match=rf"^{field}: .*{why}"):
        load_robot(description_from_dict({"file": str(path)}))


def test_a_home_in_self_collision_is_refused() -> None:
    bad = dataclasses.replace(ur5(), home=(0.0, -1.571, 2.9, -1.571, -1.571, 0.0), digest="")
    with pytest.raises(ProblemError, match=r"robot\.home: .*self-collision"):
        load_robot(bad)


def test_the_wire_form_rebuilds_the_same_robot(tmp_path: Path) -> None:
    """A preset travels as its name (the receiver uses its own files); any other robot as
    the bytes of its URDF, SRDF and meshes, unpacked content-keyed: same digest, same
    kinematics, no path of the sender's read."""
    src = tmp_path / "src"
    src.mkdir()
    d = description_from_dict({"file": str(xarm_description(src))})
    body = description_to_wire(d)
    assert "bundle" in body and body["bundle"]["meshes"]
    cache = tmp_path / "cache"
    again = description_from_wire(body, cache)
    assert again.digest == d.digest
    assert str(again.urdf).startswith(str(cache))
    q = np.array(d.home)
    np.testing.assert_allclose(load_robot(again).fk(q), load_robot(d).fk(q), atol=1e-12)
    assert description_from_wire(description_to_wire(ur5()), cache) is ur5()
    assert "bundle" not in description_to_wire(ur5())
    body["digest"] = "f" * 16
    with pytest.raises(ProblemError, match=r"problem\.robot\.digest"):
        description_from_wire(body, cache)


def test_a_link_named_like_a_joint_is_the_link(tmp_path: Path) -> None:
    """Unitree Z1's URDF has a fixed joint and a link both called ``gripperStator``: the
    gripper links and the tool frame name the link (Pinocchio's body frame), not an error."""
    share = _share()
    root = share / "example-robot-data" / "robots" / "z1_description"
    d = description_from_dict({
        "name": "z1", "urdf": str(root / "urdf" / "z1.urdf"),
        "srdf": str(root / "srdf" / "z1.srdf"), "package_dirs": [str(share)],
        "base_link": "link00", "arm_joints": [f"joint{i}" for i in range(1, 7)],
        "locked_joints": {"jointGripper": -0.9},
        "gripper": {"links": ["gripperStator", "gripperMover"], "opening_m": 0.08},
        "tool_frame": {"frame": "gripperStator", "xyz": [0.1, 0, 0]},
        "home": [0.0, 1.2, -1.0, -0.2, 0.0, 0.0]})
    robot = load_robot(d)
    import pinocchio as pin

    link = robot.model.getFrameId("gripperStator", pin.FrameType.BODY)
    X = robot.frame_pose(robot.home, "gripperStator")
    np.testing.assert_allclose(X, robot.data.oMf[link].homogeneous)
    np.testing.assert_allclose(robot.fk(robot.home)[:3, 3], X[:3, :3] @ [0.1, 0, 0] + X[:3, 3])
    assert dict(robot.fixed_joints)["jointGripper"] == -0.9
