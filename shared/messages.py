"""Farm messages: frozen dataclasses on the one strict codec of :mod:`folifarm.shared.wire`
(fields named once, in the dataclass; msgpack with a schema version underneath,
:mod:`folifarm.shared.codec`).

Every message sent on its own has a wire ``KIND`` and :meth:`encode` / :meth:`decode`;
:meth:`decode` raises :class:`~folifarm.shared.errors.MessageError` on anything malformed
(wrong schema, wrong kind, missing or mistyped fields, bad values or array shapes) so that
a receiver can answer with an :class:`ErrorReply` and keep serving. Schemas:
``docs/protocol.md`` (kept in step by ``tests/shared/test_protocol_doc.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.components import (  # ComponentModel: a protocol message
    SPARSE_COUNTS,
    ComponentModel,  # noqa: F401
    check_counts,
)
from folifarm.shared.errors import MessageError
from folifarm.shared.keys import MAX_CHUNK
from folifarm.shared.motion_job import SEED_MAX, MotionJob
from folifarm.shared.motion_result import MotionResult
from folifarm.shared.tags import SampleTag
from folifarm.shared.wire import OPTIONAL, WireMessage, array, bounded

MAX_PROBLEM_BYTES = 16 * 2**20
"""Largest serialised problem a plan request may carry (bytes; ``crossing`` is ~1.5 MB)."""
MAX_MESSAGE_CHARS = 1000
"""Longest human-readable message (error replies, result messages), characters."""
ID = bounded(MAX_CHUNK)


class ErrorCode(StrEnum):
    """Why a request was refused. The values are part of the wire protocol."""

    MALFORMED = "malformed"
    UNKNOWN_PROBLEM = "unknown_problem"
    UNKNOWN_PLANNER = "unknown_planner"
    PLAN_FAILED = "plan_failed"
    SHUTTING_DOWN = "shutting_down"
    INTERRUPTED = "interrupted"
    """The same request was in flight when a previous coordinator process stopped
    (``--state``): it was not resumed; send it again to plan it anew."""
    BUSY = "busy"
    """A worker's execution-check queue is full (``<p>/validate/<id>``): ask another; or
    the coordinator's plan queue is full (``<p>/plan``): retry later."""
    SIM_FAILED = "sim_failed"
    """An execution check could not run its simulation (not a verdict on the plan)."""


@dataclass(frozen=True)
class ErrorReply(WireMessage):
    """Sent with ``query.reply_err`` when a request cannot be served."""

    KIND: ClassVar[str] = "error"
    code: ErrorCode
    message: str = field(metadata=bounded(MAX_MESSAGE_CHARS))


# -- dispatch -----------------------------------------------------------------------------
@dataclass(frozen=True)
class JobRequest(WireMessage):
    """An idle worker asks for its next job (payload of a ``get`` on ``jobs/next``)."""

    KIND: ClassVar[str] = "job_request"
    worker_id: str = field(metadata=ID)


@dataclass(frozen=True)
class JobOffer(WireMessage):
    """The coordinator's answer to a :class:`JobRequest`: a job, or ``None`` (ask again)."""

    KIND: ClassVar[str] = "job_offer"
    job: MotionJob | None


def _check_samples(samples: NDArray[np.float64], tags: NDArray[np.uint8]) -> None:
    if len(samples) != len(tags):
        raise MessageError("samples must be [m, dof] and tags [m]")
    if tags.size and int(tags.max()) >= len(SampleTag):
        raise MessageError("unknown sample tag")


@dataclass(frozen=True)
class FeedbackBatch(WireMessage):
    """Tagged samples of one attempt of a job, streamed while it plans.

    Batch ``seq`` (0, 1, ...) of attempt ``attempt`` holds the samples following those of
    batches ``0..seq-1``: the concatenation of an attempt's batches is the samples of its
    result, in order.

    ``counts`` (optional, for a job naming a ``classifier``): the batch's samples already
    classified by the worker, ``[K, n_tags]`` (how many samples of each roadmap component
    carry each tag); ``samples``/``tags`` are then empty and the batch holds
    ``counts.sum()`` samples. A counted batch may follow a lost one (its ``seq`` jumps):
    the result's ``counts`` make the attempt's total exact.
    """

    KIND: ClassVar[str] = "feedback"
    job_id: str = field(metadata=ID)
    attempt: int
    seq: int
    worker_id: str = field(metadata=ID)
    samples: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 2))
    tags: NDArray[np.uint8] = field(repr=False, metadata=array(np.uint8, 1))
    counts: NDArray[np.int64] | None = field(default=None, repr=False,
                                             metadata=SPARSE_COUNTS)
    lease: str = field(default="", metadata={**OPTIONAL, **bounded(64)})
    """The lease token of the job's offer (:attr:`MotionJob.lease`)."""

    @property
    def n_samples(self) -> int:
        if self.counts is not None:
            return int(self.counts.sum())
        return int(len(self.tags))

    def wire_check(self) -> None:
        _check_samples(self.samples, self.tags)
        if self.counts is not None:
            check_counts(self.counts, "feedback")
            if len(self.tags):
                raise MessageError("feedback: a counted batch carries no raw samples")


@dataclass(frozen=True)
class JobResultMessage(WireMessage):
    """A worker's result of one attempt (payload of a ``get`` on ``jobs/result``).

    ``n_batches``: how many feedback batches the attempt streamed before this result.
    ``counts`` (optional, counted jobs): the attempt's tag counts per component over all
    its samples, ``[K, n_tags]``; the result's ``samples``/``tags`` may then be empty.
    ``wants_next`` (optional): the worker is idle after this result and asks for its next
    job in the same query: after the :class:`ResultAck` the coordinator answers it like a
    :class:`JobRequest`, with a second reply, a :class:`JobOffer` (one round trip per job
    instead of two; issue 14).
    """

    KIND: ClassVar[str] = "job_result"
    job_id: str = field(metadata=ID)
    attempt: int
    worker_id: str = field(metadata=ID)
    result: MotionResult
    n_batches: int
    counts: NDArray[np.int64] | None = field(default=None, repr=False,
                                             metadata=SPARSE_COUNTS)
    wants_next: bool = field(default=False, metadata=OPTIONAL)
    lease: str = field(default="", metadata={**OPTIONAL, **bounded(64)})
    """The lease token of the job's offer (:attr:`MotionJob.lease`): a result without the
    current offer's token is ignored (``results_ignored``)."""

    @property
    def n_samples(self) -> int:
        """Samples of the attempt (the counts' total for a counted result)."""
        return self.result.n_samples if self.counts is None else int(self.counts.sum())

    def wire_check(self) -> None:
        if self.counts is not None:
            check_counts(self.counts, "job result")


@dataclass(frozen=True)
class ResultAck(WireMessage):
    """The coordinator's answer to a result: ``accepted`` false for a stale attempt."""

    KIND: ClassVar[str] = "result_ack"
    job_id: str = field(metadata=ID)
    attempt: int
    accepted: bool


@dataclass(frozen=True)
class CancelMessage(WireMessage):
    """Stop planning these jobs (any attempt); workers answer with a ``CANCELLED`` result."""

    KIND: ClassVar[str] = "cancel"
    job_ids: tuple[str, ...] = field(metadata=ID)


# -- workers ------------------------------------------------------------------------------
class WorkerState(StrEnum):
    IDLE = "idle"
    BUSY = "busy"


@dataclass(frozen=True)
class WorkerHeartbeat(WireMessage):
    """Published by each worker every ``heartbeat period`` (0.5 s by default).

    ``load``: the host's 1-minute load average divided by its core count.
    ``current_job``: the job being planned, ``None`` when idle.
    """

    KIND: ClassVar[str] = "heartbeat"
    worker_id: str = field(metadata=ID)
    host: str
    pid: int
    load: float
    jobs_done: int
    state: WorkerState
    current_job: str | None = None


@dataclass(frozen=True)
class WorkerStatus(WireMessage):
    """One worker as the coordinator sees it (part of :class:`FarmStatus`).

    ``host``/``pid``: ``None`` until its first heartbeat (a worker known only from its job
    requests or its token). ``current_job``: ``None`` when it holds no job.
    ``seconds_since_heartbeat``: −1 if none was received yet. ``results_refused``:
    its solved results that failed the coordinator's verification (``last_refusal``: why,
    the latest); ``quarantined``: it gets no more jobs (too many refused results).
    """

    worker_id: str = field(metadata=ID)
    host: str | None
    pid: int | None
    alive: bool
    jobs_done: int
    load: float
    current_job: str | None
    seconds_since_heartbeat: float
    results_refused: int = 0
    quarantined: bool = False
    last_refusal: str = ""


@dataclass(frozen=True)
class ProblemInFlight(WireMessage):
    """A plan request the coordinator is working on."""

    request_id: str
    problem: str
    planner: str
    seconds: float


@dataclass(frozen=True)
class FarmStatus(WireMessage):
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
    results_refused: int = 0
    batches_dropped: int = field(default=0, metadata=OPTIONAL)
    """Feedback batches not taken (stale attempt, not the owner, a repeated or older seq)."""
    batches_late: int = field(default=0, metadata=OPTIONAL)
    """Feedback batches that arrived after their attempt's result (whose samples they
    are part of: nothing is lost)."""
    seq_gaps: int = field(default=0, metadata=OPTIONAL)
    """Feedback batches that never arrived (seq jumps); their samples are taken from the
    result."""
    malformed: int = field(default=0, metadata=OPTIONAL)
    """Undecodable messages received by the dispatcher."""
    samples_ingested: int = field(default=0, metadata=OPTIONAL)
    """Samples delivered to the task planners' counts so far."""
    plans_queued: int = field(default=0, metadata=OPTIONAL)
    """Plan requests accepted and waiting for a plan thread (bounded: beyond the limit a
    request is answered ``busy``)."""
    plans_queued_bytes: int = field(default=0, metadata=OPTIONAL)
    """Payload bytes of the waiting plan requests (bounded too)."""

    @property
    def alive_workers(self) -> tuple[WorkerStatus, ...]:
        return tuple(w for w in self.workers if w.alive)


# -- query API ----------------------------------------------------------------------------
@dataclass(frozen=True)
class PlanRequest(WireMessage):
    """Payload of a ``get`` on ``<p>/plan``: exactly one of ``problem_name`` (a shipped
    problem name only: the coordinator never reads a path a client names; ``folifarm client
    solve FILE`` builds the file locally and sends it as ``problem_bytes``) and
    ``problem_bytes`` (:meth:`Problem.to_bytes`: the bytes of a whole ``problem`` message,
    envelope included, see docs/protocol.md), the task planner's name and the loop options.
    ``seed``: in ``[0, 2**63 - 1]``. ``wall_limit``: optional budget of the whole solve in
    seconds (nil or absent on the wire = none). ``speculative``: optional, plan with
    speculative dispatch (idle workers also plan the next-best task sequences; beyond the
    paper): ``True``/``False``, or nil/absent = the coordinator's default (off unless it
    runs with ``--speculative``)."""

    KIND: ClassVar[str] = "plan_request"
    problem_name: str | None = None
    problem_bytes: bytes | None = field(default=None, repr=False,
                                        metadata=bounded(MAX_PROBLEM_BYTES))
    planner: str = "mtg-repmap"
    max_loops: int = 100
    time_limit: float = 2.0
    rho: float = 0.8
    seed: int = 0
    wall_limit: float | None = field(default=None, metadata=OPTIONAL)
    speculative: bool | None = field(default=None, metadata=OPTIONAL)

    def __post_init__(self) -> None:
        if self.speculative is not None and not isinstance(self.speculative, bool):
            raise MessageError("plan request: speculative must be true, false or nil")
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
        if not 0 <= self.seed <= SEED_MAX:
            raise MessageError(f"plan request: seed {self.seed} outside [0, 2**63 - 1]")


@dataclass(frozen=True)
class PlanReply(WireMessage):
    """Reply of ``<p>/plan``: the loop's summary (``PlanResult.summary()``) and its full
    JSON-ready result (``PlanResult.to_json_dict()``; typed again by
    ``PlanResult.from_json_dict``)."""

    KIND: ClassVar[str] = "plan_reply"
    summary: dict[str, Any]
    result: dict[str, Any] = field(repr=False)

    @property
    def success(self) -> bool:
        return bool(self.summary.get("success", False))
