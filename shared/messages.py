"""Farm messages: frozen dataclasses with ``to_wire``/``from_wire`` over the one codec seam
(:mod:`folifarm.shared.codec`, msgpack with a schema version).

Every message class has a wire ``KIND`` and :meth:`encode` / :meth:`decode` helpers;
:meth:`decode` raises :class:`~folifarm.shared.errors.MessageError` on anything malformed
(wrong schema, wrong kind, missing or mistyped fields, bad array shapes) so that a receiver
can answer with an :class:`ErrorReply` and keep serving. Schemas: ``docs/protocol.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import NDArray

from folifarm.shared import codec
from folifarm.shared.errors import MessageError
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult
from folifarm.shared.tags import SampleTag

_N_TAGS = len(SampleTag)


def _get(body: Any, name: str, kind: type | tuple[type, ...]) -> Any:
    if not isinstance(body, dict):
        raise MessageError("message body is not a mapping")
    if name not in body:
        raise MessageError(f"field {name!r} missing")
    value = body[name]
    # bool is an int subclass: never accept it for a numeric field (or vice versa)
    if isinstance(value, bool) and kind is not bool:
        raise MessageError(f"field {name!r} has type bool")
    if not isinstance(value, kind):
        raise MessageError(f"field {name!r} has type {type(value).__name__}")
    return value


def _finite(body: Any, name: str) -> float:
    v = float(_get(body, name, (int, float)))
    if not math.isfinite(v):
        raise MessageError(f"field {name!r} is not finite")
    return v


class _Message:
    """Mixin: ``encode``/``decode`` through :func:`codec.pack`/:func:`codec.unpack`."""

    KIND: ClassVar[str]

    def to_wire(self) -> dict[str, Any]:  # pragma: no cover - overridden
        raise NotImplementedError

    @classmethod
    def from_wire(cls, body: Any) -> Self:  # pragma: no cover - overridden
        raise NotImplementedError

    def encode(self) -> bytes:
        return codec.pack(self.KIND, self.to_wire())

    @classmethod
    def decode(cls, payload: bytes) -> Self:
        body = codec.unpack(payload, cls.KIND)
        try:
            return cls.from_wire(body)
        except MessageError:
            raise
        except Exception as exc:  # any decoding slip becomes a MessageError
            raise MessageError(f"malformed {cls.KIND}: {type(exc).__name__}: {exc}") from exc


class ErrorCode(StrEnum):
    """Why a request was refused. The values are part of the wire protocol."""

    MALFORMED = "malformed"
    UNKNOWN_PROBLEM = "unknown_problem"
    UNKNOWN_PLANNER = "unknown_planner"
    PLAN_FAILED = "plan_failed"
    SHUTTING_DOWN = "shutting_down"


@dataclass(frozen=True)
class ErrorReply(_Message):
    """Sent with ``query.reply_err`` when a request cannot be served."""

    KIND: ClassVar[str] = "error"
    code: ErrorCode
    message: str

    def to_wire(self) -> dict[str, Any]:
        return {"code": self.code.value, "message": self.message}

    @classmethod
    def from_wire(cls, body: Any) -> ErrorReply:
        try:
            code = ErrorCode(_get(body, "code", str))
        except ValueError as exc:
            raise MessageError(f"unknown error code: {exc}") from exc
        return cls(code, _get(body, "message", str))


# -- dispatch -----------------------------------------------------------------------------
@dataclass(frozen=True)
class JobRequest(_Message):
    """An idle worker asks for its next job (payload of a ``get`` on ``jobs/next``)."""

    KIND: ClassVar[str] = "job_request"
    worker_id: str

    def to_wire(self) -> dict[str, Any]:
        return {"worker_id": self.worker_id}

    @classmethod
    def from_wire(cls, body: Any) -> JobRequest:
        return cls(_get(body, "worker_id", str))


@dataclass(frozen=True)
class JobOffer(_Message):
    """The coordinator's answer to a :class:`JobRequest`: a job, or ``None`` (ask again)."""

    KIND: ClassVar[str] = "job_offer"
    job: MotionJob | None

    def to_wire(self) -> dict[str, Any]:
        return {"job": None if self.job is None else self.job.to_wire()}

    @classmethod
    def from_wire(cls, body: Any) -> JobOffer:
        if not isinstance(body, dict) or "job" not in body:
            raise MessageError("field 'job' missing")
        j = body["job"]
        return cls(None if j is None else MotionJob.from_wire(j))


def _samples_tags(body: Any) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    samples = _get(body, "samples", np.ndarray)
    tags = _get(body, "tags", np.ndarray)
    if samples.ndim != 2 or tags.ndim != 1 or len(samples) != len(tags):
        raise MessageError("samples must be [m, dof] and tags [m]")
    if tags.size and int(tags.max()) >= _N_TAGS:
        raise MessageError("unknown sample tag")
    return samples.astype(np.float64, copy=False), tags.astype(np.uint8, copy=False)


@dataclass(frozen=True)
class FeedbackBatch(_Message):
    """Tagged samples of one attempt of a job, streamed while it plans.

    Batch ``seq`` (0, 1, ...) of attempt ``attempt`` holds the samples following those of
    batches ``0..seq-1``: the concatenation of an attempt's batches is the samples of its
    result, in order.
    """

    KIND: ClassVar[str] = "feedback"
    job_id: str
    attempt: int
    seq: int
    worker_id: str
    samples: NDArray[np.float64] = field(repr=False)
    tags: NDArray[np.uint8] = field(repr=False)

    @property
    def n_samples(self) -> int:
        return int(len(self.tags))

    def to_wire(self) -> dict[str, Any]:
        return {"job_id": self.job_id, "attempt": self.attempt, "seq": self.seq,
                "worker_id": self.worker_id, "samples": self.samples, "tags": self.tags}

    @classmethod
    def from_wire(cls, body: Any) -> FeedbackBatch:
        samples, tags = _samples_tags(body)
        return cls(_get(body, "job_id", str), _get(body, "attempt", int),
                   _get(body, "seq", int), _get(body, "worker_id", str), samples, tags)


@dataclass(frozen=True)
class JobResultMessage(_Message):
    """A worker's result of one attempt (payload of a ``get`` on ``jobs/result``).

    ``n_batches``: how many feedback batches the attempt streamed before this result.
    """

    KIND: ClassVar[str] = "job_result"
    job_id: str
    attempt: int
    worker_id: str
    result: MotionResult
    n_batches: int

    def to_wire(self) -> dict[str, Any]:
        return {"job_id": self.job_id, "attempt": self.attempt, "worker_id": self.worker_id,
                "result": self.result.to_wire(), "n_batches": self.n_batches}

    @classmethod
    def from_wire(cls, body: Any) -> JobResultMessage:
        r = _get(body, "result", dict)
        samples, tags = _samples_tags(r)
        try:
            result = MotionResult.from_wire(r)
        except (KeyError, TypeError, ValueError) as exc:
            raise MessageError(f"malformed motion result: {exc}") from exc
        if result.path.ndim != 2:
            raise MessageError("result path must be [n, dof]")
        return cls(_get(body, "job_id", str), _get(body, "attempt", int),
                   _get(body, "worker_id", str), result, _get(body, "n_batches", int))


@dataclass(frozen=True)
class ResultAck(_Message):
    """The coordinator's answer to a result: ``accepted`` false for a stale attempt."""

    KIND: ClassVar[str] = "result_ack"
    job_id: str
    attempt: int
    accepted: bool

    def to_wire(self) -> dict[str, Any]:
        return {"job_id": self.job_id, "attempt": self.attempt, "accepted": self.accepted}

    @classmethod
    def from_wire(cls, body: Any) -> ResultAck:
        return cls(_get(body, "job_id", str), _get(body, "attempt", int),
                   _get(body, "accepted", bool))


@dataclass(frozen=True)
class CancelMessage(_Message):
    """Stop planning these jobs (any attempt); workers answer with a ``CANCELLED`` result."""

    KIND: ClassVar[str] = "cancel"
    job_ids: tuple[str, ...]

    def to_wire(self) -> dict[str, Any]:
        return {"job_ids": list(self.job_ids)}

    @classmethod
    def from_wire(cls, body: Any) -> CancelMessage:
        ids = _get(body, "job_ids", list)
        if not all(isinstance(i, str) for i in ids):
            raise MessageError("job_ids must be strings")
        return cls(tuple(ids))


# -- workers ------------------------------------------------------------------------------
class WorkerState(StrEnum):
    IDLE = "idle"
    BUSY = "busy"


@dataclass(frozen=True)
class WorkerHeartbeat(_Message):
    """Published by each worker every ``heartbeat period`` (0.5 s by default).

    ``load``: the host's 1-minute load average divided by its core count.
    """

    KIND: ClassVar[str] = "heartbeat"
    worker_id: str
    host: str
    pid: int
    load: float
    jobs_done: int
    state: WorkerState
    current_job: str = ""

    def to_wire(self) -> dict[str, Any]:
        return {"worker_id": self.worker_id, "host": self.host, "pid": self.pid,
                "load": self.load, "jobs_done": self.jobs_done, "state": self.state.value,
                "current_job": self.current_job}

    @classmethod
    def from_wire(cls, body: Any) -> WorkerHeartbeat:
        try:
            state = WorkerState(_get(body, "state", str))
        except ValueError as exc:
            raise MessageError(f"unknown worker state: {exc}") from exc
        return cls(_get(body, "worker_id", str), _get(body, "host", str),
                   _get(body, "pid", int), _finite(body, "load"), _get(body, "jobs_done", int),
                   state, _get(body, "current_job", str))


@dataclass(frozen=True)
class WorkerStatus:
    """One worker as the coordinator sees it (part of :class:`FarmStatus`).

    ``seconds_since_heartbeat``: −1 if none was received yet.
    """

    worker_id: str
    host: str
    pid: int
    alive: bool
    jobs_done: int
    load: float
    current_job: str
    seconds_since_heartbeat: float

    def to_wire(self) -> dict[str, Any]:
        return {"worker_id": self.worker_id, "host": self.host, "pid": self.pid,
                "alive": self.alive, "jobs_done": self.jobs_done, "load": self.load,
                "current_job": self.current_job,
                "seconds_since_heartbeat": self.seconds_since_heartbeat}

    @classmethod
    def from_wire(cls, body: Any) -> WorkerStatus:
        return cls(_get(body, "worker_id", str), _get(body, "host", str),
                   _get(body, "pid", int), _get(body, "alive", bool),
                   _get(body, "jobs_done", int), _finite(body, "load"),
                   _get(body, "current_job", str), _finite(body, "seconds_since_heartbeat"))


@dataclass(frozen=True)
class ProblemInFlight:
    """A plan request the coordinator is working on."""

    request_id: str
    problem: str
    planner: str
    seconds: float

    def to_wire(self) -> dict[str, Any]:
        return {"request_id": self.request_id, "problem": self.problem,
                "planner": self.planner, "seconds": self.seconds}

    @classmethod
    def from_wire(cls, body: Any) -> ProblemInFlight:
        return cls(_get(body, "request_id", str), _get(body, "problem", str),
                   _get(body, "planner", str), _finite(body, "seconds"))


@dataclass(frozen=True)
class FarmStatus(_Message):
    """Reply of ``<p>/status``. ``workers`` includes gone workers (``alive`` false)."""

    KIND: ClassVar[str] = "status"
    coordinator_id: str
    workers: tuple[WorkerStatus, ...]
    queue_length: int
    running_jobs: int
    problems_in_flight: tuple[ProblemInFlight, ...]
    jobs_accepted: int
    results_ignored: int
    requeued: int

    @property
    def alive_workers(self) -> tuple[WorkerStatus, ...]:
        return tuple(w for w in self.workers if w.alive)

    def to_wire(self) -> dict[str, Any]:
        return {"coordinator_id": self.coordinator_id,
                "workers": [w.to_wire() for w in self.workers],
                "queue_length": self.queue_length, "running_jobs": self.running_jobs,
                "problems_in_flight": [p.to_wire() for p in self.problems_in_flight],
                "jobs_accepted": self.jobs_accepted, "results_ignored": self.results_ignored,
                "requeued": self.requeued}

    @classmethod
    def from_wire(cls, body: Any) -> FarmStatus:
        return cls(_get(body, "coordinator_id", str),
                   tuple(WorkerStatus.from_wire(w) for w in _get(body, "workers", list)),
                   _get(body, "queue_length", int), _get(body, "running_jobs", int),
                   tuple(ProblemInFlight.from_wire(p)
                         for p in _get(body, "problems_in_flight", list)),
                   _get(body, "jobs_accepted", int), _get(body, "results_ignored", int),
                   _get(body, "requeued", int))


# -- query API ----------------------------------------------------------------------------
@dataclass(frozen=True)
class PlanRequest(_Message):
    """Payload of a ``get`` on ``<p>/plan``: exactly one of ``problem_name`` (a shipped
    problem, or a problem file path on the coordinator's machine) and ``problem_bytes``
    (:meth:`Problem.to_bytes`), the task planner's name and the loop options
    (``wall_limit``: optional budget of the whole solve in seconds; absent on the wire =
    none)."""

    KIND: ClassVar[str] = "plan_request"
    problem_name: str | None = None
    problem_bytes: bytes | None = field(default=None, repr=False)
    planner: str = "mtg-repmap"
    max_loops: int = 100
    time_limit: float = 2.0
    rho: float = 0.8
    seed: int = 0
    wall_limit: float | None = None

    def __post_init__(self) -> None:
        if (self.problem_name is None) == (self.problem_bytes is None):
            raise MessageError("plan request: give exactly one of problem_name, problem_bytes")
        if self.max_loops < 1:
            raise MessageError("plan request: max_loops must be at least 1")
        if not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise MessageError("plan request: time_limit must be positive")
        if not (math.isfinite(self.rho) and 0.0 <= self.rho <= 1.0):
            raise MessageError("plan request: rho must be in [0, 1]")
        if self.wall_limit is not None and not (math.isfinite(self.wall_limit)
                                                and self.wall_limit > 0):
            raise MessageError("plan request: wall_limit must be positive")

    def to_wire(self) -> dict[str, Any]:
        return {"problem_name": self.problem_name, "problem_bytes": self.problem_bytes,
                "planner": self.planner, "max_loops": self.max_loops,
                "time_limit": self.time_limit, "rho": self.rho, "seed": self.seed,
                **({} if self.wall_limit is None else {"wall_limit": self.wall_limit})}

    @classmethod
    def from_wire(cls, body: Any) -> PlanRequest:
        name = _get(body, "problem_name", (str, type(None)))
        raw = _get(body, "problem_bytes", (bytes, type(None)))
        return cls(name, raw, _get(body, "planner", str), _get(body, "max_loops", int),
                   _finite(body, "time_limit"), _finite(body, "rho"), _get(body, "seed", int),
                   _finite(body, "wall_limit") if isinstance(body, dict) and "wall_limit" in body
                   else None)


@dataclass(frozen=True)
class PlanReply(_Message):
    """Reply of ``<p>/plan``: the loop's summary (``PlanResult.summary()``) and its full
    JSON-ready result (``PlanResult.to_json_dict()``)."""

    KIND: ClassVar[str] = "plan_reply"
    summary: dict[str, Any]
    result: dict[str, Any] = field(repr=False)

    @property
    def success(self) -> bool:
        return bool(self.summary.get("success", False))

    def to_wire(self) -> dict[str, Any]:
        return {"summary": self.summary, "result": self.result}

    @classmethod
    def from_wire(cls, body: Any) -> PlanReply:
        return cls(_get(body, "summary", dict), _get(body, "result", dict))
