"""Independent re-check of a returned plan (benchmarks and tests do not trust the planner's
word); the one plan checker of the project (``folifarm bench paper`` and the solve tests).

With fresh models (:func:`load_robot`, a new :class:`CollisionWorld` per step), a plan
(``PlanResult.to_json_dict()``, docs/plan-format.md) is checked against the problem: its
header (robot, joint names, tool frame, ``n_tasks``); each step's manifold is one of the
problem's, with the object pose / grasp the problem gives it
(:meth:`Problem.object_state` / :meth:`Problem.constraint` decide the collision world and
the constraint, not the plan's own matrices); every waypoint within the joint limits and
collision-free in its step's world (placement: the object standing; grasp: the object held,
contact with the support it slides on allowed; intersection: standing, with hand contact
allowed only at the grasp end), on the grasp's manifold constraint; and the steps meet end
to end from the problem's start to its goal. Waypoints only: the edges between them were
checked by the motion planner at its own resolution.
"""

from __future__ import annotations

import re
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.collision import CollisionWorld
from folifarm.shared.problem import FoliationKind, ManifoldRef, Problem
from folifarm.shared.robot import load_robot

JOINT_ATOL = 1e-6  # rad: consecutive steps must meet
CONSTRAINT_SLACK = 1e-6
POSE_ATOL = 1e-9  # the plan's object pose / grasp must be the problem's (m, rotation entries)
GRASP_POSITION_TOL = 2e-3  # m: the tool at X_WorldObject @ X_ObjectHand at an intersection
_NAME = re.compile(r"^(?P<fol>.+)\[(?P<idx>\d+)\]$")


class _PlanDefectError(Exception):
    """What is wrong with a plan (one line)."""


def _ref(problem: Problem, name: str, kind: FoliationKind) -> ManifoldRef:
    """``foliation[index]`` → the problem's manifold (of foliation kind ``kind``)."""
    m = _NAME.match(name)
    fols = [f.name for f in problem.foliations]
    if m is None or m["fol"] not in fols:
        raise _PlanDefectError(f"unknown manifold {name!r}")
    i, k = fols.index(m["fol"]), int(m["idx"])
    fol = problem.foliations[i]
    if fol.kind is not kind or k >= fol.n_manifolds:
        raise _PlanDefectError(f"manifold {name!r} is not a {kind.value} manifold of the problem")
    return ManifoldRef(i, k)


def _same(a: Any, b: NDArray[np.float64], what: str) -> None:
    if np.asarray(a, dtype=float).shape != b.shape or not np.allclose(a, b, atol=POSE_ATOL):
        raise _PlanDefectError(f"{what} is not the problem's")


def _check_step(k: int, step: dict[str, Any], path: NDArray[np.float64], problem: Problem,
                robot: Any) -> None:
    name = str(step.get("manifold", ""))
    where = f"step {k} ({name})"
    if step.get("kind") == "placement":
        ref = _ref(problem, name, FoliationKind.PLACEMENT)
        _same(step.get("X_WorldObject"), problem.coparam(ref), f"{where}: X_WorldObject")
        world = CollisionWorld(robot, problem.scene, problem.object_state(ref))
        if not all(world.is_free(q) for q in path):
            raise _PlanDefectError(f"{where}: a waypoint in collision")
    elif step.get("kind") == "grasp":
        ref = _ref(problem, name, FoliationKind.GRASP)
        _same(step.get("X_ObjectHand"), problem.coparam(ref), f"{where}: X_ObjectHand")
        fol = problem.foliations[ref.foliation]
        if fol.constraint is not None and step.get("tilt_tolerance_rad") != \
                fol.constraint.tilt_tolerance:
            raise _PlanDefectError(f"{where}: tilt_tolerance_rad is not the problem's")
        if fol.constraint is not None and step.get("yaw_tolerance_rad") != \
                fol.constraint.yaw_tolerance:
            raise _PlanDefectError(f"{where}: yaw_tolerance_rad is not the problem's")
        world = CollisionWorld(robot, problem.scene, problem.object_state(ref))
        cons = problem.constraint(ref)
        for q in path:
            if not world.is_free(q):
                raise _PlanDefectError(f"{where}: a waypoint in collision")
            if cons is not None and not cons.satisfied_at(robot.fk(q), slack=CONSTRAINT_SLACK):
                raise _PlanDefectError(f"{where}: a waypoint off the constraint")
    elif step.get("kind") == "intersection":
        p_name, _, g_name = name.partition("|")
        pref = _ref(problem, p_name, FoliationKind.PLACEMENT)
        gref = _ref(problem, g_name, FoliationKind.GRASP)
        X = problem.coparam(pref)
        _same(step.get("X_WorldObject"), X, f"{where}: X_WorldObject")
        _same(step.get("X_ObjectHand"), problem.coparam(gref), f"{where}: X_ObjectHand")
        standing = problem.object_state(pref)
        free = CollisionWorld(robot, problem.scene, standing)
        contact = CollisionWorld(robot, problem.scene,
                                 replace(standing, allow_hand_contact=True))
        X_target = X @ problem.coparam(gref)
        d = [float(np.linalg.norm(robot.fk(q)[:3, 3] - X_target[:3, 3])) for q in path[[0, -1]]]
        if min(d) > GRASP_POSITION_TOL:
            raise _PlanDefectError(f"{where}: the approach misses the grasp")
        grasp_end = 0 if d[0] < d[1] else len(path) - 1
        for i, q in enumerate(path):
            if not (contact if i == grasp_end else free).is_free(q):
                raise _PlanDefectError(f"{where}: a waypoint in collision")
    else:
        raise _PlanDefectError(f"step {k}: unknown kind {step.get('kind')!r}")


def check_plan(plan: dict[str, Any], problem: Problem) -> str:
    """``""`` when ``plan`` is a valid plan of ``problem``, else one line saying what is
    wrong first."""
    robot = load_robot(problem.robot)
    try:
        if plan.get("robot") != problem.robot.name:
            raise _PlanDefectError(f"robot {plan.get('robot')!r} is not the problem's")
        if plan.get("robot_digest", problem.robot.digest) != problem.robot.digest:
            raise _PlanDefectError(f"robot digest {plan.get('robot_digest')!r} is not the "
                                   f"problem's robot's ({problem.robot.digest})")
        if list(plan.get("joint_names") or []) != list(robot.joint_names):
            raise _PlanDefectError("joint_names are not the robot's")
        if plan.get("tool_frame") != robot.tool_frame:
            raise _PlanDefectError("tool_frame is not the robot's")
        steps = plan.get("tasks") or []
        if not steps:
            raise _PlanDefectError("no steps")
        if plan.get("n_tasks", len(steps)) != len(steps):
            raise _PlanDefectError("n_tasks is not the number of steps")
        paths = []
        for k, step in enumerate(steps):
            path = np.asarray(step.get("path"), dtype=float)
            if path.ndim != 2 or path.shape[1] != len(robot.joint_names) or not len(path) \
                    or not np.all(np.isfinite(path)):
                raise _PlanDefectError(f"step {k}: malformed path")
            paths.append(path)
        if np.abs(paths[0][0] - problem.start.q).max() > JOINT_ATOL:
            raise _PlanDefectError("does not start at the start configuration")
        if np.abs(paths[-1][-1] - problem.goal.q).max() > JOINT_ATOL:
            raise _PlanDefectError("does not end at the goal configuration")
        for k, (a, b) in enumerate(zip(paths, paths[1:], strict=False)):
            if np.abs(a[-1] - b[0]).max() > JOINT_ATOL:
                raise _PlanDefectError(f"steps {k} and {k + 1} do not meet")
        for k, (step, path) in enumerate(zip(steps, paths, strict=True)):
            if not all(robot.within_limits(q) for q in path):
                raise _PlanDefectError(f"step {k}: a waypoint outside the joint limits")
            _check_step(k, step, path, problem, robot)
    except _PlanDefectError as exc:
        return str(exc)
    return ""

