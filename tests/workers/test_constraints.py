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


@pytest.mark.parametrize("n", [3, 4])
def test_written_out_solve_matches_numpy(n):
    from folifarm.workers.constraints import _spd_solve

    rng = np.random.default_rng(n)
    for _ in range(20):
        J = rng.normal(size=(n, 7))
        J[0] *= 1e-4  # nearly singular, as J Jᵀ of the 3-row axis error is
        A, b = J @ J.T, rng.normal(size=n)
        np.testing.assert_allclose(_spd_solve(A.tolist(), b.tolist(), 1e-6),
                                   np.linalg.solve(A + 1e-6 * np.eye(n), b), rtol=1e-7)


def test_projection_against_a_joint_limit_converges_fast(slide_task):
    """Joint 7 starts at its lower limit and the Newton step pushes it further out: the
    active set drops it from the step instead of crawling along the limit."""
    t = slide_task
    P = ConstraintProjector(t.robot, t.constraint)
    lower = t.robot.lower
    rng = np.random.default_rng(5)
    counts = []
    for _ in range(20):
        q0 = t.q_start + rng.normal(0.0, 0.05, 7)
        q0[6] = lower[6]
        q_on, ok = P.project(q0)
        if not ok:
            continue
        q1 = q_on + rng.normal(0.0, 0.05, 7)
        q1[6] = lower[6] - 0.05  # clipped to the limit first
        e0 = P.evaluations
        q, ok = P.project(q1)
        counts.append(P.evaluations - e0)
        assert ok and t.robot.within_limits(q)
        assert t.constraint.satisfied_at(t.robot.fk(q))
    assert len(counts) >= 10
    assert np.median(counts) <= 5


@pytest.mark.parametrize("sliding", [False, True])
def test_projection_returns_the_jacobian_and_tangent_steps_stay_close(robot, slide_task,
                                                                      sliding):
    t = slide_task
    c = t.constraint if sliding else ManifoldConstraint.for_grasp(side_grasp(), 0.1)
    P = ConstraintProjector(robot, c)
    rng = np.random.default_rng(6)
    for _ in range(10):
        q, ok, J = P.project_with_jacobian(t.q_start + rng.normal(0.0, 0.1, 7))
        assert ok and J is not None
        np.testing.assert_allclose(J, P.jacobian(q), atol=1e-12)
        d = rng.normal(size=7)
        d *= 0.09 / np.linalg.norm(d)
        s = P.tangent(J, d)
        np.testing.assert_allclose(J @ s, 0.0, atol=1e-5)  # first order: stays on
        assert s @ d >= 0  # never against the requested direction
        # second order off the manifold: far closer than the plain step
        assert np.linalg.norm(P.residual(q + s)) < 0.5 * np.linalg.norm(P.residual(q + d)) + 1e-6
