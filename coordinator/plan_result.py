"""The plan a solve returns: typed status, timings, and the executable tasks.

The JSON written by ``folifarm solve --out`` is documented in ``docs/plan-format.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import FolifarmError
from folifarm.shared.plan_file import StepKind  # one enum for the plan's writer and readers

PLAN_FORMAT_VERSION = 1


class PlanStatus(StrEnum):
    SOLVED = "solved"
    MAX_LOOPS = "max_loops"  # every loop tried, no sequence fully planned
    NO_SEQUENCE = "no_sequence"  # the task planner found no sequence
    TIME_LIMIT = "time_limit"  # the wall-clock limit of the whole solve ran out


@dataclass(frozen=True)
class PlanStep:
    """One entry of the plan, in execution order.

    ``coparam``: ``X_ObjectHand`` (grasp; the hand in the object frame) or
    ``X_WorldObject`` (placement); an intersection carries both (``X_WorldObject`` of its
    placement in ``coparam``, ``X_ObjectHand`` of its grasp in ``coparam_grasp``).
    ``path``: ``[n, dof]`` joint waypoints (rad); starts where the previous step ended.
    """

    foliation: str
    kind: StepKind
    manifold: str
    coparam: NDArray[np.float64] = field(repr=False)
    path: NDArray[np.float64] = field(repr=False)
    tilt_tolerance_rad: float | None = None
    yaw_tolerance_rad: float | None = None  # None: the heading is free
    coparam_grasp: NDArray[np.float64] | None = field(default=None, repr=False)
    grasp_foliation: str | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"foliation": self.foliation, "kind": self.kind.value,
                               "manifold": self.manifold}
        if self.kind is StepKind.GRASP:
            out["X_ObjectHand"] = self.coparam.tolist()
            out["tilt_tolerance_rad"] = self.tilt_tolerance_rad
            if self.yaw_tolerance_rad is not None:
                out["yaw_tolerance_rad"] = self.yaw_tolerance_rad
        elif self.kind is StepKind.PLACEMENT:
            out["X_WorldObject"] = self.coparam.tolist()
        else:
            out["X_WorldObject"] = self.coparam.tolist()
            out["X_ObjectHand"] = None if self.coparam_grasp is None else \
                self.coparam_grasp.tolist()
            out["grasp_foliation"] = self.grasp_foliation
        out["path"] = np.round(self.path, 9).tolist()
        return out

    @staticmethod
    def from_json(d: dict[str, Any]) -> PlanStep:
        """The step of one ``tasks`` entry of the plan document (:meth:`to_json`)."""
        kind = StepKind(d["kind"])
        path = np.asarray(d["path"], dtype=np.float64)
        hand = None if d.get("X_ObjectHand") is None else np.asarray(d["X_ObjectHand"], float)
        if kind is StepKind.GRASP:
            assert hand is not None
            return PlanStep(d["foliation"], kind, d["manifold"], hand, path,
                            tilt_tolerance_rad=d.get("tilt_tolerance_rad"),
                            yaw_tolerance_rad=d.get("yaw_tolerance_rad"))
        world = np.asarray(d["X_WorldObject"], dtype=np.float64)
        if kind is StepKind.PLACEMENT:
            return PlanStep(d["foliation"], kind, d["manifold"], world, path)
        return PlanStep(d["foliation"], kind, d["manifold"], world, path, coparam_grasp=hand,
                        grasp_foliation=d.get("grasp_foliation"))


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
    robot: str = ""  # the robot description's name
    joint_names: tuple[str, ...] = ()
    tool_frame: str = ""
    seed: int = 0
    message: str = ""
    # motion jobs that returned a result over the whole solve, and how many of those failed
    # (jobs cancelled or never run after a failure of their sequence are not counted)
    tasks_attempted: int = 0
    tasks_failed: int = 0
    # the same, for the tasks inside grasp manifolds (the constrained motions: slides,
    # drags; placement transits move the arm alone and rarely fail)
    grasp_tasks_attempted: int = 0
    grasp_tasks_failed: int = 0
    fixed_joints: tuple[tuple[str, float], ...] = ()
    total_seconds: float | None = None
    robot_digest: str = ""  # the robot description's content hash (robot_description.py)
    # the problem it solves, as plain data: {spec, file, digest} (docs/plan-format.md;
    # folifarm.plan_problem.source_record), so that a plan file rebuilds its own problem
    problem_source: dict[str, Any] | None = None

    @property
    def success(self) -> bool:
        return self.status is PlanStatus.SOLVED

    @property
    def path_length(self) -> float:
        return float(sum(np.linalg.norm(np.diff(s.path, axis=0), axis=1).sum()
                         for s in self.steps if len(s.path) > 1))

    def summary(self) -> dict[str, Any]:
        """The plan's one-line JSON summary (no paths). ``wall_seconds``: the planning loop
        alone; ``total_seconds``: what the caller measured around it (``folifarm solve``:
        from the process start, so imports, problem and roadmap loading are included; a
        farm: from receiving the request), ``wall_seconds`` when the caller set none."""
        per = self.task_planner_seconds_per_loop
        total = self.wall_seconds if self.total_seconds is None else self.total_seconds
        return {"success": self.success, "status": self.status.value, "problem": self.problem,
                "planner": self.planner, "loops": self.loops,
                "wall_seconds": round(self.wall_seconds, 4),
                "total_seconds": round(total, 4),
                "task_planner_seconds": round(self.task_planner_seconds, 4),
                "task_planner_median_seconds_per_loop":
                    round(float(np.median(per)), 5) if per else 0.0,
                "motion_planner_seconds": round(self.motion_planner_seconds, 4),
                "path_length": round(self.path_length, 4), "n_tasks": len(self.steps),
                "seed": self.seed, "message": self.message,
                "tasks_attempted": self.tasks_attempted, "tasks_failed": self.tasks_failed,
                "grasp_tasks_attempted": self.grasp_tasks_attempted,
                "grasp_tasks_failed": self.grasp_tasks_failed}

    @staticmethod
    def from_json_dict(d: dict[str, Any]) -> PlanResult:
        """The plan of a plan document (:meth:`to_json_dict`, e.g. a farm's ``plan_reply``
        ``result``); raises :class:`FolifarmError` naming what is missing or malformed.
        The document keeps only the median task-planner time per loop: it becomes the
        single entry of ``task_planner_seconds_per_loop``."""
        try:
            if d.get("format_version") != PLAN_FORMAT_VERSION:
                raise ValueError(f"format_version {d.get('format_version')!r}, expected "
                                 f"{PLAN_FORMAT_VERSION}")
            median = float(d["task_planner_median_seconds_per_loop"])
            return PlanResult(
                status=PlanStatus(d["status"]), problem=str(d["problem"]),
                planner=str(d["planner"]), loops=int(d["loops"]),
                wall_seconds=float(d["wall_seconds"]),
                task_planner_seconds=float(d["task_planner_seconds"]),
                motion_planner_seconds=float(d["motion_planner_seconds"]),
                task_planner_seconds_per_loop=(median,) if int(d["loops"]) else (),
                steps=tuple(PlanStep.from_json(t) for t in d["tasks"]),
                robot=str(d["robot"]), joint_names=tuple(d["joint_names"]),
                tool_frame=str(d["tool_frame"]), seed=int(d["seed"]),
                message=str(d["message"]),
                fixed_joints=tuple((str(k), float(v))
                                   for k, v in dict(d.get("fixed_joints", {})).items()),
                total_seconds=(float(d["total_seconds"]) if "total_seconds" in d else None),
                robot_digest=str(d.get("robot_digest", "")),
                problem_source=(dict(d["problem_source"]) if d.get("problem_source")
                                is not None else None),
                tasks_attempted=int(d.get("tasks_attempted", 0)),
                tasks_failed=int(d.get("tasks_failed", 0)),
                grasp_tasks_attempted=int(d.get("grasp_tasks_attempted", 0)),
                grasp_tasks_failed=int(d.get("grasp_tasks_failed", 0)))
        except (KeyError, TypeError, ValueError, AssertionError) as exc:
            raise FolifarmError(f"malformed plan document: {type(exc).__name__}: {exc}") \
                from exc

    def to_json_dict(self) -> dict[str, Any]:
        out = {"format_version": PLAN_FORMAT_VERSION, **self.summary(), "robot": self.robot,
               "robot_digest": self.robot_digest, "joint_names": list(self.joint_names),
               "tool_frame": self.tool_frame,
               "fixed_joints": dict(self.fixed_joints),
               "tasks": [s.to_json() for s in self.steps]}
        if self.problem_source is not None:
            out["problem_source"] = self.problem_source
        return out
