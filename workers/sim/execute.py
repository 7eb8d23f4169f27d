"""Execution check: run a plan under physics in SAPIEN and measure how well it executes.

The plan's scene is rebuilt from the problem's scene description and robot (:mod:`.scene`:
the robot's URDF, its SRDF's disabled pairs, its gripper); every task's joint path is timed
from rest to rest by TOPP-RA under the robot's velocity and acceleration limits
(:func:`folifarm.shared.timing.limits_of`) and tracked by the arm's joint drives (PD with
velocity feed-forward) with gravity compensation, the locked joints held. The cup stands
free on its support during placement and intersection tasks; at the start of a grasp task
it is attached to the tool at the plan's grasp (``X_ObjectHand``: the closing gripper
centres it; how far the free cup was from there is reported as ``max_grasp_offset_m``) and
released at the task's end. PhysX shapes cannot be detached, so a release rebuilds the
scene with the arm's state and the cup where it was let go.

Measured (frames: world = the robot's base; units m, rad, deg, s): the largest joint
tracking error, the cup's largest tilt from vertical while held, its final distance from the
goal placement after ``settle_seconds``, and contacts of the arm or the cup with an obstacle
other than the support the cup stands or slides on (with an impulse above
``contact_impulse`` N s).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.plan_file import Plan, PlanError, PlanStep, StepKind
from folifarm.shared.problem import Problem
from folifarm.shared.robot import Robot, load_robot
from folifarm.shared.timing import TimingOptions, limits_of, task_start_times, time_plan
from folifarm.shared.transforms import inverse
from folifarm.shared.validation import (  # noqa: F401  (re-exported: the report's types)
    Check,
    ContactEvent,
    ExecutionReport,
    Failure,
    ValidationLimits,
)
from folifarm.workers.sim.scene import (
    SapienScene,
    SapienSceneOptions,
    build_sapien_scene,
)


@dataclass(frozen=True)
class ExecutionOptions:
    """Tolerances and simulation settings of :func:`execute_plan`.

    ``tilt_margin_deg``: allowed tilt beyond each grasp task's ``tilt_tolerance_rad``.
    ``max_final_error_m``: cup's final distance from the goal placement. ``max_tracking_error_rad``:
    per-joint |reference - actual|. ``max_grasp_offset_m``: distance of the cup from where the
    plan grasps it when the grasp closes (placements stand 5 mm above their support, and the
    fingers brush the cup on the approach: seeded plans showed 4-10 mm).
    ``settle_seconds``: simulated time after the last task.
    ``contact_impulse``: a contact with a larger impulse (N s) in one step counts.
    """

    timing: TimingOptions = field(default_factory=TimingOptions)
    scene: SapienSceneOptions = field(default_factory=SapienSceneOptions)
    tilt_margin_deg: float = 2.0
    max_final_error_m: float = 0.02
    max_tracking_error_rad: float = 0.05
    max_grasp_offset_m: float = 0.02
    settle_seconds: float = 0.5
    contact_impulse: float = 1e-5

    @classmethod
    def from_limits(cls, limits: ValidationLimits) -> ExecutionOptions:
        """The options of a check with ``limits`` (what a farm request carries)."""
        return cls(timing=TimingOptions(limits.velocity_scale, limits.acceleration_scale),
                   tilt_margin_deg=limits.tilt_margin_deg,
                   max_final_error_m=limits.max_final_error_m,
                   max_tracking_error_rad=limits.max_tracking_error_rad,
                   max_grasp_offset_m=limits.max_grasp_offset_m)


def check_plan_fits(problem: Problem, plan: Plan) -> None:
    """Raise :class:`PlanError` naming the first task whose foliation ``problem`` lacks (a
    plan of another problem, or a corrupted one), a path with another number of joints than
    the problem's robot, or a plan whose robot digest is not the problem robot's."""
    digest = plan.raw.get("robot_digest")
    if digest and problem.robot.digest and digest != problem.robot.digest:
        raise PlanError("robot_digest", f"the plan was made for robot "
                        f"{plan.raw.get('robot', '?')!r} with digest {digest}; problem "
                        f"{problem.name!r} has robot {problem.robot.name!r} with digest "
                        f"{problem.robot.digest}")
    dof = problem.robot.dof
    for i, step in enumerate(plan.steps):
        if step.path.shape[1] != dof:
            raise PlanError(f"tasks[{i}].path", f"{step.path.shape[1]} joints per waypoint; "
                            f"the robot {problem.robot.name!r} of problem {problem.name!r} "
                            f"has {dof}")
    names = {f.name for f in problem.foliations}
    for i, step in enumerate(plan.steps):
        if step.foliation not in names:
            raise PlanError(f"tasks[{i}].foliation", f"no foliation {step.foliation!r} in "
                            f"problem {problem.name!r} (the plan names {plan.problem!r})")


def _tilt_deg(X: NDArray[np.float64]) -> float:
    return math.degrees(math.acos(float(np.clip(X[2, 2], -1.0, 1.0))))


def _allowed_cup_contacts(problem: Problem, steps: tuple[PlanStep, ...], i: int) -> set[str]:
    """Obstacles the cup may touch during step ``i``: its placement's support; while held,
    the support it slides on and those of the placements before and after the grasp."""
    fols = {f.name: f for f in problem.foliations}

    def support_of(name: str) -> set[str]:
        f = fols.get(name)
        if f is None:
            return set()
        out = {f.support_obstacle} if f.support_obstacle else set()
        if f.constraint is not None and f.constraint.slide_obstacle:
            out.add(f.constraint.slide_obstacle)
        return out

    names = support_of(steps[i].foliation)
    if steps[i].kind is StepKind.GRASP:
        for j in (i - 1, i + 1):
            if 0 <= j < len(steps):
                names |= support_of(steps[j].foliation)
    return names


class _Run:
    """State of one execution (the current SAPIEN scene and the running maxima)."""

    def __init__(self, problem: Problem, plan: Plan, options: ExecutionOptions,
                 robot: Robot) -> None:
        self.problem, self.plan, self.o, self.robot = problem, plan, options, robot
        self.obstacles = {ob.name for ob in problem.scene.obstacles}
        self.base_link = robot.base_link  # never moves: rests on its support, as planned
        self.cup_name = problem.scene.object.name
        self.track = (0.0, 0, 0.0)  # value, task, time
        self.tilt = (0.0, 0, 0.0)
        self.tilt_excess = (-math.inf, 0, 0.0, 0.0)  # tilt - limit, task, time, tilt
        self.grasp = (0.0, 0, 0.0)
        self.contacts: dict[tuple[int, str, str], list[float]] = {}
        self.sim: SapienScene | None = None
        self.steps_run = 0

    # -- scene --------------------------------------------------------------------------
    def build(self, q: NDArray[np.float64], X_WorldObject: NDArray[np.float64]) -> None:
        self.sim = build_sapien_scene(self.problem.scene, X_WorldObject, self.o.scene,
                                      self.robot)
        self.sim.set_arm_qpos(q)

    def _body_name(self, contact: Any, k: int) -> str | None:
        """Name of side ``k`` of a contact: an obstacle, ``cup``, or an arm link."""
        assert self.sim is not None
        held = self.sim.held_shape
        if held is not None and contact.shapes[k] is held:  # the cup, held by the tool link
            return self.cup_name
        return contact.bodies[k].entity.name

    def record_contacts(self, task: int, t: float, allowed_cup: set[str]) -> None:
        assert self.sim is not None
        for c in self.sim.scene.get_contacts():
            a, b = self._body_name(c, 0), self._body_name(c, 1)
            if a in self.obstacles:
                a, b = b, a
            if b not in self.obstacles or a in self.obstacles or a is None or (
                    a == self.base_link):
                continue
            if a == self.cup_name and b in allowed_cup:
                continue
            impulse = max(float(np.linalg.norm(p.impulse)) for p in c.points) if c.points else 0.0
            if impulse <= self.o.contact_impulse:
                continue
            pen = max(0.0, -min(float(p.separation) for p in c.points))
            rec = self.contacts.setdefault((task, a, b), [float(t), 0, 0.0, 0.0])
            rec[1] += 1
            rec[2] = max(rec[2], impulse)
            rec[3] = max(rec[3], pen)

    # -- one task -----------------------------------------------------------------------
    def run_task(self, i: int, step: PlanStep, traj: Any, t0: float) -> None:
        sim = self.sim
        assert sim is not None
        dt = self.o.scene.timestep
        held = step.kind is StepKind.GRASP
        limit = (math.degrees(step.tilt_tolerance_rad or 0.0) + self.o.tilt_margin_deg)
        if held:
            X_cup = sim.object_pose()
            X_ToolObject = inverse(sim.tool_pose()) @ X_cup
            planned = inverse(step.X_ObjectHand)
            off = float(np.linalg.norm(X_ToolObject[:3, 3] - planned[:3, 3]))
            if off > self.grasp[0]:
                self.grasp = (off, i, t0)
            sim.attach_object(planned)
        allowed = _allowed_cup_contacts(self.problem, self.plan.steps, i)
        n = max(int(math.ceil(traj.duration / dt)), 1)
        ts = np.arange(1, n + 1) * dt
        Q, QD, _ = traj.sample(ts)
        for k in range(n):
            sim.set_drive_target(Q[k], QD[k])
            sim.step()
            t = float(t0 + ts[k])
            err = float(np.max(np.abs(Q[k] - sim.arm_qpos())))
            if err > self.track[0]:
                self.track = (err, i, t)
            if held:
                tilt = _tilt_deg(sim.object_pose())
                if tilt > self.tilt[0]:
                    self.tilt = (tilt, i, t)
                if tilt - limit > self.tilt_excess[0]:
                    self.tilt_excess = (tilt - limit, i, t, tilt)
            self.record_contacts(i, t, allowed)
        self.steps_run += n
        if held:  # release: a fresh scene with the cup where it was let go
            X_cup = sim.object_pose()
            q, qd = sim.arm_qpos(), sim.arm_qvel()
            self.build(q, X_cup)
            self.sim.set_drive_target(Q[-1])
            self.sim.robot.set_qvel(_full_qvel(self.sim, qd))

    def settle(self, seconds: float, task: int, t0: float) -> None:
        sim = self.sim
        assert sim is not None
        n = int(round(seconds / self.o.scene.timestep))
        allowed = _allowed_cup_contacts(self.problem, self.plan.steps, task)
        for k in range(n):
            sim.step()
            self.record_contacts(task, t0 + (k + 1) * self.o.scene.timestep, allowed)
        self.steps_run += n


def _full_qvel(sim: SapienScene, qd_arm: NDArray[np.float64]) -> NDArray[np.float32]:
    full = np.zeros(len(sim.robot.get_qvel()), dtype=np.float32)
    full[sim._arm_index] = qd_arm
    return full


def execute_plan(problem: Problem, plan: Plan, options: ExecutionOptions | None = None
                 ) -> ExecutionReport:
    """Execute ``plan`` (steps of ``problem``) under physics and check it (see module doc)."""
    o = options or ExecutionOptions()
    wall0 = time.perf_counter()
    check_plan_fits(problem, plan)
    robot = load_robot(problem.robot)
    steps = plan.steps
    trajs = time_plan([s.path for s in steps], o.timing, limits_of(robot))
    starts = task_start_times(trajs)
    first_cup = next(s.X_WorldObject for s in steps if s.X_WorldObject is not None)
    run = _Run(problem, plan, o, robot)
    run.build(steps[0].path[0], first_cup)
    for i, (step, traj) in enumerate(zip(steps, trajs, strict=True)):
        run.run_task(i, step, traj, float(starts[i]))
    run.settle(o.settle_seconds, len(steps) - 1, float(starts[-1]))
    X_goal = problem.coparam(problem.goal.manifold)
    X_final = run.sim.object_pose()
    final_err = float(np.linalg.norm(X_final[:3, 3] - X_goal[:3, 3]))

    events = tuple(ContactEvent(task, rec[0], body, obstacle, rec[1], rec[2], rec[3])
                   for (task, body, obstacle), rec in sorted(run.contacts.items(),
                                                             key=lambda kv: kv[1][0]))
    failures: list[Failure] = []
    if run.track[0] > o.max_tracking_error_rad:
        v, i, t = run.track
        failures.append(Failure(Check.TRACKING, v, o.max_tracking_error_rad, i, t,
                                f"joint tracking error {v:.3f} rad > {o.max_tracking_error_rad} "
                                f"rad in task {i} ({steps[i].manifold}) at t = {t:.2f} s"))
    excess, i, t, v = run.tilt_excess
    if excess > 0.0:
        limit = v - excess
        failures.append(Failure(Check.TILT, v, limit, i, t,
                                f"cup tilted {v:.1f} deg > {limit:.1f} deg in task {i} "
                                f"({steps[i].manifold}) at t = {t:.2f} s"))
    if final_err > o.max_final_error_m:
        failures.append(Failure(Check.FINAL_POSITION, final_err, o.max_final_error_m,
                                len(steps) - 1, float(starts[-1]) + o.settle_seconds,
                                f"cup ends {final_err * 100:.1f} cm from the goal placement "
                                f"(limit {o.max_final_error_m * 100:.1f} cm)"))
    if events:
        e = events[0]
        failures.append(Failure(Check.CONTACTS, float(len(events)), 0.0, e.task, e.time,
                                f"{len(events)} unexpected contact(s); first: {e.body} against "
                                f"{e.obstacle} in task {e.task} ({steps[e.task].manifold}) at "
                                f"t = {e.time:.2f} s, impulse {e.max_impulse:.2g} N s"))
    if run.grasp[0] > o.max_grasp_offset_m:
        v, i, t = run.grasp
        failures.append(Failure(Check.GRASP, v, o.max_grasp_offset_m, i, t,
                                f"the cup was {v * 100:.1f} cm from the planned grasp when task "
                                f"{i} ({steps[i].manifold}) closed the gripper at t = {t:.2f} s"))
    return ExecutionReport(
        executed=not failures, max_tracking_error_rad=run.track[0],
        max_object_tilt_deg=run.tilt[0], object_final_position_error_m=final_err,
        unexpected_contacts=events, trajectory_seconds=float(starts[-1]),
        sim_seconds=run.steps_run * o.scene.timestep,
        wall_seconds=time.perf_counter() - wall0, max_grasp_offset_m=run.grasp[0],
        failures=tuple(failures), task_start_seconds=tuple(float(s) for s in starts[:-1]))
