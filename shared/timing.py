"""Time-optimal parameterisation of a plan's joint paths under a robot's limits (toppra).

Each task's path (``[n, dof]`` rad, the joint order of the robot's ``arm_joints``)
becomes a trajectory that starts and ends at rest, interpolated by a cubic spline through the
waypoints (densified and chord-length parameterised, so it stays within a few mrad of the
planned polyline) and timed
by TOPP-RA (Pham & Pham 2018) under per-joint velocity (rad/s) and acceleration (rad/s^2)
limits. A plan is the concatenation of its tasks' trajectories in execution order.

``toppra`` is imported inside functions, so importing this module stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from folifarm.shared.errors import FolifarmError


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint ``velocity`` (rad/s) and ``acceleration`` (rad/s²) bounds, ``[dof]`` each:
    a robot's (:func:`limits_of`: velocity from its URDF, acceleration from its
    description)."""

    velocity: NDArray[np.float64]
    acceleration: NDArray[np.float64]

    @property
    def dof(self) -> int:
        return len(self.velocity)


def limits_of(robot) -> JointLimits:  # robot: folifarm.shared.robot.Robot
    return JointLimits(robot.velocity_limits, robot.acceleration_limits)


def default_limits() -> JointLimits:
    """The default robot's (the ``panda`` preset's) limits."""
    from folifarm.shared.robot import default_robot

    return limits_of(default_robot())


@dataclass(frozen=True)
class TimingOptions:
    """``velocity_scale``/``acceleration_scale``: fractions (0, 1] of the robot's limits.
    ``min_segment_rad``: consecutive waypoints closer than this (L2, rad) are merged.
    ``max_segment_rad``: longer segments get evenly spaced points on them before the spline
    is fitted, so it stays within a few mrad of the planned (collision-checked) polyline
    (through sparse corner waypoints a cubic spline swings out by centiradians).
    ``check_rate_hz``: the timed trajectory's accelerations are sampled at this rate; where
    they exceed a limit (TOPP-RA's grid misses the spline's curvature at sharp corners) the
    acceleration bounds are scaled down and it is timed again, up to ``max_rescales`` times."""

    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    min_segment_rad: float = 1e-6
    max_segment_rad: float = 0.03
    check_rate_hz: float = 1000.0
    max_rescales: int = 6

    def __post_init__(self) -> None:
        for name in ("velocity_scale", "acceleration_scale"):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise FolifarmError(f"{name} must be in (0, 1], got {v}")


@dataclass(frozen=True)
class Trajectory:
    """One task's timed path: ``duration`` (s); :meth:`sample` gives q, qd, qdd at times t
    (s, from the start of this task, clipped to [0, duration]). ``peak_acceleration_ratio``:
    largest |qdd| / limit seen when checked (at most 1 unless the rescaling gave up)."""

    duration: float
    _spline: object | None = field(repr=False)  # toppra trajectory, None for a still path
    _q0: NDArray[np.float64] = field(repr=False)
    peak_acceleration_ratio: float = 0.0

    def sample(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                            NDArray[np.float64]]:
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        if self._spline is None:
            q = np.repeat(self._q0[None], len(t), axis=0)
            return q, np.zeros_like(q), np.zeros_like(q)
        s = self._spline
        return (np.asarray(s(t), dtype=float), np.asarray(s(t, 1), dtype=float),
                np.asarray(s(t, 2), dtype=float))


def _densify(P: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    """``P`` with points inserted so that no segment is longer than ``step`` (L2, rad)."""
    out = [P[:1]]
    for a, b in zip(P[:-1], P[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.concatenate(out)


def time_parameterise(path: ArrayLike, options: TimingOptions | None = None,
                      limits: JointLimits | None = None) -> Trajectory:
    """Time a joint path (``[n, dof]`` rad) from rest to rest under the scaled ``limits``
    (default: the default robot's)."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    options = options or TimingOptions()
    limits = limits or default_limits()
    P = np.asarray(path, dtype=float)
    dof = limits.dof
    if P.ndim != 2 or P.shape[1] != dof or len(P) == 0 or not np.all(np.isfinite(P)):
        raise FolifarmError(f"a path must be a finite [n, {dof}] array, got shape {P.shape}")
    keep = [0]
    for k in range(1, len(P)):
        if np.linalg.norm(P[k] - P[keep[-1]]) > options.min_segment_rad:
            keep.append(k)
    P = _densify(P[keep], options.max_segment_rad)
    if len(P) == 1:
        return Trajectory(0.0, None, P[0].copy())
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    spline = ta.SplineInterpolator(s, P, bc_type="clamped")
    vlim = limits.velocity * options.velocity_scale
    alim = limits.acceleration * options.acceleration_scale
    shrink = 1.0
    for _ in range(options.max_rescales + 1):
        instance = algo.TOPPRA(
            [constraint.JointVelocityConstraint(np.stack([-vlim, vlim], axis=1)),
             constraint.JointAccelerationConstraint(np.stack([-alim, alim], axis=1) * shrink)],
            spline, parametrizer="ParametrizeConstAccel")
        traj = instance.compute_trajectory(0.0, 0.0)
        if traj is None:
            raise FolifarmError("toppra found no time parameterisation of a path")
        t = np.linspace(0.0, traj.duration,
                        max(int(traj.duration * options.check_rate_hz), 2))
        ratio = float(np.max(np.abs(np.asarray(traj(t, 2))) / alim))
        if ratio <= 1.0:
            break
        shrink *= 0.98 / ratio
    return Trajectory(float(traj.duration), traj, P[0].copy(), ratio)


def time_plan(paths: list[ArrayLike], options: TimingOptions | None = None,
              limits: JointLimits | None = None) -> list[Trajectory]:
    """One :class:`Trajectory` per task path, in order."""
    limits = limits or default_limits()
    return [time_parameterise(p, options, limits) for p in paths]


def task_start_times(trajectories: list[Trajectory]) -> NDArray[np.float64]:
    """Start time (s) of every task in the concatenated plan, plus the total at the end."""
    return np.concatenate([[0.0], np.cumsum([t.duration for t in trajectories])])
