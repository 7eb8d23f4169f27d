"""Reading a plan file (docs/plan-format.md) into typed steps, with field-named errors.

Frames: the world is the robot's base frame; ``X_WorldObject`` is the object's (base
centre) pose in the world, ``X_ObjectHand`` the robot's tool frame in the object frame,
both 4x4 in metres. Paths are ``[n, dof]`` arrays of arm joint angles (rad), in the order
of the plan's ``joint_names``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import FolifarmError
from folifarm.shared.transforms import as_pose


class PlanError(FolifarmError):
    """A plan file is missing, not JSON, unsolved, or malformed (``field`` names where)."""

    def __init__(self, field_name: str, message: str) -> None:
        self.field = field_name
        super().__init__(f"{field_name}: {message}")


class StepKind(StrEnum):
    PLACEMENT = "placement"
    GRASP = "grasp"
    INTERSECTION = "intersection"


@dataclass(frozen=True)
class PlanStep:
    """One entry of a plan's ``tasks`` (see docs/plan-format.md)."""

    kind: StepKind
    foliation: str
    manifold: str
    path: NDArray[np.float64] = field(repr=False)
    X_WorldObject: NDArray[np.float64] | None = field(default=None, repr=False)
    X_ObjectHand: NDArray[np.float64] | None = field(default=None, repr=False)
    tilt_tolerance_rad: float | None = None
    grasp_foliation: str | None = None


@dataclass(frozen=True)
class PlanProblem:
    """The problem a plan file carries (its ``problem_source``): the problem description it
    was built from (``spec``, the problem file's content as plain data), the file it was read
    from (``file``, an absolute path; ``None`` for a description given as data: relative
    paths in ``spec`` are relative to that file's folder) and ``digest``, the description's
    content hash (:func:`folifarm.plan_problem.spec_digest`)."""

    spec: dict[str, Any] = field(repr=False)
    file: str | None
    digest: str


@dataclass(frozen=True)
class Plan:
    """A solved plan: the problem it solves (``problem``: its name; ``source``: the problem
    itself where the file carries it, ``None`` in files written before plans did), its
    problem-construction seed and its steps."""

    problem: str
    problem_seed: int
    steps: tuple[PlanStep, ...]
    raw: dict[str, Any] = field(repr=False)
    source: PlanProblem | None = None


def _pose(entry: dict[str, Any], key: str, where: str) -> NDArray[np.float64] | None:
    if key not in entry:
        return None
    try:
        return as_pose(entry[key], f"{where}.{key}")
    except FolifarmError as exc:
        raise PlanError(f"{where}.{key}", str(exc)) from None


def _problem_source(raw: dict[str, Any]) -> PlanProblem | None:
    src = raw.get("problem_source")
    if src is None:
        return None
    if not isinstance(src, dict):
        raise PlanError("problem_source", "expected an object {spec, file, digest}")
    spec, file, digest = src.get("spec"), src.get("file"), src.get("digest")
    if not isinstance(spec, dict):
        raise PlanError("problem_source.spec", "expected the problem description (an object)")
    if file is not None and (not isinstance(file, str) or not file):
        raise PlanError("problem_source.file", f"expected a file path or null, got {file!r}")
    if not (isinstance(digest, str) and len(digest) == 16
            and all(c in "0123456789abcdef" for c in digest)):
        raise PlanError("problem_source.digest", f"expected 16 hex digits, got {digest!r}")
    return PlanProblem(spec, file, digest)


def plan_from_dict(raw: Any) -> Plan:
    """Check and convert a plan's JSON object."""
    if not isinstance(raw, dict):
        raise PlanError("plan", "expected a JSON object")
    if raw.get("success") is not True:
        raise PlanError("success", f"the plan is not a solved one (status "
                        f"{raw.get('status')!r}: {raw.get('message', '')})")
    if not isinstance(raw.get("problem"), str):
        raise PlanError("problem", "missing problem name")
    tasks = raw.get("tasks")
    if not isinstance(tasks, list) or not tasks:
        raise PlanError("tasks", "expected a non-empty list")
    names = raw.get("joint_names")
    dof = len(names) if isinstance(names, list) and names else None
    steps = []
    for i, t in enumerate(tasks):
        where = f"tasks[{i}]"
        if not isinstance(t, dict):
            raise PlanError(where, "expected an object")
        try:
            kind = StepKind(t.get("kind"))
        except ValueError:
            raise PlanError(f"{where}.kind", f"unknown kind {t.get('kind')!r}") from None
        try:
            path = np.asarray(t.get("path"), dtype=float)
        except (TypeError, ValueError):
            raise PlanError(f"{where}.path", "not a list of joint vectors") from None
        if dof is None and path.ndim == 2:
            dof = path.shape[1]
        if path.ndim != 2 or path.shape[1] != dof or len(path) == 0 or not np.isfinite(path).all():
            raise PlanError(f"{where}.path", f"expected finite [n, {dof or 'dof'}] (one value "
                            f"per joint of joint_names), got shape {path.shape}")
        X_WO = _pose(t, "X_WorldObject", where)
        X_OH = _pose(t, "X_ObjectHand", where)
        if kind is not StepKind.GRASP and X_WO is None:
            raise PlanError(f"{where}.X_WorldObject", "missing")
        if kind is not StepKind.PLACEMENT and X_OH is None:
            raise PlanError(f"{where}.X_ObjectHand", "missing")
        tilt = t.get("tilt_tolerance_rad")
        if kind is StepKind.GRASP and not isinstance(tilt, int | float):
            raise PlanError(f"{where}.tilt_tolerance_rad", "missing")
        steps.append(PlanStep(kind, str(t.get("foliation", "")), str(t.get("manifold", "")),
                              path, X_WO, X_OH, None if tilt is None else float(tilt),
                              t.get("grasp_foliation")))
    return Plan(raw["problem"], int(raw.get("problem_seed", 0)), tuple(steps), raw,
                _problem_source(raw))


def load_plan(path: Path | str) -> Plan:
    """Read a plan file written by ``folifarm solve --out``."""
    p = Path(path)
    if not p.is_file():
        raise PlanError(str(p), "plan file does not exist")
    try:
        raw = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PlanError(str(p), f"not JSON ({exc})") from None
    return plan_from_dict(raw)
