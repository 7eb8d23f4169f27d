"""The coordinator's own check of a worker's solved result, before it is accepted.

A worker is not trusted: a ``SOLVED`` result reaches the task planner (and the client's
plan) only if, against the job as the coordinator sent it and its own copy of the problem,

1. the path is ``[n, dof]`` (``n ≥ 2``; 1 when start = goal) of finite numbers, every
   waypoint within the robot's joint limits;
2. its first waypoint is the job's ``start`` and its last the job's ``goal`` (within
   ``endpoint_tolerance`` rad, L2);
3. no step between consecutive waypoints is longer than the job's ``step_size`` (rad, L2,
   plus ``1e-9``) and ``path_length`` is the path's length (within 1e-6 relative);
4. every waypoint satisfies the manifold's constraint (the held object's tilt and, when
   sliding, its height, within ``constraint_slack``): one forward kinematics per waypoint;
5. a sample of the waypoints is collision-free in a :class:`CollisionWorld` of the job's
   manifold built by the coordinator (clearance 0, i.e. weaker than the worker's own
   margin, so that a correct path is never refused): every waypoint of a path of at most
   ``check_all_below`` waypoints, else the start, the goal and a ``sample_rate`` fraction
   of the others drawn at random (the verifier's ``numpy`` generator).

Edge interiors are not checked (the steps are bounded by 3). Results of other statuses
carry no path the coordinator uses and are not checked. Worlds are cached per (problem key,
manifold); the verifier is thread-safe (one lock: collision data are not). Cost: about
2–4 ms per result of ~50–150 waypoints on one core (``tests/coordinator/dispatch/
test_verify.py`` prints it), next to the 50 ms – 2 s a job plans.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from folifarm.shared.collision import CollisionWorld
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, path_length
from folifarm.shared.problem import ManifoldRef, Problem
from folifarm.shared.robot import Robot, load_robot


@dataclass(frozen=True)
class VerifyOptions:
    """``enabled``: check solved results at all. ``check_all_below``: paths with at most
    this many waypoints have every waypoint collision-checked; longer ones a
    ``sample_rate`` fraction (0..1) of them. ``endpoint_tolerance`` (rad, L2),
    ``constraint_slack`` (rad of tilt / m of height) loosen the checks for round-off.
    ``seed``: of the sampling generator. ``worlds_kept``: cached collision worlds."""

    enabled: bool = True
    check_all_below: int = 32
    sample_rate: float = 0.25
    endpoint_tolerance: float = 1e-6
    constraint_slack: float = 1e-6
    seed: int = 0
    worlds_kept: int = 64

    def __post_init__(self) -> None:
        if not 0.0 <= self.sample_rate <= 1.0:
            raise ValueError(f"sample_rate {self.sample_rate} outside [0, 1]")
        if self.check_all_below < 0:
            raise ValueError("check_all_below must not be negative")


@dataclass(frozen=True)
class Verdict:
    """Whether a result passed (``ok``), why not (``reason``), waypoints collision-checked."""

    ok: bool
    reason: str = ""
    checked: int = 0


class _World:
    """The coordinator's collision world and constraint of one manifold."""

    def __init__(self, robot: Robot, problem: Problem, m: ManifoldRef) -> None:
        self.robot = robot
        self.collision = CollisionWorld(robot, problem.scene, problem.object_state(m), 0.0)
        self.constraint: ManifoldConstraint | None = problem.constraint(m)
        # one geometry pool per collision group: a batch of waypoints in one C++ call
        self.pools = [pin.GeometryPool(robot.model, gm, 1)
                      for gm in (self.collision.env_model, self.collision.self_model,
                                 self.collision.object_model) if gm is not None]

    def colliding(self, Q: np.ndarray) -> np.ndarray:
        """Per row of ``Q`` ``[k, dof]`` (within limits): whether it collides."""
        QT = np.asfortranarray(Q.T)
        hit = np.zeros(len(Q), bool)
        for pool in self.pools:
            hit |= np.asarray(pin.computeCollisionsInParallel(1, pool, QT, True, True),
                              bool)
        return hit


class ResultVerifier:
    """See the module docstring. ``robot``: the model for problems with its finger opening
    (otherwise, and by default, ``load_robot(problem.robot)`` on first use)."""

    def __init__(self, options: VerifyOptions | None = None, robot: Robot | None = None) -> None:
        self.options = options or VerifyOptions()
        self._robot = robot
        self._rng = np.random.default_rng(self.options.seed)
        self._lock = threading.Lock()
        self._worlds: OrderedDict[tuple[str, ManifoldRef], _World] = OrderedDict()
        self.checked = 0
        self.refused = 0
        self.seconds = 0.0

    def verify(self, problem_key: str, problem: Problem, job: MotionJob,
               result: MotionResult) -> Verdict:
        """The verdict on ``result`` of ``job`` (of ``problem``, served under
        ``problem_key``); non-solved results pass unchecked."""
        if not (self.options.enabled and result.solved):
            return Verdict(True)
        import time

        t0 = time.perf_counter()
        with self._lock:
            verdict = self._verify(problem_key, problem, job, result)
            self.checked += 1
            self.refused += not verdict.ok
            self.seconds += time.perf_counter() - t0
        return verdict

    # -- internals ------------------------------------------------------------------------
    def _world(self, key: str, problem: Problem, m: ManifoldRef) -> _World:
        w = self._worlds.get((key, m))
        if w is None:
            robot = self._robot
            if robot is None or robot.digest != problem.robot.digest:
                robot = load_robot(problem.robot)
            w = self._worlds[(key, m)] = _World(robot, problem, m)
            while len(self._worlds) > self.options.worlds_kept:
                self._worlds.popitem(last=False)
        else:
            self._worlds.move_to_end((key, m))
        return w

    def _verify(self, key: str, problem: Problem, job: MotionJob,
                result: MotionResult) -> Verdict:
        o = self.options
        path = result.path
        dof = len(job.start)
        # one waypoint only when start and goal coincide
        n_min = 1 if np.linalg.norm(job.goal - job.start) <= o.endpoint_tolerance else 2
        if path.ndim != 2 or path.shape[1] != dof or len(path) < n_min:
            return Verdict(False, f"path shape {path.shape}, expected [n >= {n_min}, {dof}]")
        if not np.all(np.isfinite(path)):
            return Verdict(False, "path holds NaN or inf")
        m = job.manifold
        if not (0 <= m.foliation < len(problem.foliations)
                and 0 <= m.coparam < problem.foliations[m.foliation].n_manifolds):
            return Verdict(False, f"manifold {m} not in the problem")
        if np.linalg.norm(path[0] - job.start) > o.endpoint_tolerance:
            return Verdict(False, "path does not start at the job's start")
        if np.linalg.norm(path[-1] - job.goal) > o.endpoint_tolerance:
            return Verdict(False, "path does not end at the job's goal")
        steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        if len(steps) and steps.max() > job.step_size + 1e-9:
            i = int(steps.argmax())
            return Verdict(False, f"step {i} is {steps[i]:.4g} rad, longer than the job's "
                           f"step size {job.step_size:g}")
        length = path_length(path)
        if abs(result.path_length - length) > 1e-6 * (1.0 + length):
            return Verdict(False, f"path_length {result.path_length:.6g} but the path is "
                           f"{length:.6g} rad long")
        world = self._world(key, problem, m)
        robot = world.robot
        lower, upper = robot.lower - 1e-9, robot.upper + 1e-9
        outside = np.flatnonzero(~((path >= lower) & (path <= upper)).all(axis=1))
        if len(outside):
            return Verdict(False, f"waypoint {int(outside[0])} outside the joint limits")
        c = world.collision
        if world.constraint is not None:
            for i, q in enumerate(path):
                if not world.constraint.satisfied_at(robot.fk(q, c.data), o.constraint_slack):
                    return Verdict(False, f"waypoint {i} violates the manifold's constraint")
        n = len(path)
        if n <= o.check_all_below:
            idx = np.arange(n)
        else:
            inner = np.arange(1, n - 1)
            k = int(np.ceil(o.sample_rate * len(inner)))
            idx = np.concatenate(([0, n - 1], np.sort(self._rng.choice(inner, k, replace=False))))
        hit = np.flatnonzero(world.colliding(path[idx]))
        if len(hit):
            return Verdict(False, f"waypoint {int(idx[hit[0]])} is in collision", len(idx))
        return Verdict(True, "", len(idx))
