"""Projection onto a grasp manifold (SPEC §4): damped Newton on the constraint residual.

The residual is :meth:`ManifoldConstraint.residual` of the tool pose ``X_WorldTool``:
the 3-row orientation error ``R a − e_z`` (``R`` = ``R_WorldTool``, ``a`` the object's axis
in the tool frame) plus, when sliding, the height row ``z_object − slide_height`` (m).
Its Jacobian comes from the tool's ``LOCAL_WORLD_ALIGNED`` Jacobian ``[J_v; J_w]``:

* ``d(R a)/dq = −[R a]_× J_w`` (the axis turns with the tool's angular velocity);
* ``d z_object/dq = J_v[z] + (ω × R o)_z`` with ``o`` the object origin in the tool frame,
  i.e. ``J_v[2] + (R o)_y J_w[0] − (R o)_x J_w[1]``.

A step is ``dq = −Jᵀ (J Jᵀ + λ² I)⁻¹ r`` (damped least squares; ``J Jᵀ`` is singular along
the axis itself, the damping handles it), limited to ``max_step`` (rad, L2) and clipped into
the joint limits. The projection succeeds when ``‖r‖ ≤ tolerance`` (unitless for the axis
rows, ≈ rad of tilt; m for the height row) within ``max_iterations``, and the result also
satisfies the constraint's own tolerances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.robot import Robot


@dataclass(frozen=True)
class ProjectionOptions:
    """``tolerance``: residual norm at which projection stops; ``max_iterations``: Newton
    steps at most; ``damping``: λ of the damped least squares; ``max_step``: largest joint
    step per iteration (rad, L2)."""

    tolerance: float = 1e-4
    max_iterations: int = 30
    damping: float = 1e-3
    max_step: float = 0.5

    def __post_init__(self) -> None:
        for name in ("tolerance", "damping", "max_step"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"ProjectionOptions.{name} must be positive, got {v}")
        if self.max_iterations < 1:
            raise ValueError("ProjectionOptions.max_iterations must be at least 1")


class ConstraintProjector:
    """Residual, Jacobian and projection of one :class:`ManifoldConstraint` for one robot.

    Holds its own Pinocchio data (not thread-safe; make one per thread).
    """

    def __init__(self, robot: Robot, constraint: ManifoldConstraint,
                 options: ProjectionOptions | None = None) -> None:
        options = ProjectionOptions() if options is None else options
        self.robot = robot
        self.constraint = constraint
        self.options = options
        self._model = robot.model
        self._data = robot.new_data()
        self._fid = robot.tool_frame_id
        self._a = np.array(constraint.axis_in_tool, dtype=float)
        self._o = np.array(constraint.X_ToolObject[:3, 3], dtype=float)
        self._sliding = constraint.slide_height is not None
        self._h = 0.0 if constraint.slide_height is None else float(constraint.slide_height)
        self._lower = robot.lower
        self._upper = robot.upper
        self._lam2 = options.damping ** 2 * np.eye(constraint.n_rows)
        self._cos_tol = float(np.cos(constraint.tilt_tolerance))
        self._height_tol = float(constraint.height_tolerance)
        self.evaluations = 0  # residual evaluations (FK + Jacobian), for profiling

    @property
    def n_rows(self) -> int:
        return self.constraint.n_rows

    def _evaluate(self, q: NDArray[np.float64], jacobian: bool
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        self.evaluations += 1
        if jacobian:
            J6 = pin.computeFrameJacobian(self._model, self._data, q, self._fid,
                                          pin.LOCAL_WORLD_ALIGNED)
            M = self._data.oMf[self._fid]
        else:
            pin.forwardKinematics(self._model, self._data, q)
            M = pin.updateFramePlacement(self._model, self._data, self._fid)
            J6 = None
        R = M.rotation
        ra = R @ self._a
        n = 4 if self._sliding else 3
        r = np.empty(n)
        r[:3] = ra
        r[2] -= 1.0
        if self._sliding:
            w = R @ self._o
            r[3] = M.translation[2] + w[2] - self._h
        if J6 is None:
            return r, None
        Jw = J6[3:]
        J = np.empty((n, J6.shape[1]))
        # −[ra]_× Jw = ω × ra, written out row by row.
        J[0] = ra[2] * Jw[1] - ra[1] * Jw[2]
        J[1] = ra[0] * Jw[2] - ra[2] * Jw[0]
        J[2] = ra[1] * Jw[0] - ra[0] * Jw[1]
        if self._sliding:
            J[3] = J6[2] + w[1] * Jw[0] - w[0] * Jw[1]
        return r, J

    def residual(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Residual at configuration ``q`` (rad); equals ``constraint.residual(fk(q))``."""
        return self._evaluate(np.asarray(q, dtype=float), False)[0]

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Jacobian of :meth:`residual` w.r.t. the joints, ``[n_rows, dof]``."""
        J = self._evaluate(np.asarray(q, dtype=float), True)[1]
        assert J is not None
        return J

    def satisfied(self, q: NDArray[np.float64]) -> bool:
        """Whether ``q`` lies on the manifold within the constraint's tolerances."""
        r, _ = self._evaluate(q, False)
        # cos(tilt) = (R a)_z = r[2] + 1
        if r[2] + 1.0 < self._cos_tol:
            return False
        return not (self._sliding and abs(r[3]) > self._height_tol)

    def project(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        """Project ``q`` (rad) onto the manifold; returns ``(q_projected, converged)``.

        ``q_projected`` is the last iterate (within joint limits) even when not converged.
        """
        opts = self.options
        q = np.clip(np.asarray(q, dtype=float), self._lower, self._upper)
        tol2 = opts.tolerance ** 2
        for _ in range(opts.max_iterations):
            r, J = self._evaluate(q, True)
            if r @ r <= tol2:
                return q, self._within_tolerance(r)
            assert J is not None
            dq = J.T @ np.linalg.solve(J @ J.T + self._lam2, r)
            n = float(np.sqrt(dq @ dq))
            if n > opts.max_step:
                dq *= opts.max_step / n
            q = np.clip(q - dq, self._lower, self._upper)
        r, _ = self._evaluate(q, False)
        return q, bool(r @ r <= tol2) and self._within_tolerance(r)

    def _within_tolerance(self, r: NDArray[np.float64]) -> bool:
        if r[2] + 1.0 < self._cos_tol:
            return False
        return not (self._sliding and abs(r[3]) > self._height_tol)
