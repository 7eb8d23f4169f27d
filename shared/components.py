"""The roadmap's Gaussian components as a wire message, and the one lookup (configuration →
component) that both the coordinator and the workers run (SPEC §3.6, §5; paper Sec. IV-B).

Workers classify the samples they stream into the roadmap's components themselves and send
per-component tag counts ``[K, n_tags]`` (:class:`~folifarm.shared.messages.FeedbackBatch`
``counts``), so that the coordinator only adds small arrays (issue 14). For those counts to
equal what the coordinator would count from the raw samples, the lookup is this module's
code on both sides: :class:`~folifarm.coordinator.roadmap_gmm.GaussianComponents` delegates
to :func:`quadratic_form` and :func:`log_posterior`.

Lookup = weighted maximum posterior ``argmax_k const_k − ½ ‖(q − μ_k) P_k‖²`` with
``const_k = log_det_k + log_prior_k − d/2 · log 2π``; the Mahalanobis term of every
component is one matrix product with the quadratic monomials of ``q``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import MessageError
from folifarm.shared.tags import SampleTag
from folifarm.shared.wire import OPTIONAL, WireMessage, array, custom

LOG_2PI = float(np.log(2.0 * np.pi))
N_TAGS = len(SampleTag)
"""Columns of a tag-count array (one per :class:`SampleTag`, in value order)."""
LOOKUP_BATCH = 2048
"""Configurations classified per matrix product (bounded temporary memory)."""
MAX_COMPONENTS = 65_536

QuadraticForm = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                      NDArray[np.int64], NDArray[np.int64]]


def quadratic_form(precision_cholesky: NDArray[np.float64], means: NDArray[np.float64]
                   ) -> QuadraticForm:
    """``(A, bᵀ, c, i, j)`` with ``‖(q − μ_k) P_k‖² = qᵀA_k q − 2 b_kᵀ q + c_k``, ``A``
    flattened over the upper triangle ``(i, j)`` (off-diagonal entries doubled)."""
    P = precision_cholesky
    dof = means.shape[1]
    A = np.einsum("kij,klj->kil", P, P)  # precision matrices Σ⁻¹
    iu = np.triu_indices(dof)
    scale = np.where(iu[0] == iu[1], 1.0, 2.0)
    A_flat = (A[:, iu[0], iu[1]] * scale).T  # [d(d+1)/2, K]
    b = np.einsum("kij,kj->ki", A, means)  # [K, d]
    c = np.einsum("ki,ki->k", b, means)
    return A_flat, b.T.copy(), c, iu[0], iu[1]


def log_posterior(Q: NDArray[np.float64], form: QuadraticForm, const: NDArray[np.float64],
                  batch: int = 4096) -> NDArray[np.float64]:
    """Unnormalised weighted log posterior ``[n, K]`` of each configuration of ``Q``."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    A_flat, bT, c, i, j = form
    out = np.empty((len(Q), len(const)))
    for s in range(0, len(Q), batch):
        q = Q[s:s + batch]
        maha = (q[:, i] * q[:, j]) @ A_flat - 2.0 * (q @ bT) + c[None]
        out[s:s + batch] = const[None] - 0.5 * maha
    return out


def lookup(Q: NDArray[np.float64], form: QuadraticForm, const: NDArray[np.float64],
           batch: int = LOOKUP_BATCH) -> NDArray[np.int64]:
    """Component of each configuration of ``Q`` ``[n, d]`` (weighted max posterior)."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    out = np.empty(len(Q), dtype=np.int64)
    for s in range(0, len(Q), batch):
        out[s:s + batch] = np.argmax(log_posterior(Q[s:s + batch], form, const, batch),
                                     axis=1)
    return out


def tag_counts(components: NDArray[np.int64], tags: NDArray[np.uint8], n_components: int
               ) -> NDArray[np.int64]:
    """``[K, N_TAGS]``: how many samples of each component carry each tag."""
    flat = np.asarray(components, np.int64) * N_TAGS + np.asarray(tags, np.int64)
    return np.bincount(flat, minlength=n_components * N_TAGS).reshape(n_components, N_TAGS)


def check_counts(counts: NDArray[np.int64], what: str) -> None:
    """Raise :class:`MessageError` unless ``counts`` is a ``[K, N_TAGS]`` array of
    non-negative counts."""
    if counts.ndim != 2 or counts.shape[1] != N_TAGS or not 0 < counts.shape[0] <= MAX_COMPONENTS:
        raise MessageError(f"{what}: counts must be [components, {N_TAGS}]")
    if counts.size and int(counts.min()) < 0:
        raise MessageError(f"{what}: negative count")


def _counts_out(c: NDArray[np.int64] | None) -> dict | None:
    if c is None:
        return None
    c = np.asarray(c)
    rows = np.flatnonzero(c.any(axis=1)).astype(np.int32)
    sub = c[rows]
    if sub.size and int(sub.min()) < 0:
        raise ValueError("negative tag count")
    kind = np.uint64 if sub.size and int(sub.max()) >= 2**32 else np.uint32
    return {"components": int(c.shape[0]), "rows": rows, "counts": sub.astype(kind)}


def _counts_in(v: object) -> NDArray[np.int64] | None:
    if v is None:
        return None
    if not isinstance(v, dict) or set(v) != {"components", "rows", "counts"}:
        raise ValueError("must be a map {components, rows, counts}")
    K, rows, cnt = v["components"], v["rows"], v["counts"]
    if isinstance(K, bool) or not isinstance(K, int) or not 0 < K <= MAX_COMPONENTS:
        raise ValueError(f"components must be an int in [1, {MAX_COMPONENTS}]")
    if (not isinstance(rows, np.ndarray) or rows.ndim != 1 or rows.dtype.kind not in "iu"
            or not isinstance(cnt, np.ndarray) or cnt.dtype.kind not in "iu"
            or cnt.shape != (len(rows), N_TAGS)):
        raise ValueError(f"rows must be an int array [m] and counts an int array [m, {N_TAGS}]")
    if len(rows) and (int(rows.min()) < 0 or int(rows.max()) >= K
                      or np.any(np.diff(rows.astype(np.int64)) <= 0)):
        raise ValueError("rows must be increasing component indices below components")
    if cnt.size and (int(cnt.min()) < 0 or int(cnt.max()) >= 2**62):
        raise ValueError("counts must be non-negative")
    out = np.zeros((K, N_TAGS), np.int64)
    out[rows.astype(np.int64)] = cnt
    return out


SPARSE_COUNTS = {**OPTIONAL, **custom(_counts_out, _counts_in)}
"""Field metadata of an optional ``[K, N_TAGS]`` count array: on the wire only the
components with a sample, ``{"components": K, "rows": int32 [m], "counts": uint32 [m,
N_TAGS]}`` (a batch touches few of the roadmap's components); decoded dense, int64."""


@dataclass(frozen=True)
class ComponentModel(WireMessage):
    """What the lookup needs of a roadmap's ``K`` components in ``d`` joints (rad):
    ``means`` ``[K, d]``, precision Cholesky factors ``P_k`` ``[K, d, d]``, ``log_det``
    ``[K]`` (``Σ log diag P_k``) and ``log_prior`` ``[K]`` (the additive term of the
    posterior). Served by the coordinator next to the problems (content-keyed) and fetched
    once by each worker that gets a job naming it (``MotionJob.classifier``)."""

    KIND: ClassVar[str] = "components"
    means: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 2))
    precision_cholesky: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 3))
    log_det: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 1))
    log_prior: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 1))

    @property
    def n_components(self) -> int:
        return int(len(self.means))

    @property
    def dof(self) -> int:
        return int(self.means.shape[1])

    def wire_check(self) -> None:
        K = len(self.means)
        d = self.means.shape[1] if self.means.ndim == 2 else -1
        if not 0 < K <= MAX_COMPONENTS or d < 1:
            raise MessageError("components: means must be [K, dof] with K ≥ 1")
        if (self.precision_cholesky.shape != (K, d, d) or self.log_det.shape != (K,)
                or self.log_prior.shape != (K,)):
            raise MessageError("components: precision_cholesky [K, d, d], log_det [K] and "
                               "log_prior [K] must match means [K, d]")
        for name in ("means", "precision_cholesky", "log_det", "log_prior"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise MessageError(f"components: {name} contains NaN or inf")

    @cached_property
    def form(self) -> QuadraticForm:
        return quadratic_form(self.precision_cholesky, self.means)

    @cached_property
    def const(self) -> NDArray[np.float64]:
        return self.log_det + self.log_prior - 0.5 * self.dof * LOG_2PI

    def lookup(self, Q: NDArray[np.float64]) -> NDArray[np.int64]:
        """Component of each configuration of ``Q`` ``[n, dof]``."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if Q.shape[1] != self.dof:
            raise ValueError(f"configurations have {Q.shape[1]} joints, components {self.dof}")
        return lookup(Q, self.form, self.const)

    def count(self, Q: NDArray[np.float64], tags: NDArray[np.uint8]) -> NDArray[np.int64]:
        """``[K, N_TAGS]`` tag counts of the samples ``Q`` ``[n, dof]`` with ``tags``."""
        if len(Q) == 0:
            return np.zeros((self.n_components, N_TAGS), np.int64)
        return tag_counts(self.lookup(Q), tags, self.n_components)
