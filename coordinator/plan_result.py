"""The plan a solve returns: typed status, timings, and the executable tasks.

The JSON written by ``folifarm solve --out`` is documented in ``docs/plan-format.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

PLAN_FORMAT_VERSION = 1


class PlanStatus(StrEnum):
    SOLVED = "solved"
    MAX_LOOPS = "max_loops"  # every loop tried, no sequence fully planned
    NO_SEQUENCE = "no_sequence"  # the task planner found no sequence
    TIME_LIMIT = "time_limit"  # the wall-clock limit of the whole solve ran out


class StepKind(StrEnum):
    GRASP = "grasp"
    PLACEMENT = "placement"
    INTERSECTION = "intersection"


@dataclass(frozen=True)
class PlanStep:
    """One entry of the plan, in execution order.

    ``coparam``: ``X_ObjectHand`` (grasp; the hand in the object frame) or
    ``X_WorldObject`` (placement); an intersection carries both (``X_WorldObject`` of its
    placement in ``coparam``, ``X_ObjectHand`` of its grasp in ``coparam_grasp``).
    ``path``: ``[n, 7]`` joint waypoints (rad); starts where the previous step ended.
    """

    foliation: str
    kind: StepKind
    manifold: str
    coparam: NDArray[np.float64] = field(repr=False)
    path: NDArray[np.float64] = field(repr=False)
    tilt_tolerance_rad: float | None = None
    coparam_grasp: NDArray[np.float64] | None = field(default=None, repr=False)
    grasp_foliation: str | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"foliation": self.foliation, "kind": self.kind.value,
                               "manifold": self.manifold}
        if self.kind is StepKind.GRASP:
            out["X_ObjectHand"] = self.coparam.tolist()
            out["tilt_tolerance_rad"] = self.tilt_tolerance_rad
        elif self.kind is StepKind.PLACEMENT:
            out["X_WorldObject"] = self.coparam.tolist()
        else:
            out["X_WorldObject"] = self.coparam.tolist()
            out["X_ObjectHand"] = None if self.coparam_grasp is None else \
                self.coparam_grasp.tolist()
            out["grasp_foliation"] = self.grasp_foliation
        out["path"] = np.round(self.path, 9).tolist()
        return out


@dataclass(frozen=True)
class PlanResult:
    status: PlanStatus
    problem: str
    planner: str
    loops: int
    wall_seconds: float
    task_planner_seconds: float
    motion_planner_seconds: float
    task_planner_seconds_per_loop: tuple[float, ...]
    steps: tuple[PlanStep, ...] = ()
    robot: str = "panda"
    joint_names: tuple[str, ...] = ()
    tool_frame: str = ""
    seed: int = 0
    message: str = ""
    # motion jobs that returned a result over the whole solve, and how many of those failed
    # (jobs cancelled or never run after a failure of their sequence are not counted)
    tasks_attempted: int = 0
    tasks_failed: int = 0

    @property
    def success(self) -> bool:
        return self.status is PlanStatus.SOLVED

    @property
    def path_length(self) -> float:
        return float(sum(np.linalg.norm(np.diff(s.path, axis=0), axis=1).sum()
                         for s in self.steps if len(s.path) > 1))

    def summary(self) -> dict[str, Any]:
        per = self.task_planner_seconds_per_loop
        return {"success": self.success, "status": self.status.value, "problem": self.problem,
                "planner": self.planner, "loops": self.loops,
                "wall_seconds": round(self.wall_seconds, 4),
                "task_planner_seconds": round(self.task_planner_seconds, 4),
                "task_planner_median_seconds_per_loop":
                    round(float(np.median(per)), 5) if per else 0.0,
                "motion_planner_seconds": round(self.motion_planner_seconds, 4),
                "path_length": round(self.path_length, 4), "n_tasks": len(self.steps),
                "seed": self.seed, "tasks_attempted": self.tasks_attempted,
                "tasks_failed": self.tasks_failed}

    def to_json_dict(self) -> dict[str, Any]:
        return {"format_version": PLAN_FORMAT_VERSION, **self.summary(), "robot": self.robot,
                "joint_names": list(self.joint_names), "tool_frame": self.tool_frame,
                "message": self.message, "tasks": [s.to_json() for s in self.steps]}
