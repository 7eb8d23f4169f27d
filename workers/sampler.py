"""ρ-biased configuration sampler (SPEC §4).

With probability ρ a Gaussian of the task's list is chosen uniformly and ``mean + L z`` is
drawn (``L`` the Cholesky factor of its covariance, ``z`` standard normal); otherwise the
sample is uniform within the joint limits. Gaussian samples are *not* clipped to the joint
limits (the planner tags those out of bounds), so the samples follow the given
distributions exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class Gaussian:
    """A joint-space normal distribution: ``mean`` ``[dof]`` (rad), ``covariance``
    ``[dof, dof]`` (rad²), symmetric positive definite. ``cholesky`` is computed on
    construction; a malformed distribution raises :class:`ValueError`."""

    mean: NDArray[np.float64]
    covariance: NDArray[np.float64]
    cholesky: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=float).reshape(-1)
        cov = np.asarray(self.covariance, dtype=float)
        if not np.all(np.isfinite(mean)):
            raise ValueError("Gaussian mean contains NaN or inf")
        if cov.shape != (mean.size, mean.size):
            raise ValueError(f"Gaussian covariance must be {mean.size}x{mean.size}, "
                             f"got shape {cov.shape}")
        if not np.all(np.isfinite(cov)):
            raise ValueError("Gaussian covariance contains NaN or inf")
        if not np.allclose(cov, cov.T, rtol=1e-8, atol=1e-12):
            raise ValueError("Gaussian covariance is not symmetric")
        try:
            L = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError as exc:
            raise ValueError("Gaussian covariance is not positive definite") from exc
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "covariance", cov)
        object.__setattr__(self, "cholesky", L)

    @property
    def dof(self) -> int:
        return int(self.mean.size)


def as_gaussians(items: Sequence[Gaussian | tuple[ArrayLike, ArrayLike]]) -> tuple[Gaussian, ...]:
    """Normalise a list of :class:`Gaussian` or ``(mean, covariance)`` pairs."""
    out = []
    for i, g in enumerate(items):
        if isinstance(g, Gaussian):
            out.append(g)
            continue
        try:
            mean, cov = g
        except (TypeError, ValueError) as exc:
            raise ValueError(f"distribution {i}: expected (mean, covariance)") from exc
        try:
            out.append(Gaussian(np.asarray(mean, float), np.asarray(cov, float)))
        except ValueError as exc:
            raise ValueError(f"distribution {i}: {exc}") from exc
    return tuple(out)


class BiasedSampler:
    """Draws configurations for the planner. ``rho`` in [0, 1]; ``gaussians`` must not be
    empty when ``rho > 0``; ``lower``/``upper`` are the joint limits (rad)."""

    def __init__(self, lower: ArrayLike, upper: ArrayLike, rho: float,
                 gaussians: Sequence[Gaussian | tuple[ArrayLike, ArrayLike]],
                 rng: np.random.Generator) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        if not (isinstance(rho, int | float) and np.isfinite(rho) and 0.0 <= rho <= 1.0):
            raise ValueError(f"rho must be a number in [0, 1], got {rho!r}")
        self.rho = float(rho)
        self.gaussians = as_gaussians(gaussians)
        if self.rho > 0 and not self.gaussians:
            raise ValueError("rho > 0 needs at least one Gaussian in the distribution list")
        for i, g in enumerate(self.gaussians):
            if g.dof != self.lower.size:
                raise ValueError(f"distribution {i}: {g.dof}-D, the robot has "
                                 f"{self.lower.size} joints")
        self.rng = rng
        self._dof = self.lower.size
        self._means = np.array([g.mean for g in self.gaussians]).reshape(-1, self._dof)
        self._chol = np.array([g.cholesky for g in self.gaussians]).reshape(
            -1, self._dof, self._dof)

    def sample(self) -> NDArray[np.float64]:
        """One configuration ``[dof]`` (rad)."""
        rng = self.rng
        if self.rho > 0 and rng.random() < self.rho:
            k = int(rng.integers(len(self._means)))
            return self._means[k] + self._chol[k] @ rng.standard_normal(self._dof)
        return rng.uniform(self.lower, self.upper)

    def sample_many(self, n: int) -> NDArray[np.float64]:
        """``n`` configurations ``[n, dof]`` (same distribution as :meth:`sample`)."""
        return np.array([self.sample() for _ in range(n)]).reshape(n, self._dof)
