"""TOPP-RA timing of joint paths (rad) under the Panda's limits (rad/s, rad/s^2)."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.shared.errors import FolifarmError
from folifarm.shared.robot import home_configuration
from folifarm.shared.timing import (
    TimingOptions,
    default_limits,
    task_start_times,
    time_parameterise,
    time_plan,
)


def _path() -> np.ndarray:
    q0 = home_configuration()
    rng = np.random.default_rng(4)
    return q0 + np.cumsum(rng.normal(0.0, 0.05, (40, 7)), axis=0)


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_rest_to_rest_within_limits(scale: float) -> None:
    P = _path()
    tr = time_parameterise(P, TimingOptions(velocity_scale=scale, acceleration_scale=scale))
    t = np.linspace(0.0, tr.duration, 4000)
    q, qd, qdd = tr.sample(t)
    np.testing.assert_allclose(q[0], P[0], atol=1e-9)
    np.testing.assert_allclose(q[-1], P[-1], atol=1e-6)
    assert np.abs(qd[[0, -1]]).max() < 1e-6
    assert np.all(np.abs(qd) <= default_limits().velocity * scale * 1.01)
    assert np.all(np.abs(qdd) <= default_limits().acceleration * scale * 1.02)
    assert tr.peak_acceleration_ratio <= 1.0
    # Near time-optimal: some joint gets within 10 % of its velocity or acceleration limit.
    assert (np.max(np.abs(qd) / (default_limits().velocity * scale)) > 0.9
            or np.max(np.abs(qdd) / (default_limits().acceleration * scale)) > 0.9)


def test_spline_stays_near_the_polyline() -> None:
    P = _path()
    tr = time_parameterise(P)
    q, _, _ = tr.sample(np.linspace(0.0, tr.duration, 4000))
    dense = np.concatenate([np.linspace(P[k], P[k + 1], 50) for k in range(len(P) - 1)])
    gap = np.min(np.linalg.norm(q[:, None, :] - dense[None, :, :], axis=2), axis=1)
    assert gap.max() < 0.005


def test_slower_limits_take_longer_and_plans_concatenate() -> None:
    P = _path()
    fast, slow = time_parameterise(P), time_parameterise(P, TimingOptions(0.5, 0.5))
    assert slow.duration > 1.3 * fast.duration  # sqrt(2) where acceleration bounds
    trs = time_plan([P, P[::-1], P[:1]])
    starts = task_start_times(trs)
    assert starts[0] == 0.0 and trs[2].duration == 0.0
    np.testing.assert_allclose(np.diff(starts), [t.duration for t in trs])


def test_bad_input() -> None:
    with pytest.raises(FolifarmError, match="velocity_scale"):
        TimingOptions(velocity_scale=0.0)
    with pytest.raises(FolifarmError, match=r"\[n, 7\]"):
        time_parameterise(np.zeros((3, 6)))
