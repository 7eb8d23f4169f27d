"""Projection onto a grasp manifold (SPEC §4): damped Newton on the constraint residual.

The residual is :meth:`ManifoldConstraint.residual` of the tool pose ``X_WorldTool``:
the 3-row orientation error ``R a − e_z`` (``R`` = ``R_WorldTool``, ``a`` the object's axis
in the tool frame) plus, when sliding, the height row ``z_object − slide_height`` (m),
plus, when the heading is bounded, the yaw row ``b_y`` (``b = R x_o``, the object's x axis
in the world).
Its Jacobian comes from the tool's ``LOCAL_WORLD_ALIGNED`` Jacobian ``[J_v; J_w]``:

* ``d(R a)/dq = −[R a]_× J_w`` (the axis turns with the tool's angular velocity);
* ``d z_object/dq = J_v[z] + (ω × R o)_z`` with ``o`` the object origin in the tool frame,
  i.e. ``J_v[2] + (R o)_y J_w[0] − (R o)_x J_w[1]``;
* ``d b_y/dq = (ω × b)_y = b_x J_w[2] − b_z J_w[0]``.

A step is ``dq = −Jᵀ (J Jᵀ + λ² I)⁻¹ r`` (damped least squares; ``J Jᵀ`` is singular along
the axis itself, the damping handles it), limited to ``max_step`` (rad, L2) and clipped into
the joint limits; joints at a limit that the step would push further out are dropped from
that step (active set). The projection succeeds when ``‖r‖ ≤ tolerance`` (unitless for the axis
rows, ≈ rad of tilt; m for the height row) within ``max_iterations``, and the result also
satisfies the constraint's own tolerances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.robot import Robot
from folifarm.shared.sphere_kernel import chain_arrays
from folifarm.workers import projection_kernel as _kernel


def _compiled_args(robot: Robot, a: NDArray[np.float64], o: NDArray[np.float64],
                   sliding: bool, h: float, bx: NDArray[np.float64], yawed: bool,
                   region: NDArray[np.float64], bounded: bool) -> tuple | None:
    """Arguments of the compiled projection, or ``None`` when the model has a joint other
    than a revolute one about a local axis (then Pinocchio's path is used)."""
    model = robot.model
    kin = chain_arrays(model)
    if kin is None:
        return None
    nj = model.njoints
    frame = model.frames[robot.tool_frame_id]
    ancestors = np.zeros(nj, dtype=np.bool_)
    j = int(frame.parentJoint)
    while j > 0:
        ancestors[j] = True
        j = int(model.parents[j])
    return (*kin, ancestors, int(frame.parentJoint),
            np.ascontiguousarray(frame.placement.rotation),
            np.ascontiguousarray(frame.placement.translation), np.ascontiguousarray(a),
            np.ascontiguousarray(o), bool(sliding), float(h), np.ascontiguousarray(bx),
            bool(yawed), np.ascontiguousarray(region), bool(bounded))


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

    Holds its own Pinocchio data, or works in ``data`` when given (a
    :class:`~folifarm.workers.world.PlanningWorld` shares its collision world's, so that the
    last kinematics computed stays there); not thread-safe, make one per thread.
    """

    def __init__(self, robot: Robot, constraint: ManifoldConstraint,
                 options: ProjectionOptions | None = None, data: pin.Data | None = None
                 ) -> None:
        options = ProjectionOptions() if options is None else options
        self.robot = robot
        self.constraint = constraint
        self.options = options
        self._model = robot.model
        self._data = robot.new_data() if data is None else data
        self._fid = robot.tool_frame_id
        self._a = np.array(constraint.axis_in_tool, dtype=float)
        self._o = np.array(constraint.X_ToolObject[:3, 3], dtype=float)
        self._sliding = constraint.slide_height is not None
        self._h = 0.0 if constraint.slide_height is None else float(constraint.slide_height)
        self._bx = np.array(constraint.heading_axis_in_tool, dtype=float)
        self._yawed = constraint.yaw_tolerance is not None
        self._yaw_tan = (math.tan(constraint.yaw_tolerance)
                         if constraint.yaw_tolerance is not None else 0.0)
        self._ab = np.column_stack([self._a, self._o, self._bx])
        self._bounded = constraint.slide_region is not None
        self._region = np.array(constraint.slide_region if self._bounded
                                else (0.0, 0.0, 0.0, 0.0), dtype=float)
        # of the last evaluation: b_x (the yaw check needs its sign), the object's world x, y
        self._last_bx = 1.0
        self._last_xy = (0.0, 0.0)
        self._lower = robot.lower
        self._upper = robot.upper
        self._lam2 = options.damping ** 2 * np.eye(constraint.n_rows)
        self._lam2s = float(options.damping ** 2)
        self._cos_tol = float(np.cos(constraint.tilt_tolerance))
        self._height_tol = float(constraint.height_tolerance)
        self.evaluations = 0  # residual evaluations (FK + Jacobian), for profiling
        self._compiled = _compiled_args(robot, self._a, self._o, self._sliding, self._h,
                                        self._bx, self._yawed, self._region,
                                        self._bounded)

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
        # One product gives the object axis R a, the object origin R o and its x axis R x_o.
        x, y, z, wx, wy, wz, bx, by, bz = (M.rotation @ self._ab).T.ravel().tolist()
        self._last_bx = bx
        self._last_xy = (M.translation[0] + wx, M.translation[1] + wy)
        rows = [x, y, z - 1.0]
        if self._sliding:
            rows.append(M.translation[2] + wz - self._h)
        if self._yawed:
            rows.append(by)
        r = np.array(rows)
        if J6 is None:
            return r, None
        # Rows 0-2: −[ra]_× Jw = ω × ra; height: J_v[z] + (ω × R o)_z; yaw: (ω × b)_y.
        S = [(0.0, 0.0, 0.0, 0.0, z, -y), (0.0, 0.0, 0.0, -z, 0.0, x),
             (0.0, 0.0, 0.0, y, -x, 0.0)]
        if self._sliding:
            S.append((0.0, 0.0, 1.0, wy, -wx, 0.0))
        if self._yawed:
            S.append((0.0, 0.0, 0.0, -bz, 0.0, bx))
        return r, np.array(S) @ J6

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
        if self._compiled is not None:
            self.evaluations += 1
            Q = np.asarray(q, dtype=float).reshape(1, -1)
            return bool(_kernel.first_unsatisfied(Q, *self._compiled, self._cos_tol,
                                                  self._height_tol, self._yaw_tan) < 0)
        r, _ = self._evaluate(q, False)
        return self._within_tolerance(r)

    def all_satisfied(self, Q: NDArray[np.float64]) -> bool:
        """Whether every row of ``Q`` ``[m, dof]`` satisfies :meth:`satisfied` (rows in the
        given order, stopping at the first that does not; one compiled call)."""
        if self._compiled is None:
            return all(self.satisfied(q) for q in Q)
        i = _kernel.first_unsatisfied(np.ascontiguousarray(Q, dtype=float), *self._compiled,
                                      self._cos_tol, self._height_tol, self._yaw_tan)
        self.evaluations += len(Q) if i < 0 else i + 1
        return bool(i < 0)

    def project(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        """Project ``q`` (rad) onto the manifold; returns ``(q_projected, converged)``.

        ``q_projected`` is the last iterate (within joint limits) even when not converged.
        """
        q, ok, _ = self.project_with_jacobian(q)
        return q, ok

    def project_with_jacobian(self, q: NDArray[np.float64]
                              ) -> tuple[NDArray[np.float64], bool, NDArray[np.float64] | None]:
        """:meth:`project`, plus the constraint Jacobian at the returned configuration when
        it converged (``None`` otherwise), e.g. for :meth:`tangent` steps from it.

        Joints at a limit that a Newton step would push further out are dropped from that
        step (their Jacobian columns zeroed, the step recomputed): clipping alone turns
        Newton's quadratic convergence into a slow crawl along the limit.
        """
        opts = self.options
        lower, upper = self._lower, self._upper
        q = np.asarray(q, dtype=float)
        if self._compiled is not None:  # the same iteration, compiled (projection_kernel)
            q, ok, J, n = _kernel.project(q, *self._compiled, lower, upper, opts.tolerance,
                                          opts.max_iterations, self._lam2s, opts.max_step,
                                          self._cos_tol, self._height_tol, self._yaw_tan)
            self.evaluations += n
            return q, bool(ok), J if ok else None
        if (q < lower).any() or (q > upper).any():
            q = np.minimum(np.maximum(q, lower), upper)
        tol2 = opts.tolerance ** 2
        max_step2 = opts.max_step ** 2
        for _ in range(opts.max_iterations):
            r, J = self._evaluate(q, True)
            if r @ r <= tol2:
                ok = self._within_tolerance(r)
                return q, ok, J if ok else None
            assert J is not None
            dq = self._dls_step(J, r)
            q_new = q - dq
            out = (q_new < lower) | (q_new > upper)
            if out.any():
                J = J.copy()
                J[:, out] = 0.0
                dq = self._dls_step(J, r)
                q_new = np.minimum(np.maximum(q - dq, lower), upper)
                dq = q - q_new
            n2 = dq @ dq
            if n2 > max_step2:
                q_new = np.minimum(np.maximum(q - dq * (opts.max_step / np.sqrt(n2)), lower),
                                   upper)
            q = q_new
        r, _ = self._evaluate(q, False)
        return q, bool(r @ r <= tol2) and self._within_tolerance(r), None

    def _dls_step(self, J: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
        """``Jᵀ (J Jᵀ + λ² I)⁻¹ r`` with the 3×3/4×4 solve written out (Cholesky; 5 rows,
        sliding with a bounded heading, go through ``np.linalg.solve``)."""
        A = J @ J.T
        if len(r) == 5:
            return J.T @ np.linalg.solve(A + self._lam2, r)
        return J.T @ _spd_solve(A.tolist(), r.tolist(), self._lam2s)

    def tangent(self, J: NDArray[np.float64], d: NDArray[np.float64]) -> NDArray[np.float64]:
        """``d`` (rad) minus its component that changes the residual to first order:
        ``d − Jᵀ (J Jᵀ + λ² I)⁻¹ J d``, the move along the manifold's tangent space at the
        configuration where ``J`` was evaluated."""
        return d - self._dls_step(J, J @ d)

    def _within_tolerance(self, r: NDArray[np.float64]) -> bool:
        """The constraint's own tolerances at residual ``r`` (the last evaluation's): tilt
        (``cos(tilt) = (R a)_z = r[2] + 1``), height, heading (``b_x > 0`` and
        ``|b_y| ≤ tan(yaw_tolerance) b_x``), and the object's base centre over the region."""
        if r[2] + 1.0 < self._cos_tol:
            return False
        if self._bounded:
            x, y = self._last_xy
            x_lo, x_hi, y_lo, y_hi = self._region
            if not (x_lo <= x <= x_hi and y_lo <= y <= y_hi):
                return False
        if self._sliding and abs(r[3]) > self._height_tol:
            return False
        return not (self._yawed and (self._last_bx <= 0.0
                                     or abs(r[-1]) > self._yaw_tan * self._last_bx))


def _spd_solve(A: list[list[float]], b: list[float], lam2: float) -> NDArray[np.float64]:
    """``(A + lam2 I)⁻¹ b`` for a symmetric positive semi-definite 3×3 or 4×4 ``A`` (nested
    lists; ``lam2 > 0``) by a written-out Cholesky factorisation: a few µs instead of
    ``np.linalg.solve``'s ~8 µs of call overhead on such small systems."""
    sqrt = math.sqrt
    if len(b) == 3:
        (a00, a01, a02), (_, a11, a12), (_, _, a22) = A
        b0, b1, b2 = b
        l00 = sqrt(a00 + lam2)
        l10 = a01 / l00
        l20 = a02 / l00
        l11 = sqrt(a11 + lam2 - l10 * l10)
        l21 = (a12 - l20 * l10) / l11
        l22 = sqrt(a22 + lam2 - l20 * l20 - l21 * l21)
        y0 = b0 / l00
        y1 = (b1 - l10 * y0) / l11
        y2 = (b2 - l20 * y0 - l21 * y1) / l22
        x2 = y2 / l22
        x1 = (y1 - l21 * x2) / l11
        x0 = (y0 - l10 * x1 - l20 * x2) / l00
        return np.array((x0, x1, x2))
    (a00, a01, a02, a03), (_, a11, a12, a13), (_, _, a22, a23), (_, _, _, a33) = A
    b0, b1, b2, b3 = b
    l00 = sqrt(a00 + lam2)
    l10 = a01 / l00
    l20 = a02 / l00
    l30 = a03 / l00
    l11 = sqrt(a11 + lam2 - l10 * l10)
    l21 = (a12 - l20 * l10) / l11
    l31 = (a13 - l30 * l10) / l11
    l22 = sqrt(a22 + lam2 - l20 * l20 - l21 * l21)
    l32 = (a23 - l30 * l20 - l31 * l21) / l22
    l33 = sqrt(a33 + lam2 - l30 * l30 - l31 * l31 - l32 * l32)
    y0 = b0 / l00
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    y3 = (b3 - l30 * y0 - l31 * y1 - l32 * y2) / l33
    x3 = y3 / l33
    x2 = (y2 - l32 * x3) / l22
    x1 = (y1 - l21 * x2 - l31 * x3) / l11
    x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00
    return np.array((x0, x1, x2, x3))
