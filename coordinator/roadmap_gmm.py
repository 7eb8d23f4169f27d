"""Gaussian components of the FoliatedRepMap: Dirichlet-process GMM fit and batch lookup
(SPEC §3.2 and §3.6; paper Sec. IV-B, Fig. 4 (2)).

The mixture is fitted with scikit-learn's ``BayesianGaussianMixture`` (Dirichlet-process
weight prior, full covariances) on a random subsample of the waypoints, then the components
no waypoint of the whole dataset falls in, or whose weight is negligible, are dropped.
What the lookup needs is kept as plain numpy arrays (:class:`GaussianComponents`), so a saved
roadmap never needs scikit-learn again.

Lookup ("component of a configuration") is the weighted maximum posterior, exactly as
``BayesianGaussianMixture.predict`` computes it: ``argmax_k log_prior[k] + log N_k(q)`` with
``log N_k(q) = log_det[k] - (d log 2π + |(q - μ_k) P_k|²) / 2``, ``P_k`` the Cholesky factor of
the precision matrix, ``log_det[k] = Σ log diag P_k`` and ``log_prior[k]`` the variational
expectation of the log weight plus the Wishart correction scikit-learn adds
(``E[log π_k] - d/2 log ν_k + (E[log|Λ_k|] + d log 2 ... - d/β_k) / 2``).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_triangular
from scipy.special import digamma

from folifarm.shared.components import (
    LOOKUP_BATCH,
    ComponentModel,
    QuadraticForm,
    log_posterior,
    lookup,
    quadratic_form,
)

LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class GmmOptions:
    """Options of the Dirichlet-process mixture fit.

    ``max_components``: upper bound K of the truncated Dirichlet process (the model picks how
    many it uses). ``subsample``: waypoints the fit sees (all when larger than the dataset).
    ``max_iter``/``tol``: variational EM limits. ``reg_covar`` (rad²): added to every
    covariance's diagonal (keeps them positive-definite). ``min_weight``: components lighter
    than this, or holding no waypoint, are dropped. ``concentration``: Dirichlet-process
    concentration prior (``None``: scikit-learn's ``1 / max_components``).
    """

    max_components: int = 400
    subsample: int = 40_000
    max_iter: int = 100
    tol: float = 1e-3
    reg_covar: float = 1e-4
    min_weight: float = 1e-5
    concentration: float | None = None
    n_init: int = 1


@dataclass(frozen=True)
class GaussianComponents:
    """The mixture's components as arrays (K components in ``dof`` dimensions, rad)."""

    means: NDArray[np.float64] = field(repr=False)  # [K, d]
    covariances: NDArray[np.float64] = field(repr=False)  # [K, d, d]
    precision_cholesky: NDArray[np.float64] = field(repr=False)  # [K, d, d]
    weights: NDArray[np.float64] = field(repr=False)  # [K], sums to 1
    log_det: NDArray[np.float64] = field(repr=False)  # [K]: Σ log diag precision_cholesky
    log_prior: NDArray[np.float64] = field(repr=False)  # [K]: additive term of the posterior

    @property
    def n_components(self) -> int:
        return int(len(self.means))

    @property
    def dof(self) -> int:
        return int(self.means.shape[1])

    def covariance_cholesky(self) -> NDArray[np.float64]:
        """Lower Cholesky factors ``L`` of the covariances, ``[K, d, d]`` (sampling:
        ``mean + L z``, SPEC §4)."""
        return np.linalg.cholesky(self.covariances)

    def _whitened(self, Q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(q - μ_k) P_k`` for every q and k: ``[n, K, d]``."""
        K, d = self.n_components, self.dof
        # one BLAS product [n, d] @ [d, K*d] instead of a K-fold einsum
        P_all = np.ascontiguousarray(self.precision_cholesky.transpose(1, 0, 2)).reshape(d, K * d)
        QP = (Q @ P_all).reshape(len(Q), K, d)
        MP = np.einsum("ki,kij->kj", self.means, self.precision_cholesky)
        return QP - MP[None]

    @cached_property
    def _quadratic_form(self) -> QuadraticForm:
        """The Mahalanobis terms as one quadratic form (:func:`shared.components.quadratic_form
        <folifarm.shared.components.quadratic_form>`: the workers' lookup is the same code)."""
        return quadratic_form(self.precision_cholesky, self.means)

    def log_posterior(self, Q: NDArray[np.float64], batch: int = 4096) -> NDArray[np.float64]:
        """Unnormalised weighted log posterior ``[n, K]`` of each configuration.

        The Mahalanobis terms of all components come from two matrix products (quadratic
        monomials of ``q`` times the precisions, ``q`` times ``Σ⁻¹μ``) instead of whitening
        ``q`` for every component."""
        const = self.log_det + self.log_prior - 0.5 * self.dof * LOG_2PI
        return log_posterior(Q, self._quadratic_form, const, batch)

    def lookup(self, Q: NDArray[np.float64], batch: int = LOOKUP_BATCH) -> NDArray[np.int64]:
        """Component of each configuration (weighted maximum posterior), ``[n]``."""
        const = self.log_det + self.log_prior - 0.5 * self.dof * LOG_2PI
        return lookup(Q, self._quadratic_form, const, batch)

    @cached_property
    def model(self) -> ComponentModel:
        """What the workers' lookup needs, as a wire message (their counts then equal this
        lookup's); one object per components (its bytes are cached by the farm)."""
        return ComponentModel(self.means, self.precision_cholesky, self.log_det,
                              self.log_prior)

    def mahalanobis(self, Q: NDArray[np.float64], components: NDArray[np.int64]
                    ) -> NDArray[np.float64]:
        """Mahalanobis distance of each ``Q[i]`` to ``components[i]`` (unitless)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        c = np.asarray(components, dtype=np.int64)
        y = np.einsum("ni,nij->nj", Q - self.means[c], self.precision_cholesky[c])
        return np.sqrt(np.einsum("nj,nj->n", y, y))

    def select(self, keep: NDArray[np.int64]) -> GaussianComponents:
        """The components ``keep`` (weights renormalised; ``log_prior`` unchanged so the
        posterior argmax among the kept ones is unaffected)."""
        w = self.weights[keep]
        return GaussianComponents(self.means[keep], self.covariances[keep],
                                  self.precision_cholesky[keep], w / w.sum(),
                                  self.log_det[keep], self.log_prior[keep])


@dataclass(frozen=True)
class GmmFit:
    """Result of :func:`fit_components`. ``estimator`` is the fitted scikit-learn model
    (not saved; for diagnostics and tests), ``kept`` the indices of its components that
    ``components`` holds, ``labels`` the component of every input waypoint."""

    components: GaussianComponents
    labels: NDArray[np.int64] = field(repr=False)
    kept: NDArray[np.int64] = field(repr=False)
    estimator: object = field(repr=False)
    converged: bool
    n_iter: int
    n_fit_points: int
    fit_seconds: float
    predict_seconds: float


def precision_cholesky_of(covariances: NDArray[np.float64]) -> NDArray[np.float64]:
    """Upper factor ``P`` with ``P Pᵀ = Σ⁻¹`` (scikit-learn's convention), ``[K, d, d]``."""
    d = covariances.shape[-1]
    L = np.linalg.cholesky(covariances)
    return np.stack([solve_triangular(Lk, np.eye(d), lower=True).T for Lk in L])


def components_from_estimator(est) -> GaussianComponents:
    """Extract :class:`GaussianComponents` from a fitted ``BayesianGaussianMixture``
    (Dirichlet-process prior, full covariances)."""
    d = est.means_.shape[1]
    a, b = est.weight_concentration_
    dsum = digamma(a + b)
    log_w = digamma(a) - dsum + np.concatenate([[0.0], np.cumsum(digamma(b) - dsum)[:-1]])
    nu = est.degrees_of_freedom_
    log_lambda = d * np.log(2.0) + np.sum(digamma(0.5 * (nu[None] - np.arange(d)[:, None])), 0)
    log_prior = log_w - 0.5 * d * np.log(nu) + 0.5 * (log_lambda - d / est.mean_precision_)
    P = np.asarray(est.precisions_cholesky_, dtype=float)
    log_det = np.sum(np.log(np.diagonal(P, axis1=1, axis2=2)), axis=1)
    w = np.asarray(est.weights_, dtype=float)
    return GaussianComponents(np.asarray(est.means_, float).copy(),
                              np.asarray(est.covariances_, float).copy(), P.copy(),
                              w / w.sum(), log_det, log_prior)


def _ensure_positive_definite(c: GaussianComponents, floor: float) -> GaussianComponents:
    """Raise every covariance eigenvalue to at least ``floor`` (rad²) where needed."""
    eig = np.linalg.eigvalsh(c.covariances)
    bad = np.flatnonzero(eig.min(axis=1) < floor)
    if len(bad) == 0:
        return c
    cov = c.covariances.copy()
    for k in bad:
        vals, vecs = np.linalg.eigh(cov[k])
        cov[k] = (vecs * np.maximum(vals, floor)) @ vecs.T
    P = precision_cholesky_of(cov)
    log_det = np.sum(np.log(np.diagonal(P, axis1=1, axis2=2)), axis=1)
    return GaussianComponents(c.means, cov, P, c.weights, log_det, c.log_prior)


def fit_components(X: NDArray[np.float64], options: GmmOptions, rng: np.random.Generator
                   ) -> GmmFit:
    """Fit the Dirichlet-process GMM on a subsample of ``X`` [n, d] and label every row."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import BayesianGaussianMixture

    X = np.asarray(X, dtype=float)
    n = len(X)
    fit_idx = (rng.choice(n, size=options.subsample, replace=False)
               if options.subsample < n else np.arange(n))
    est = BayesianGaussianMixture(
        n_components=min(options.max_components, len(fit_idx)), covariance_type="full",
        weight_concentration_prior_type="dirichlet_process",
        weight_concentration_prior=options.concentration, max_iter=options.max_iter,
        tol=options.tol, reg_covar=options.reg_covar, n_init=options.n_init,
        init_params="k-means++", random_state=int(rng.integers(2**31 - 1)))
    t0 = time.perf_counter()
    with warnings.catch_warnings():  # not converging within max_iter is expected and recorded
        warnings.simplefilter("ignore", ConvergenceWarning)
        est.fit(X[fit_idx])
    t1 = time.perf_counter()
    full = components_from_estimator(est)
    labels_full = full.lookup(X)
    held = np.bincount(labels_full, minlength=full.n_components)
    kept = np.flatnonzero((held > 0) & (full.weights >= options.min_weight))
    comps = _ensure_positive_definite(full.select(kept), options.reg_covar * 0.5)
    remap = np.full(full.n_components, -1, dtype=np.int64)
    remap[kept] = np.arange(len(kept))
    labels = remap[labels_full]
    lost = labels < 0
    if np.any(lost):  # waypoints of dropped (negligible) components: nearest kept one
        labels[lost] = comps.lookup(X[lost])
    t2 = time.perf_counter()
    return GmmFit(comps, labels, kept, est, bool(est.converged_), int(est.n_iter_),
                  int(len(fit_idx)), t1 - t0, t2 - t1)
