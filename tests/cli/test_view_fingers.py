"""The viewer draws the Panda's fingers at the plan's opening (``fixed_joints``, else the
problem's ``finger_opening``), not at a fixed 0.04 m (issue 13, leftover of issue 11)."""

from __future__ import annotations

import base64

import numpy as np
import pytest

from folifarm.coordinator.construction.builder import resolve_problem_file
from folifarm.coordinator.construction.spec import load_spec
from folifarm.shared.plan_file import PlanError, plan_from_dict
from folifarm.viewer.data import finger_opening_of, view_data

Q0 = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
Q1 = [0.2, -0.6, 0.1, -2.2, 0.1, 1.6, 0.6]


def _plan(fixed_joints: object = None) -> object:
    raw = {"success": True, "problem": "simple", "tasks": [{
        "kind": "placement", "foliation": "start_placement", "manifold": "start_placement[0]",
        "X_WorldObject": np.eye(4).tolist(), "path": [Q0, Q1]}]}
    if fixed_joints is not None:
        raw["fixed_joints"] = fixed_joints
    return plan_from_dict(raw)


def _finger_gap(data: dict) -> np.ndarray:
    """Distance (m) between the left and right finger meshes' origins, per frame."""
    names = [m["name"] for m in data["meshes"]]
    poses = np.frombuffer(base64.b64decode(data["robot_poses"]), "<f4").reshape(
        data["n_frames"], len(names), 7)
    left, right = names.index("panda_leftfinger_0"), names.index("panda_rightfinger_0")
    return np.linalg.norm(poses[:, left, :3] - poses[:, right, :3], axis=1)


@pytest.fixture(scope="module")
def scene():
    return load_spec(resolve_problem_file("simple")).scene


@pytest.mark.parametrize("opening", [0.0, 0.02, 0.04, 0.06])
def test_fingers_drawn_at_the_plan_opening(scene, opening: float) -> None:
    plan = _plan({"panda_finger_joint1": opening, "panda_finger_joint2": opening})
    assert finger_opening_of(plan, 0.04) == opening
    data = view_data(plan, scene, finger_opening=finger_opening_of(plan, 0.04))
    assert data["finger_opening"] == opening
    # each finger slides `opening` from the hand's centre plane: the gap of their origins
    # is twice the opening (the meshes' origins coincide when closed)
    np.testing.assert_allclose(_finger_gap(data), 2 * opening, atol=1e-5)


def test_a_plan_without_fixed_joints_takes_the_problem_opening() -> None:
    assert finger_opening_of(_plan(), 0.03) == 0.03


@pytest.mark.parametrize("bad", [{"panda_finger_joint1": -0.01},
                                 {"panda_finger_joint1": "wide"},
                                 {"panda_finger_joint1": 0.5}, [0.04]])
def test_a_bad_opening_names_the_field(bad: object) -> None:
    with pytest.raises(PlanError, match="fixed_joints"):
        finger_opening_of(_plan(bad))
