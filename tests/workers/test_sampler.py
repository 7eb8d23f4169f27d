"""ρ-biased sampling: the Gaussians are followed exactly, bad inputs are refused."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from folifarm.workers.sampler import BiasedSampler, Gaussian

LOWER = -np.ones(7) * 2.0
UPPER = np.ones(7) * 2.0


def random_spd(rng: np.random.Generator, scale: float) -> np.ndarray:
    A = rng.normal(size=(7, 7)) * scale
    return A @ A.T + 1e-3 * np.eye(7)


def test_rho_one_samples_follow_the_gaussians():
    rng = np.random.default_rng(10)
    means = [np.full(7, -1.0), np.full(7, 1.0)]
    covs = [random_spd(rng, 0.05), random_spd(rng, 0.08)]
    s = BiasedSampler(LOWER, UPPER, 1.0, list(zip(means, covs, strict=True)),
                      np.random.default_rng(11))
    X = s.sample_many(6000)
    side = X.mean(axis=1) > 0  # the two means are far apart: each sample's component
    assert abs(side.mean() - 0.5) < 0.03  # chosen uniformly
    for k, members in enumerate((X[~side], X[side])):
        np.testing.assert_allclose(members.mean(axis=0), means[k], atol=0.02)
        np.testing.assert_allclose(np.cov(members.T), covs[k], atol=0.01)
        # whitened samples are standard normal (KS test on every coordinate)
        Z = np.linalg.solve(np.linalg.cholesky(covs[k]), (members - means[k]).T).T
        for j in range(7):
            assert stats.kstest(Z[:, j], "norm").pvalue > 1e-3


def test_rho_zero_is_uniform_within_limits():
    s = BiasedSampler(LOWER, UPPER, 0.0, [], np.random.default_rng(0))
    X = s.sample_many(4000)
    assert np.all(X >= LOWER) and np.all(X <= UPPER)
    assert stats.kstest(X[:, 3], stats.uniform(-2.0, 4.0).cdf).pvalue > 1e-3


def test_mixed_rho_uses_gaussians_in_proportion():
    g = Gaussian(np.full(7, 10.0), np.eye(7) * 1e-4)  # far outside the limits: easy to spot
    s = BiasedSampler(LOWER, UPPER, 0.3, [g], np.random.default_rng(2))
    share = (s.sample_many(5000)[:, 0] > 5.0).mean()
    assert abs(share - 0.3) < 0.03


def test_same_seed_same_samples():
    g = [(np.zeros(7), np.eye(7) * 0.01)]
    a = BiasedSampler(LOWER, UPPER, 0.5, g, np.random.default_rng(5)).sample_many(50)
    b = BiasedSampler(LOWER, UPPER, 0.5, g, np.random.default_rng(5)).sample_many(50)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("rho", [-0.1, 1.5, float("nan"), float("inf"), "0.5"])
def test_rho_outside_unit_interval_raises(rho):
    with pytest.raises(ValueError, match="rho"):
        BiasedSampler(LOWER, UPPER, rho, [(np.zeros(7), np.eye(7))], np.random.default_rng())


def test_empty_list_with_positive_rho_raises():
    with pytest.raises(ValueError, match="at least one Gaussian"):
        BiasedSampler(LOWER, UPPER, 0.8, [], np.random.default_rng())


@pytest.mark.parametrize("mean, cov, match", [
    (np.zeros(7), -np.eye(7), "positive definite"),
    (np.zeros(7), np.diag([1, 1, 1, 1, 1, 1, 0.0]), "positive definite"),
    (np.zeros(7), np.triu(np.ones((7, 7))), "symmetric"),
    (np.full(7, np.nan), np.eye(7), "NaN"),
    (np.zeros(7), np.full((7, 7), np.inf), "NaN or inf"),
    (np.zeros(6), np.eye(6), "6-D"),
    (np.zeros(7), np.eye(6), "7x7"),
])
def test_malformed_gaussians_raise(mean, cov, match):
    with pytest.raises(ValueError, match=match):
        BiasedSampler(LOWER, UPPER, 0.5, [(mean, cov)], np.random.default_rng())
