"""A motion-planning job: one task of a task sequence, as the coordinator hands it out.

Frames and units: configurations in rad (the robot's joint order); ``means`` ``[k, dof]`` and
``choleskys`` ``[k, dof, dof]`` (lower-triangular ``L`` with ``Σ = L Lᵀ``) are the task's
distribution list (paper Sec. IV-A); ``time_limit`` in s; ``step_size`` (rad, L2) bounds
every step of the path (the coordinator checks it, :mod:`folifarm.coordinator.dispatch.verify`).
The worker finds the manifold's scene, object state and constraint in the problem named
by ``problem_key`` (:attr:`Problem.cache_key`). On the wire (:mod:`folifarm.shared.wire`)
``manifold`` is the pair ``[foliation index, co-parameter index]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import MessageError
from folifarm.shared.problem import ManifoldRef
from folifarm.shared.wire import OPTIONAL, WireMessage, array, bounded, custom

SEED_MAX = 2**63 - 1
"""Largest seed on the wire (seeds are non-negative 64-bit signed integers)."""

DEFAULT_STEP_SIZE = 0.1
"""Largest joint-space step (rad, L2) between two waypoints of a job's path, by default."""
MAX_STEP_SIZE = 10.0


def _manifold_out(m: ManifoldRef) -> list[int]:
    return [m.foliation, m.coparam]


def _manifold_in(v: Any) -> ManifoldRef:
    if (not isinstance(v, list) or len(v) != 2
            or not all(isinstance(i, int) and not isinstance(i, bool) for i in v)):
        raise ValueError("must be [foliation index, co-parameter index] (two ints)")
    return ManifoldRef(v[0], v[1])


@dataclass(frozen=True)
class MotionJob(WireMessage):
    job_id: str = field(metadata=bounded(64))
    problem_key: str = field(metadata=bounded(64))
    manifold: ManifoldRef = field(metadata=custom(_manifold_out, _manifold_in))
    start: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 1))
    goal: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 1))
    means: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 2))
    choleskys: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 3))
    rho: float = 0.0
    time_limit: float = 2.0
    seed: int = 0
    attempt: int = 0
    step_size: float = DEFAULT_STEP_SIZE
    classifier: str | None = field(default=None, metadata={**OPTIONAL, **bounded(64)})
    """Key of the roadmap's :class:`~folifarm.shared.components.ComponentModel` (served
    on ``<p>/problem/<key>``): the worker streams per-component tag counts instead of raw
    samples (absent or nil: raw samples)."""
    lease: str = field(default="", metadata={**OPTIONAL, **bounded(64)})
    """The offer's lease token (set by the coordinator's dispatcher on each offer): the
    worker's feedback batches and result for this attempt carry it back, and the
    coordinator counts nothing without it (issue 26: results forged under another
    worker's id, or for jobs never offered, are ignored). Empty in jobs not offered."""

    @property
    def n_gaussians(self) -> int:
        return int(len(self.means))

    def covariances(self) -> NDArray[np.float64]:
        L = self.choleskys
        return np.einsum("kij,klj->kil", L, L)

    def wire_check(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`MessageError` unless the job is well formed."""
        dof = len(self.start)
        if self.goal.shape != (dof,):
            raise MessageError("motion job: start and goal differ in size")
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.goal))):
            raise MessageError("motion job: start or goal contains NaN or inf")
        k = len(self.means)
        if self.means.shape != (k, dof) or self.choleskys.shape != (k, dof, dof):
            raise MessageError("motion job: means must be [k, dof] and choleskys [k, dof, dof]")
        if not (np.all(np.isfinite(self.means)) and np.all(np.isfinite(self.choleskys))):
            raise MessageError("motion job: a Gaussian contains NaN or inf")
        if not 0.0 <= self.rho <= 1.0:
            raise MessageError(f"motion job: rho {self.rho} outside [0, 1]")
        if self.rho > 0.0 and k == 0:
            raise MessageError(f"motion job: rho {self.rho} > 0 needs at least one Gaussian "
                               "(the distribution list is empty)")
        if k and not np.all(np.diagonal(self.choleskys, axis1=1, axis2=2) > 0.0):
            bad = int(np.flatnonzero(~np.all(np.diagonal(self.choleskys, axis1=1, axis2=2)
                                             > 0.0, axis=1))[0])
            raise MessageError(f"motion job: Cholesky factor {bad} has a diagonal entry <= 0 "
                               "(a singular or malformed covariance)")
        if not (self.time_limit > 0.0 and np.isfinite(self.time_limit)):
            raise MessageError(f"motion job: time limit {self.time_limit} must be positive")
        if not 0 <= self.seed <= SEED_MAX:
            raise MessageError(f"motion job: seed {self.seed} outside [0, 2**63 - 1]")
        if not 0.0 < self.step_size <= MAX_STEP_SIZE:
            raise MessageError(f"motion job: step size {self.step_size} outside (0, "
                               f"{MAX_STEP_SIZE:g}] rad")
        if self.attempt < 0:
            raise MessageError(f"motion job: attempt {self.attempt} is negative")
