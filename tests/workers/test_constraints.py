"""Residual, Jacobian and projection of the grasp-manifold constraint."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.shared.constraint import ManifoldConstraint
from folifarm.workers.constraints import ConstraintProjector, ProjectionOptions

from .conftest import side_grasp


def numeric_jacobian(P: ConstraintProjector, q: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = [(P.residual(q + eps * e) - P.residual(q - eps * e)) / (2 * eps) for e in np.eye(7)]
    return np.array(cols).T


@pytest.mark.parametrize("sliding", [False, True])
def test_residual_and_jacobian_match_the_constraint(robot, sliding):
    c = ManifoldConstraint.for_grasp(side_grasp(), 0.1, 0.0 if sliding else None, 0.005)
    P = ConstraintProjector(robot, c)
    rng = np.random.default_rng(3)
    for q in robot.random_configurations(rng, 5):
        np.testing.assert_allclose(P.residual(q), c.residual(robot.fk(q)), atol=1e-12)
        np.testing.assert_allclose(P.jacobian(q), numeric_jacobian(P, q), atol=1e-6)
        assert P.jacobian(q).shape == (c.n_rows, 7)


def test_projection_lands_on_the_manifold_near_the_start(slide_task):
    t = slide_task
    P = ConstraintProjector(t.robot, t.constraint)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q0 = t.q_start + rng.normal(0.0, 0.15, 7)
        q, ok = P.project(q0)
        assert ok
        X = t.robot.fk(q)
        assert t.constraint.satisfied_at(X)
        assert np.linalg.norm(t.constraint.residual(X)) <= P.options.tolerance
        assert t.robot.within_limits(q)
        # the upright solution, not the flipped one
        assert t.constraint.tilt(X) < 1e-3


def test_projection_reports_failure_with_one_iteration(slide_task):
    t = slide_task
    P = ConstraintProjector(t.robot, t.constraint, ProjectionOptions(max_iterations=1))
    q0 = t.q_start.copy()
    q0[6] += 1.0  # joint 7 turns about the horizontal approach axis: the cup tips over
    _, ok = P.project(q0)
    assert not ok
    assert not P.satisfied(q0)


def test_satisfied_follows_the_tolerances(slide_task):
    t = slide_task
    P = ConstraintProjector(t.robot, t.constraint)
    assert P.satisfied(t.q_start)
    q = t.q_start.copy()
    q[6] += 0.05  # tilt 0.05 rad < 0.1
    assert P.satisfied(q) == t.constraint.satisfied_at(t.robot.fk(q)) is True
    q[6] += 0.1
    assert P.satisfied(q) == t.constraint.satisfied_at(t.robot.fk(q)) is False


@pytest.mark.parametrize("kwargs", [{"tolerance": 0.0}, {"tolerance": float("nan")},
                                    {"max_iterations": 0}, {"damping": -1.0}])
def test_bad_projection_options_raise(kwargs):
    with pytest.raises(ValueError):
        ProjectionOptions(**kwargs)
