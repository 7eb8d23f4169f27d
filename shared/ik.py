"""Collision-aware inverse kinematics: damped least squares with random restarts.

The error is the SE(3) log of ``X_ToolTarget`` (tool frame to the target, expressed in the
tool frame), driven to zero with ``dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`` on the tool's LOCAL Jacobian;
joint limits are respected by clipping every step. A converged solution is passed to an
optional ``accept(q)`` filter (e.g. a collision check); a rejected one triggers a restart.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.robot import Robot


@dataclass(frozen=True)
class IKOptions:
    """Options of :func:`solve_ik`.

    ``position_tolerance`` in m, ``rotation_tolerance`` in rad, ``damping`` λ (unitless),
    ``max_step`` the largest joint step per iteration (rad).
    """

    max_iterations: int = 150
    restarts: int = 10
    position_tolerance: float = 1e-4
    rotation_tolerance: float = 1e-3
    damping: float = 1e-2
    max_step: float = 0.3


def _pose_error(X_WorldTool: pin.SE3, X_WorldTarget: pin.SE3) -> NDArray[np.float64]:
    return pin.log6(X_WorldTool.actInv(X_WorldTarget)).vector


def solve_ik_once(robot: Robot, X_WorldTarget: NDArray[np.float64], q_init: NDArray[np.float64],
                  options: IKOptions = IKOptions(),
                  data: pin.Data | None = None) -> NDArray[np.float64] | None:
    """One damped-least-squares descent from ``q_init``; the solution or ``None``.

    ``None`` here is an internal "did not converge" for :func:`solve_ik`'s restarts.
    """
    model = robot.model
    d = robot.new_data() if data is None else data
    target = pin.SE3(np.asarray(X_WorldTarget, dtype=float))
    q = np.clip(np.asarray(q_init, dtype=float).copy(), robot.lower, robot.upper)
    lam2 = options.damping**2
    eye6 = np.eye(6)
    fid = robot.tool_frame_id
    for _ in range(options.max_iterations):
        pin.framesForwardKinematics(model, d, q)
        err = _pose_error(d.oMf[fid], target)
        if (np.linalg.norm(err[:3]) < options.position_tolerance
                and np.linalg.norm(err[3:]) < options.rotation_tolerance):
            return q
        J = pin.computeFrameJacobian(model, d, q, fid, pin.LOCAL)
        dq = J.T @ np.linalg.solve(J @ J.T + lam2 * eye6, err)
        n = np.abs(dq).max()
        if n > options.max_step:
            dq *= options.max_step / n
        q = np.clip(q + dq, robot.lower, robot.upper)
    return None


def solve_ik(robot: Robot, X_WorldTarget: NDArray[np.float64], rng: np.random.Generator,
             q_seed: NDArray[np.float64] | None = None,
             accept: Callable[[NDArray[np.float64]], bool] | None = None,
             options: IKOptions = IKOptions(),
             max_solutions: int = 1,
             dedup_tolerance: float = 0.01) -> list[NDArray[np.float64]]:
    """Solutions for the tool pose ``X_WorldTarget`` (4x4, world frame).

    Tries ``q_seed`` first (if given) then ``options.restarts`` uniform random seeds; keeps
    at most ``max_solutions`` accepted solutions that differ by more than
    ``dedup_tolerance`` (joint-space L2, rad). An empty list means no solution was found.
    """
    data = robot.new_data()
    seeds: list[NDArray[np.float64]] = []
    if q_seed is not None:
        seeds.append(np.asarray(q_seed, dtype=float))
    seeds.extend(robot.random_configurations(rng, options.restarts))
    found: list[NDArray[np.float64]] = []
    for seed in seeds:
        q = solve_ik_once(robot, X_WorldTarget, seed, options, data)
        if q is None:
            continue
        if any(np.linalg.norm(q - f) < dedup_tolerance for f in found):
            continue
        if accept is not None and not accept(q):
            continue
        found.append(q)
        if len(found) >= max_solutions:
            break
    return found
