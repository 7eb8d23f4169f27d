"""The execution check's report and its farm messages (issue 13 items 1 and 4).

:class:`ExecutionReport` is what ``folifarm validate`` prints (``--json``: its
:meth:`~ExecutionReport.to_json_dict`), whether the plan ran here
(:func:`folifarm.workers.sim.execute.execute_plan`) or on a farm worker. On the farm a client
sends a :class:`ValidateRequest` to one worker's queryable ``<p>/validate/<worker id>``
(:meth:`folifarm.shared.keys.Keys.validate`) and gets a :class:`ValidateReply` or an
:class:`~folifarm.shared.messages.ErrorReply` (``malformed``: the plan or the problem, the
message names the field; ``unknown_problem``: a ``problem_key`` neither the worker nor the
coordinator holds; ``busy``: the worker's validation queue is full, ask another;
``sim_failed``: the simulation itself could not run). Frames and units: world = the robot's base;
m, rad, deg, s (see ``workers/sim/execute.py``). Wire schemas: ``docs/protocol.md``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

from folifarm.shared.errors import MessageError
from folifarm.shared.keys import MAX_CHUNK
from folifarm.shared.messages import MAX_MESSAGE_CHARS, MAX_PROBLEM_BYTES
from folifarm.shared.wire import WireMessage, bounded

MAX_PLAN_BYTES = 16 * 2**20
"""Largest plan (its JSON text, UTF-8) a validation request may carry, bytes."""
MAX_REPORTED = 256
"""At most this many contact events / failures travel in one report."""
ID = bounded(MAX_CHUNK)
NAME = bounded(MAX_CHUNK * 2)


class Check(StrEnum):
    """What an execution check can fail on (the report field it concerns)."""

    TRACKING = "max_tracking_error_rad"
    TILT = "max_object_tilt_deg"
    FINAL_POSITION = "object_final_position_error_m"
    CONTACTS = "unexpected_contacts"
    GRASP = "max_grasp_offset_m"


@dataclass(frozen=True)
class ContactEvent(WireMessage):
    """Unexpected contact of ``body`` (an arm link or the cup) with ``obstacle``: first seen in
    task ``task`` at ``time`` (s from the plan's start), ``steps`` simulated steps in contact
    during that task, ``max_impulse`` (N s) and ``max_penetration_m`` over them."""

    task: int
    time: float
    body: str = field(metadata=NAME)
    obstacle: str = field(metadata=NAME)
    steps: int
    max_impulse: float
    max_penetration_m: float


@dataclass(frozen=True)
class Failure(WireMessage):
    """One failed check: which ``check``, ``value`` against ``limit``, at task ``task`` and
    ``time`` (s from the plan's start) where it was worst or first seen."""

    check: Check
    value: float
    limit: float
    task: int
    time: float
    message: str = field(metadata=bounded(MAX_MESSAGE_CHARS))


@dataclass(frozen=True)
class ExecutionReport(WireMessage):
    """Result of an execution check (field names as in the ``--json`` output)."""

    executed: bool
    max_tracking_error_rad: float
    max_object_tilt_deg: float
    object_final_position_error_m: float
    unexpected_contacts: tuple[ContactEvent, ...]
    trajectory_seconds: float
    sim_seconds: float
    wall_seconds: float
    max_grasp_offset_m: float
    failures: tuple[Failure, ...]
    task_start_seconds: tuple[float, ...]

    def to_json_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["unexpected_contacts"] = [asdict(c) for c in self.unexpected_contacts]
        d["failures"] = [{**asdict(f), "check": f.check.value} for f in self.failures]
        return d

    def wire_check(self) -> None:
        if len(self.unexpected_contacts) > MAX_REPORTED or len(self.failures) > MAX_REPORTED:
            raise MessageError(f"a report carries at most {MAX_REPORTED} contacts/failures")
        if self.executed == bool(self.failures):
            raise MessageError("executed must be true exactly when failures is empty")


@dataclass(frozen=True)
class ValidationLimits(WireMessage):
    """The tolerances of a check (``folifarm validate``'s options; defaults = the CLI's):
    tilt beyond each grasp task's tolerance (deg), the cup's final distance from the goal
    (m), the joint tracking error (rad), the cup's distance from the planned grasp (m), and
    fractions (0, 1] of the robot's velocity/acceleration limits."""

    tilt_margin_deg: float = 2.0
    max_final_error_m: float = 0.02
    max_tracking_error_rad: float = 0.05
    max_grasp_offset_m: float = 0.02
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("tilt_margin_deg", "max_final_error_m", "max_tracking_error_rad",
                     "max_grasp_offset_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise MessageError(f"field {name!r} must be a positive number, got {v!r}")
        for name in ("velocity_scale", "acceleration_scale"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 < v <= 1.0):
                raise MessageError(f"field {name!r} must be in (0, 1], got {v!r}")


@dataclass(frozen=True)
class ValidateRequest(WireMessage):
    """Check one plan under physics on the worker whose ``<p>/validate/<id>`` is queried.

    ``plan_json``: the plan file's text (UTF-8 JSON, ``docs/plan-format.md``). The problem is
    exactly one of ``problem_key`` (a problem key of the farm: one the worker holds from its
    jobs, else fetched from the coordinator's ``<p>/problem/<key>``) or ``problem_bytes``
    (:meth:`Problem.to_bytes`, built by the client; file references are refused)."""

    KIND: ClassVar[str] = "validate_request"
    request_id: str = field(metadata=ID)
    plan_json: bytes = field(repr=False, metadata=bounded(MAX_PLAN_BYTES))
    limits: ValidationLimits = field(default_factory=ValidationLimits)
    problem_key: str | None = field(default=None, metadata=ID)
    problem_bytes: bytes | None = field(default=None, repr=False,
                                        metadata=bounded(MAX_PROBLEM_BYTES))

    def wire_check(self) -> None:
        if (self.problem_key is None) == (self.problem_bytes is None):
            raise MessageError("validate request: give exactly one of problem_key, "
                               "problem_bytes")


@dataclass(frozen=True)
class ValidateReply(WireMessage):
    """A worker's answer: the ``report`` of request ``request_id``, checked by ``worker_id``
    against ``problem`` (its name)."""

    KIND: ClassVar[str] = "validate_reply"
    request_id: str = field(metadata=ID)
    worker_id: str = field(metadata=ID)
    problem: str = field(metadata=NAME)
    report: ExecutionReport
