"""A motion-planning job: one task of a task sequence, as the coordinator hands it out.

Frames and units: configurations in rad (the robot's joint order); ``means`` ``[k, dof]`` and
``choleskys`` ``[k, dof, dof]`` (lower-triangular ``L`` with ``Σ = L Lᵀ``) are the task's
distribution list (paper Sec. IV-A); ``time_limit`` in s. The worker finds the manifold's
scene, object state and constraint in the problem named by ``problem_key``
(:attr:`Problem.cache_key`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import MessageError
from folifarm.shared.problem import ManifoldRef


@dataclass(frozen=True)
class MotionJob:
    job_id: str
    problem_key: str
    manifold: ManifoldRef
    start: NDArray[np.float64] = field(repr=False)
    goal: NDArray[np.float64] = field(repr=False)
    means: NDArray[np.float64] = field(repr=False)
    choleskys: NDArray[np.float64] = field(repr=False)
    rho: float = 0.0
    time_limit: float = 2.0
    seed: int = 0
    attempt: int = 0

    @property
    def n_gaussians(self) -> int:
        return int(len(self.means))

    def covariances(self) -> NDArray[np.float64]:
        L = self.choleskys
        return np.einsum("kij,klj->kil", L, L)

    def to_wire(self) -> dict[str, Any]:
        return {"job_id": self.job_id, "problem_key": self.problem_key,
                "manifold": [self.manifold.foliation, self.manifold.coparam],
                "start": self.start, "goal": self.goal, "means": self.means,
                "choleskys": self.choleskys, "rho": self.rho, "time_limit": self.time_limit,
                "seed": self.seed, "attempt": self.attempt}

    @staticmethod
    def from_wire(body: Any) -> MotionJob:
        """Decode and validate; anything malformed raises :class:`MessageError`."""
        try:
            m = body["manifold"]
            job = MotionJob(
                job_id=str(body["job_id"]), problem_key=str(body["problem_key"]),
                manifold=ManifoldRef(int(m[0]), int(m[1])),
                start=np.asarray(body["start"], dtype=np.float64).reshape(-1),
                goal=np.asarray(body["goal"], dtype=np.float64).reshape(-1),
                means=np.asarray(body["means"], dtype=np.float64),
                choleskys=np.asarray(body["choleskys"], dtype=np.float64),
                rho=float(body["rho"]), time_limit=float(body["time_limit"]),
                seed=int(body["seed"]), attempt=int(body["attempt"]))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise MessageError(f"malformed motion job: {type(exc).__name__}: {exc}") from exc
        job.validate()
        return job

    def validate(self) -> None:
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
        if not (self.time_limit > 0.0 and np.isfinite(self.time_limit)):
            raise MessageError(f"motion job: time limit {self.time_limit} must be positive")
