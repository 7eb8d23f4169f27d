"""The problem a plan solves: the record a plan file carries, and the problem it rebuilds.

A plan file names its problem (``problem``) and, since issue 24, carries it
(``problem_source``, docs/plan-format.md): the problem description it was built from (the
problem file's content as plain data), the absolute path of that file (relative paths in the
description, a robot file or a mesh, are relative to its folder; ``null`` for a description
given as data) and the description's content hash (:func:`spec_digest`). ``folifarm
validate`` and ``folifarm view`` rebuild the problem from it (:func:`problem_for_plan`), so a
plan of one's own problem file needs no ``--problem``; a plan written before plans carried
their problem is rebuilt from its name (a shipped problem), as before. The plan's
``robot_digest`` is checked against the rebuilt problem's robot.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from folifarm.coordinator.construction.builder import (
    load_problem,
    problem_from_spec,
    resolve_problem_file,
)
from folifarm.coordinator.construction.spec import ProblemSpec, load_spec, spec_from_dict
from folifarm.shared.plan_file import Plan, PlanError
from folifarm.shared.problem import Problem


def spec_digest(spec: ProblemSpec) -> str:
    """The content hash of a problem description, 16 hex digits: its fields as canonical
    JSON (the ``robot`` entry left out) and its robot's description digest (the robot's
    fields and the bytes of its URDF, SRDF and meshes, wherever their files lie)."""
    fields = {k: v for k, v in spec.raw.items() if k != "robot"}
    h = hashlib.sha256(json.dumps(fields, sort_keys=True, default=str).encode())
    h.update(b"\0robot\0" + spec.robot.digest.encode())
    return h.hexdigest()[:16]


def source_record(source: str | os.PathLike[str] | Mapping[str, Any]) -> dict[str, Any]:
    """The ``problem_source`` entry of a plan of ``source`` (a shipped problem's name, a
    problem file, or the description as a mapping): ``{spec, file, digest}``."""
    if isinstance(source, Mapping):
        spec, file = spec_from_dict(dict(source)), None
    else:
        path = resolve_problem_file(os.fspath(source))
        spec, file = load_spec(path), str(path.resolve())
    raw = json.loads(json.dumps(spec.raw, default=str))
    return {"spec": raw, "file": file, "digest": spec_digest(spec)}


def problem_for_plan(plan: Plan, problem: str | os.PathLike[str] | Mapping[str, Any]
                     | Problem | None = None, *, seed: int | None = None,
                     progress: bool = False) -> Problem:
    """The built problem ``plan`` solves: ``problem`` when given (a name, a file, a
    description or a :class:`Problem`), else the one the plan carries, else (older plan
    files) the shipped problem it names; built with ``seed`` (default: the plan's
    ``problem_seed``). Raises :class:`PlanError` naming the field when the carried
    description does not match its digest or the plan's robot is not the problem's."""
    seed = plan.problem_seed if seed is None else seed
    if isinstance(problem, Problem):
        built = problem
    elif isinstance(problem, Mapping):
        built = problem_from_spec(spec_from_dict(dict(problem)), seed, progress=progress)
    elif problem is not None:
        built = load_problem(os.fspath(problem), seed, progress=progress)
    elif plan.source is None:
        built = load_problem(plan.problem, seed, progress=progress)
    else:
        src = plan.source
        spec = spec_from_dict(src.spec, base_dir=Path(src.file).parent if src.file else None)
        _check_robot(plan, spec.robot.digest, spec.robot.name)
        if spec_digest(spec) != src.digest:
            raise PlanError("problem_source.digest", f"the problem description the plan "
                            f"carries has digest {spec_digest(spec)} here, {src.digest} when "
                            "the plan was written (an edited plan file?)")
        built = problem_from_spec(spec, seed, progress=progress)
    _check_robot(plan, built.robot.digest, built.robot.name)
    return built


def _check_robot(plan: Plan, digest: str, name: str) -> None:
    planned = plan.raw.get("robot_digest")
    if planned and digest and planned != digest:
        raise PlanError("robot_digest", f"the plan was made for robot "
                        f"{plan.raw.get('robot', '?')!r} with digest {planned}; the problem's "
                        f"robot {name!r} has digest {digest} here (other robot files? give "
                        "the problem it solves with --problem)")
