"""The compiled projection equals the Pinocchio one (same iteration, rounding apart)."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.shared.constraint import ManifoldConstraint
from folifarm.workers.constraints import ConstraintProjector

from .conftest import side_grasp


@pytest.mark.parametrize("sliding", [False, True])
def test_compiled_projection_matches_pinocchio(robot, slide_task, sliding):
    c = slide_task.constraint if sliding else ManifoldConstraint.for_grasp(side_grasp(), 0.1)
    fast = ConstraintProjector(robot, c)
    slow = ConstraintProjector(robot, c)
    assert fast._compiled is not None
    slow._compiled = None  # Pinocchio path
    rng = np.random.default_rng(8)
    converged = 0
    for k in range(60):
        scale = 0.05 if k % 2 else 0.6
        q0 = slide_task.q_start + rng.normal(0.0, scale, 7)
        if k % 5 == 0:
            q0[6] = robot.lower[6] - 0.05  # starts beyond a limit: clipped, active set
        qa, oka, Ja = fast.project_with_jacobian(q0)
        qb, okb, Jb = slow.project_with_jacobian(q0)
        assert oka == okb
        np.testing.assert_allclose(qa, qb, atol=1e-8)
        if oka:
            converged += 1
            np.testing.assert_allclose(Ja, Jb, atol=1e-8)
        assert fast.satisfied(qa) == slow.satisfied(qa)
        assert fast.satisfied(q0) == slow.satisfied(q0)
    assert converged >= 20
    assert fast.evaluations > 0
    on = np.array([fast.project(slide_task.q_start + rng.normal(0.0, 0.05, 7))[0]
                   for _ in range(12)])
    on = on[[slow.satisfied(q) for q in on]]
    assert len(on) >= 6
    assert fast.all_satisfied(on) and slow.all_satisfied(on)
    off = on.copy()
    off[len(on) // 2] = slide_task.q_start + 1.0
    assert not slow.satisfied(off[len(on) // 2])
    assert not fast.all_satisfied(off) and not slow.all_satisfied(off)
