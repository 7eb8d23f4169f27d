"""Constraint checks, similarity properties and the wire round trip of problems."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.shared import codec
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.errors import MessageError
from folifarm.shared.problem import Problem
from folifarm.shared.similarity import similarity_matrix
from folifarm.shared.transforms import (
    make_pose,
    matrix_to_quat_wxyz,
    quat_wxyz_to_matrix,
    rot_x,
    rot_y,
    rot_z,
)


def _side_grasp() -> np.ndarray:
    # tool z horizontal (-x of the object), tool y tangent: an upright side grasp
    R = np.column_stack([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    return make_pose((0.04, 0.0, 0.05), R)


def test_tilt_and_height_of_upright_constraint() -> None:
    X_ObjectHand = _side_grasp()
    c = ManifoldConstraint.for_grasp(X_ObjectHand, 0.1, slide_height=0.005, height_tolerance=0.005)
    X_WorldObject = make_pose((0.5, 0.0, 0.005))
    X_WorldTool = X_WorldObject @ X_ObjectHand
    assert c.tilt(X_WorldTool) == pytest.approx(0.0, abs=1e-12)
    assert c.satisfied_at(X_WorldTool)
    np.testing.assert_allclose(c.residual(X_WorldTool), 0.0, atol=1e-12)
    # tilting the object by 0.08 rad keeps it within tolerance, 0.12 does not
    for angle, ok in ((0.08, True), (0.12, False)):
        X_tilted = make_pose((0.5, 0.0, 0.005), rot_x(angle)) @ X_ObjectHand
        assert c.tilt(X_tilted) == pytest.approx(angle, abs=1e-9)
        assert c.satisfied_at(X_tilted) is ok
    # yaw is free
    assert c.satisfied_at(make_pose((0.5, 0.0, 0.005), rot_z(2.0)) @ X_ObjectHand)
    # lifting the object 1 cm leaves the sliding slab
    lifted = make_pose((0.5, 0.0, 0.015)) @ X_ObjectHand
    assert not c.satisfied_at(lifted)
    assert c.height_error(lifted) == pytest.approx(0.01)
    assert ManifoldConstraint.for_grasp(X_ObjectHand, 0.1).satisfied_at(lifted)


def test_flipped_hand_has_large_residual() -> None:
    c = ManifoldConstraint.for_grasp(_side_grasp(), 0.1)
    X_upside_down = make_pose((0.5, 0, 0.3), rot_y(np.pi)) @ _side_grasp()
    assert np.linalg.norm(c.residual(X_upside_down)) == pytest.approx(2.0)
    assert not c.satisfied_at(X_upside_down)


def test_similarity_properties() -> None:
    rng = np.random.default_rng(0)
    poses = np.stack([make_pose(rng.uniform(-0.1, 0.1, 3), rot_z(rng.uniform(0, 6)))
                      for _ in range(30)])
    S = similarity_matrix(poses)
    assert S.shape == (30, 30)
    np.testing.assert_allclose(np.diag(S), 1.0)
    np.testing.assert_allclose(S, S.T)
    assert S.min() >= 0.0 and S.max() <= 1.0
    # closer poses are more similar; the farthest pair is 0
    line = np.stack([make_pose((d, 0.0, 0.0)) for d in (0.0, 0.02, 0.05, 0.2)])
    S = similarity_matrix(line)
    assert S[0, 1] > S[0, 2] > S[0, 3]
    assert S[0, 3] == 0.0
    # orientation alone separates co-located grasps
    turned = np.stack([make_pose((0, 0, 0)), make_pose((0, 0, 0), rot_z(1.0)),
                       make_pose((0, 0, 0), rot_z(3.0))])
    S = similarity_matrix(turned)
    assert 0.0 < S[0, 1] < 1.0 and S[0, 2] == 0.0
    assert similarity_matrix(line[:1]).tolist() == [[1.0]]


def test_quaternion_order_is_wxyz() -> None:
    R = rot_z(np.pi / 2)
    q = matrix_to_quat_wxyz(R)
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(quat_wxyz_to_matrix(q), R, atol=1e-12)


def test_codec_round_trip_and_errors() -> None:
    body = {"a": np.arange(6, dtype=np.float64).reshape(2, 3), "t": np.array([1, 2], np.uint8),
            "s": "x", "n": [1, 2.5, None]}
    out = codec.unpack(codec.pack("thing", body), "thing")
    np.testing.assert_array_equal(out["a"], body["a"])
    assert out["t"].dtype == np.uint8 and out["s"] == "x" and out["n"] == [1, 2.5, None]
    with pytest.raises(MessageError, match="not valid msgpack"):
        codec.decode(b"\xc1\xc1\xc1")
    with pytest.raises(MessageError, match="schema version"):
        codec.unpack(codec.encode({"schema": 99, "type": "thing", "body": {}}), "thing")
    with pytest.raises(MessageError, match="message type"):
        codec.unpack(codec.pack("other", {}), "thing")
    with pytest.raises(MessageError, match="dtype"):
        codec.decode(codec.encode({"__nd__": ["|O", [1], b"x"]}))


def test_problem_round_trip(built_problems) -> None:
    problem: Problem = built_problems("simple")
    again = Problem.from_bytes(problem.to_bytes())
    assert again.name == problem.name and again.robot.name == "panda"
    assert again.robot.digest == problem.robot.digest
    assert again.scene.to_dict() == problem.scene.to_dict()
    assert len(again.foliations) == len(problem.foliations)
    for a, b in zip(again.foliations, problem.foliations, strict=True):
        assert (a.name, a.kind, a.constraint, a.support, a.n_generated) == \
            (b.name, b.kind, b.constraint, b.support, b.n_generated)
        np.testing.assert_array_equal(a.coparams, b.coparams)
        np.testing.assert_array_equal(a.similarity, b.similarity)
    assert len(again.intersections) == len(problem.intersections)
    for a, b in zip(again.intersections, problem.intersections, strict=True):
        assert (a.placement, a.grasp) == (b.placement, b.grasp)
        np.testing.assert_array_equal(a.motion, b.motion)
    assert again.start.manifold == problem.start.manifold
    np.testing.assert_array_equal(again.goal.q, problem.goal.q)
    with pytest.raises(MessageError, match="malformed problem"):
        Problem.from_wire({"name": "x"})


def test_robot_on_the_wire(built_problems) -> None:
    """The robot description round-trips (a preset by name and digest, the Panda's finger
    opening with it); older bytes (``robot: "panda"`` and ``finger_opening``) decode to the
    Panda preset at that opening; a bad value or a digest the receiver cannot rebuild is
    refused naming the field."""
    from dataclasses import replace

    from folifarm.shared.robot_presets import panda

    problem: Problem = built_problems("simple")
    assert problem.finger_opening == 0.04
    wide = replace(problem, robot=panda(0.05))
    again = Problem.from_bytes(wide.to_bytes())
    assert again.finger_opening == 0.05 and again.robot.digest == panda(0.05).digest
    body = wide.to_wire()
    body["robot"] = "panda"
    assert Problem.from_bytes(codec.pack("problem", body)).finger_opening == 0.04
    body["finger_opening"] = 0.05
    assert Problem.from_bytes(codec.pack("problem", body)).robot.digest == panda(0.05).digest
    for bad in (0.2, -0.01, float("nan"), "wide", True):
        body["finger_opening"] = bad
        with pytest.raises(MessageError, match=r"problem\.finger_opening"):
            Problem.from_bytes(codec.pack("problem", body))
    body = wide.to_wire()
    body["robot"] = {**body["robot"], "digest": "0" * 16}
    with pytest.raises(MessageError, match=r"problem\.robot\.digest"):
        Problem.from_bytes(codec.pack("problem", body))
    body["robot"] = {"fields": {"preset": "kuka"}, "digest": "0" * 16}
    with pytest.raises(MessageError, match=r"problem\.robot.*kuka"):
        Problem.from_bytes(codec.pack("problem", body))


def test_heading_bound_survives_the_wire_and_a_bad_one_is_refused() -> None:
    import dataclasses

    from folifarm.coordinator.construction.builder import load_problem
    from folifarm.shared.errors import MessageError
    from folifarm.shared.problem import Problem
    p = load_problem("simple")
    gi = next(i for i, f in enumerate(p.foliations) if f.constraint is not None)
    fols = list(p.foliations)
    fols[gi] = dataclasses.replace(fols[gi], constraint=dataclasses.replace(
        fols[gi].constraint, yaw_tolerance=0.25))
    bounded = dataclasses.replace(p, foliations=tuple(fols))
    back = Problem.from_wire(bounded.to_wire())
    assert back.foliations[gi].constraint.yaw_tolerance == 0.25
    ref = type(p.start.manifold)(gi, 0)
    c = back.constraint(ref)
    assert c.yaw_tolerance == 0.25 and c.n_rows == 5 and c.slide_region is not None
    wire = bounded.to_wire()
    wire["foliations"][gi]["constraint"]["yaw_tolerance"] = float("nan")
    with pytest.raises(MessageError, match="yaw_tolerance"):
        Problem.from_wire(wire)
