"""The slide region (the object stays over its support) and the heading bound (issue 10):
the compiled and Pinocchio paths agree with :class:`ManifoldConstraint` itself."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from folifarm.shared.constraint import ManifoldConstraint
from folifarm.workers.constraints import ConstraintProjector

from .conftest import side_grasp


def _paths(robot, c):
    fast = ConstraintProjector(robot, c)
    slow = ConstraintProjector(robot, c)
    assert fast._compiled is not None
    slow._compiled = None
    return fast, slow


def _object_xy(robot, c, q):
    return c.object_pose(robot.fk(q))[:2, 3]


def test_slide_region_rejects_an_object_off_its_support(robot, slide_task):
    t = slide_task
    x, y = _object_xy(robot, t.constraint, t.q_start)
    inside = dataclasses.replace(t.constraint, slide_region=(x - 0.1, x + 0.1, y - 0.1, y + 0.1))
    # the same pose, but the region ends 1 cm short of the object's base centre
    outside = dataclasses.replace(t.constraint, slide_region=(x + 0.01, x + 0.2, y - 0.1, y + 0.1))
    for c, expected in ((inside, True), (outside, False)):
        assert c.satisfied_at(robot.fk(t.q_start)) is expected
        for P in _paths(robot, c):
            assert P.satisfied(t.q_start) is expected
            assert P.all_satisfied(t.q_start[None, :]) is expected
            # projection converges on the equality rows but reports the region
            _, ok = P.project(t.q_start)
            assert ok is expected


def test_slide_region_of_a_problem_is_its_support_inset_by_the_radius():
    from folifarm.coordinator.construction.builder import load_problem
    p = load_problem("simple")
    slide = next(f for f in p.foliations if f.constraint is not None)
    ref = type(p.start.manifold)(p.foliations.index(slide), 0)
    c = p.constraint(ref)
    table = p.scene.support("table_top")
    r = p.scene.object.radius
    assert c.slide_region == pytest.approx((table.x_range[0] + r, table.x_range[1] - r,
                                            table.y_range[0] + r, table.y_range[1] - r))


def _heading_constraint(tol: float) -> ManifoldConstraint:
    return ManifoldConstraint.for_grasp(side_grasp(), 0.1, 0.0, 0.005, yaw_tolerance=tol)


def test_heading_rows_match_the_constraint_and_a_numeric_jacobian(robot):
    c = _heading_constraint(0.2)
    assert c.n_rows == 5
    rng = np.random.default_rng(5)
    for P in _paths(robot, c):
        for q in robot.random_configurations(rng, 5):
            np.testing.assert_allclose(P.residual(q), c.residual(robot.fk(q)), atol=1e-12)
            eps = 1e-6
            J = np.array([(P.residual(q + eps * e) - P.residual(q - eps * e)) / (2 * eps)
                          for e in np.eye(7)]).T
            np.testing.assert_allclose(P.jacobian(q), J, atol=1e-6)


def test_heading_bound_projects_to_heading_zero_and_refuses_the_turned_object(robot,
                                                                            slide_task):
    c = dataclasses.replace(slide_task.constraint, yaw_tolerance=0.2)
    fast, slow = _paths(robot, c)
    rng = np.random.default_rng(6)
    converged = 0
    for _ in range(30):
        q0 = slide_task.q_start + rng.normal(0.0, 0.3, 7)
        qa, oka = fast.project(q0)
        qb, okb = slow.project(q0)
        assert oka == okb
        np.testing.assert_allclose(qa, qb, atol=1e-8)
        if oka:
            converged += 1
            X = robot.fk(qa)
            assert abs(c.heading(X)) <= 0.2 and c.satisfied_at(X)
    assert converged >= 10
    # a configuration at heading ~0 satisfies all three
    q_ok, ok = fast.project(slide_task.q_start)
    assert ok and fast.satisfied(q_ok) and slow.satisfied(q_ok)
    h0 = c.heading(robot.fk(q_ok))
    # turning joint 1 turns the whole arm about world z: same tilt, heading h0 + turn
    for turn, expected in ((0.15, True), (0.3, False), (-0.3, False)):
        q = q_ok.copy()
        q[0] += turn
        assert c.heading(robot.fk(q)) == pytest.approx(h0 + turn, abs=1e-9)
        assert c.satisfied_at(robot.fk(q)) is (abs(h0 + turn) <= 0.2)
        assert fast.satisfied(q) is slow.satisfied(q) is (abs(h0 + turn) <= 0.2) is expected
    # the object frame turned by pi in the hand: the yaw row is zero, the heading is pi
    Rz_pi = np.diag([-1.0, -1.0, 1.0, 1.0])
    flipped = dataclasses.replace(c, X_ToolObject=c.X_ToolObject @ Rz_pi)
    assert abs(flipped.residual(robot.fk(q_ok))[-1]) < 1e-3
    assert not flipped.satisfied_at(robot.fk(q_ok))
    for P in _paths(robot, flipped):
        assert not P.satisfied(q_ok)


def test_bad_slide_region_raises():
    with pytest.raises(ValueError, match="slide_region"):
        ManifoldConstraint.for_grasp(side_grasp(), 0.1, 0.0, 0.005,
                                     slide_region=(0.5, 0.1, 0.0, 1.0))
    with pytest.raises(ValueError, match="slide_region"):
        ManifoldConstraint.for_grasp(side_grasp(), 0.1, 0.0, 0.005,
                                     slide_region=(0.0, float("nan"), 0.0, 1.0))
