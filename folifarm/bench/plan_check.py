"""Independent re-check of a returned plan (benchmarks do not trust the planner's word).

With fresh models (:func:`load_panda`, a new :class:`CollisionWorld` per step), every
waypoint of the plan (``PlanResult.to_json_dict()``, docs/plan-format.md) is checked:
collision-free in its step's world (placement: the object standing; grasp: the object held,
contact with the support it slides on allowed; intersection: standing, with hand contact
allowed only at the grasp end), on the grasp's manifold constraint, and the steps meet end to
end from the problem's start to its goal. Waypoints only: the edges between them were
checked by the motion planner at its own resolution.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.problem import Problem
from folifarm.shared.robot import load_panda
from folifarm.shared.transforms import inverse

JOINT_ATOL = 1e-6  # rad: consecutive steps must meet
CONSTRAINT_SLACK = 1e-6
GRASP_POSITION_TOL = 2e-3  # m: the tool at X_WorldObject @ X_ObjectHand at an intersection


def check_plan(plan: dict[str, Any], problem: Problem) -> str:
    """``""`` when the plan is valid, else one line saying what is wrong first."""
    robot = load_panda(problem.finger_opening)
    steps = plan.get("tasks") or []
    if not steps:
        return "no steps"
    if np.abs(np.asarray(steps[0]["path"][0]) - problem.start.q).max() > JOINT_ATOL:
        return "does not start at the start configuration"
    if np.abs(np.asarray(steps[-1]["path"][-1]) - problem.goal.q).max() > JOINT_ATOL:
        return "does not end at the goal configuration"
    fols = {f.name: f for f in problem.foliations}
    for k, (a, b) in enumerate(zip(steps, steps[1:], strict=False)):
        if np.abs(np.asarray(a["path"][-1]) - np.asarray(b["path"][0])).max() > JOINT_ATOL:
            return f"steps {k} and {k + 1} do not meet"
    for k, step in enumerate(steps):
        path = np.asarray(step["path"], dtype=float)
        if path.ndim != 2 or path.shape[1] != 7 or not np.all(np.isfinite(path)):
            return f"step {k}: malformed path"
        if not all(robot.within_limits(q) for q in path):
            return f"step {k}: a waypoint outside the joint limits"
        if step["kind"] == "placement":
            world = CollisionWorld(robot, problem.scene,
                                   ObjectState.standing(np.asarray(step["X_WorldObject"])))
            if not all(world.is_free(q) for q in path):
                return f"step {k} ({step['manifold']}): a waypoint in collision"
        elif step["kind"] == "grasp":
            c = fols[step["foliation"]].constraint
            X_ObjectHand = np.asarray(step["X_ObjectHand"])
            ignore = (c.slide_obstacle,) if c.slide_obstacle else ()
            world = CollisionWorld(robot, problem.scene,
                                   ObjectState.held(inverse(X_ObjectHand), ignore))
            cons = ManifoldConstraint.for_grasp(X_ObjectHand, c.tilt_tolerance,
                                                c.slide_height, c.height_tolerance)
            for q in path:
                if not world.is_free(q):
                    return f"step {k} ({step['manifold']}): a waypoint in collision"
                if not cons.satisfied_at(robot.fk(q), slack=CONSTRAINT_SLACK):
                    return f"step {k} ({step['manifold']}): a waypoint off the constraint"
        else:
            X = np.asarray(step["X_WorldObject"])
            free = CollisionWorld(robot, problem.scene, ObjectState.standing(X))
            contact = CollisionWorld(robot, problem.scene,
                                     ObjectState.standing(X, allow_hand_contact=True))
            X_target = X @ np.asarray(step["X_ObjectHand"])
            d = [float(np.linalg.norm(robot.fk(q)[:3, 3] - X_target[:3, 3]))
                 for q in path[[0, -1]]]
            if min(d) > GRASP_POSITION_TOL:
                return f"step {k} ({step['manifold']}): the approach misses the grasp"
            grasp_end = 0 if d[0] < d[1] else len(path) - 1
            for i, q in enumerate(path):
                if not (contact if i == grasp_end else free).is_free(q):
                    return f"step {k} ({step['manifold']}): a waypoint in collision"
    return ""
