"""The job book's data: its options and the records of calls and their jobs.

:class:`DispatchOptions` sets every limit and deadline of farm dispatch. A
:class:`CallRecord` is one call (a batch of jobs on one problem); a :class:`JobRecord` is the
mutable state of one of its jobs (phase, attempt, owner, feedback sequence, refusals). The
rules that change these records live in :mod:`folifarm.coordinator.dispatch.book`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from folifarm.coordinator.dispatch.events import JobPhase
from folifarm.shared.motion_job import MotionJob


@dataclass(frozen=True)
class DispatchOptions:
    """``hold_seconds``: how long an idle worker's job request is held when the queue is
    empty. ``heartbeat_timeout``: silence (s) after which a worker counts as hung.
    ``cancel_grace``: how long a cancelled job's result is awaited (s).
    ``could_not_run_retries``: requeues of a job whose worker could not run it.
    ``problems_kept``: problems served at most. ``rejected_retries``: requeues of a job
    whose solved result failed the coordinator's verification (each time to a worker
    whose result for it was not refused); after that it is delivered as ``COULD_NOT_RUN``.
    ``refused_wait``: how long (s) a requeued job waits when no worker whose result for it
    was not refused is alive, before it is delivered as ``COULD_NOT_RUN``.
    ``quarantine_after``: refused results (each carrying its offer's lease) after which a
    worker gets no more jobs, for ``quarantine_seconds`` s.
    ``forget_workers_after``: a gone worker silent this long (s) leaves the status.
    ``max_workers``: workers tracked at most (requests of more are refused).
    ``lease_grace``: how long (s) past its time limit an offered job may go unanswered
    before its lease runs out and it is requeued (whatever its holder's heartbeats say).
    ``no_worker_wait``: how long (s) jobs stay queued while no worker is alive before
    they are delivered as ``COULD_NOT_RUN`` (a solve on a farm whose workers all died
    ends with a clear status instead of waiting for ever).
    ``max_attempts``: attempts of one job in all, whatever requeued it (a lost worker,
    missed heartbeats, ``COULD_NOT_RUN``, a refused result); after that it is delivered as
    ``COULD_NOT_RUN`` (a dead letter)."""

    hold_seconds: float = 1.0
    heartbeat_timeout: float = 3.0
    cancel_grace: float = 5.0
    cancel_on_failure: bool = True
    problems_kept: int = 32
    could_not_run_retries: int = 2
    rejected_retries: int = 2
    refused_wait: float = 30.0
    quarantine_after: int = 3
    forget_workers_after: float = 60.0
    max_workers: int = 1024
    max_attempts: int = 8
    lease_grace: float = 30.0
    quarantine_seconds: float = 600.0
    no_worker_wait: float = 120.0
    max_pending_samples: int = 2_000_000
    """Raw feedback samples (not classified by their worker) waiting for the consumer at
    most; beyond, the ingest thread waits (and the feedback ring overflows: batches are
    lost, their samples come with the result). Counted feedback is coalesced instead."""
    feedback_ring: int = 512
    """Feedback messages buffered between Zenoh and the ingest thread (the oldest are
    dropped when it is full: memory ≤ this × the largest batch)."""

    def __post_init__(self) -> None:
        for name in ("hold_seconds", "heartbeat_timeout", "cancel_grace", "refused_wait",
                     "forget_workers_after", "lease_grace", "quarantine_seconds",
                     "no_worker_wait"):
            v = getattr(self, name)
            if not v > 0:
                raise ValueError(f"dispatch option {name} must be positive, got {v!r}")
        if min(self.max_pending_samples, self.max_workers, self.problems_kept,
               self.feedback_ring, self.max_attempts) < 1:
            raise ValueError("dispatch options max_pending_samples, max_workers, "
                             "problems_kept, feedback_ring and max_attempts must be at "
                             "least 1")


class JobRecord:
    """Mutable state of one job of a call (owned by the :class:`JobBook
    <folifarm.coordinator.dispatch.book.JobBook>`, which alone changes it).

    ``attempt`` counts from the caller's ``job.attempt``; ``owner`` is the worker running
    it; ``next_seq`` and ``delivered`` are the current attempt's next feedback sequence
    number and samples delivered; ``refused_by`` holds the workers whose result for it
    failed verification; ``stuck_since`` (s, monotonic) is when it began waiting with no
    eligible worker; ``cancel_deadline`` (s, monotonic) ends a cancelled job's grace."""

    __slots__ = ("uid", "job", "index", "call", "attempt", "phase", "owner", "next_seq",
                 "delivered", "cancelled", "cancel_deadline", "could_not_run",
                 "refused_by", "stuck_since", "delivered_counts", "lease",
                 "lease_deadline")

    def __init__(self, uid: str, job: MotionJob, index: int, call: CallRecord) -> None:
        self.uid, self.job, self.index, self.call = uid, job, index, call
        self.attempt = job.attempt
        self.phase = JobPhase.QUEUED
        self.owner: str | None = None
        self.next_seq = 0
        self.delivered = 0
        self.cancelled = False
        self.cancel_deadline = 0.0
        self.could_not_run = 0
        self.refused_by: set[str] = set()
        self.stuck_since: float | None = None
        #: counted jobs: the current attempt's delivered counts ``[K, n_tags]``
        self.delivered_counts: np.ndarray | None = None
        #: the current offer's lease token (its taker's messages must carry it) and when
        #: it runs out (s, monotonic: the job's time limit plus ``lease_grace``)
        self.lease = ""
        self.lease_deadline = 0.0

    def wire(self) -> MotionJob:
        """The job as sent to a worker: a requeued attempt gets a seed derived from the
        job's seed and the attempt, so that it does not redraw the abandoned attempt's
        samples (which were already delivered as feedback)."""
        seed = self.job.seed
        if self.attempt != self.job.attempt:
            seed = int(np.random.SeedSequence([self.job.seed, self.attempt])
                       .generate_state(1)[0])
        return replace(self.job, job_id=self.uid, attempt=self.attempt, seed=seed,
                       problem_key=self.call.problem_key, classifier=self.call.classifier,
                       lease=self.lease)

    def as_attempt(self) -> MotionJob:
        """The caller's job, carrying the current attempt."""
        return replace(self.job, attempt=self.attempt)


@dataclass
class CallRecord:
    """One call of the book: its id, the problem its jobs plan in, its jobs in order, and
    (counted feedback) the key and size ``n_components`` of its component model."""

    call_id: int
    problem_key: str
    jobs: list[JobRecord]
    classifier: str | None = None
    n_components: int = 0
