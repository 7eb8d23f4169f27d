"""The Zenoh farm as a :class:`~folifarm.coordinator.motion_backend.MotionBackend`: a thin
adapter around the :class:`~folifarm.coordinator.dispatch.book.JobBook` (where every rule
lives; read its module docstring first).

:class:`ZenohBackend` declares, on the coordinator's session (keys:
:mod:`folifarm.shared.keys`): the queryables ``<p>/jobs/next`` (job requests, held by the
book until a job or ``hold_seconds``), ``<p>/jobs/result`` (answered by a
:class:`ResultAck`) and ``<p>/problem/*`` (the :class:`ProblemStore`); the subscribers
``<p>/jobs/feedback`` and ``<p>/workers/heartbeat/*``; the liveliness subscriber
``<p>/alive/worker/*`` (with history); the publisher ``<p>/jobs/cancel``.

Each callback decodes its message (a malformed query gets an error reply, a malformed
publication is counted and dropped), calls the book under the one lock and carries out the
returned effects: deliveries to a call's event queue under the lock (so a call sees its
events in the book's order), offers and cancels outside it. One housekeeping thread calls
:meth:`JobBook.tick` every 0.1 s. :meth:`solve_jobs` consumes its call's events in its own
thread: ``on_feedback`` runs there, in arrival order. Several calls may run at once.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import secrets
import threading
import time
from collections.abc import Sequence
from typing import Any

from folifarm.coordinator.dispatch.book import JobBook
from folifarm.coordinator.dispatch.events import (
    CallEvent,
    Deliver,
    Effect,
    Feedback,
    Finished,
    LedgerEntry,
    SendCancel,
    SendOffer,
    Withdrawn,
)
from folifarm.coordinator.dispatch.jobs import DispatchOptions
from folifarm.coordinator.dispatch.store import ProblemStore
from folifarm.coordinator.dispatch.verify import ResultVerifier, VerifyOptions
from folifarm.coordinator.motion_backend import FeedbackCallback, JobOutcome
from folifarm.shared.errors import FolifarmError, MessageError, clip
from folifarm.shared.keys import Keys, valid_chunk
from folifarm.shared.messages import (
    CancelMessage,
    ErrorCode,
    FarmStatus,
    FeedbackBatch,
    JobOffer,
    JobRequest,
    JobResultMessage,
    ProblemInFlight,
    ResultAck,
    WorkerHeartbeat,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.problem import Problem
from folifarm.shared.replies import payload_of, reply_error, reply_ok

log = logging.getLogger("folifarm.dispatch")

HOUSEKEEPING_PERIOD = 0.1
"""Seconds between two :meth:`JobBook.tick` calls."""


class ZenohBackend:
    """The farm's dispatcher. ``session``: an open Zenoh session (closed by :meth:`close`
    only when ``owns_session``)."""

    def __init__(self, session: Any, keys: Keys | None = None,
                 options: DispatchOptions | None = None, *, owns_session: bool = False,
                 verify: VerifyOptions | None = None) -> None:
        import zenoh

        self.session = session
        self.keys = keys or Keys()
        self.options = options or DispatchOptions()
        self.owns_session = owns_session
        self.coordinator_id = f"coord-{secrets.token_hex(4)}"
        self.book = JobBook(self.options, self.coordinator_id)
        self.store = ProblemStore(self.options.problems_kept)
        self.verifier = ResultVerifier(verify)
        self._problems: dict[str, tuple[Problem, int]] = {}  # pinned problems, by key
        self.malformed = 0
        self._lock = threading.Lock()
        self._calls: dict[int, queue.Queue[CallEvent]] = {}
        self._closed = threading.Event()
        self._delete = zenoh.SampleKind.DELETE
        self._decls = [
            session.declare_queryable(self.keys.job_next, self._on_job_request),
            session.declare_queryable(self.keys.job_result, self._on_result),
            session.declare_queryable(self.keys.problem_any, self._on_problem),
            session.declare_subscriber(self.keys.feedback, self._on_feedback),
            session.declare_subscriber(self.keys.heartbeat_any, self._on_heartbeat),
            session.liveliness().declare_subscriber(self.keys.worker_alive_any,
                                                    self._on_liveliness, history=True),
        ]
        self._cancel_pub = session.declare_publisher(
            self.keys.cancel, congestion_control=zenoh.CongestionControl.BLOCK)
        self._house = threading.Thread(target=self._housekeeping, daemon=True,
                                       name="dispatch-housekeeping")
        self._house.start()

    # -- MotionBackend --------------------------------------------------------------------
    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob],
                   on_feedback: FeedbackCallback) -> list[JobOutcome]:
        """Plan ``jobs`` on the farm; outcomes in the order of ``jobs``."""
        if self._closed.is_set():
            raise FolifarmError("the farm backend is closed")
        if not jobs:
            return []
        key = self.register_problem(problem)
        events: queue.Queue[CallEvent] = queue.Queue()
        with self._lock:
            self.store.pin(key)
            held = self._problems.get(key)
            self._problems[key] = (problem, 1 if held is None else held[1] + 1)
            call_id, effects = self.book.open_call(key, jobs, time.monotonic())
            self._calls[call_id] = events
            effects = self._deliver(effects)
        self._carry_out(effects)
        outcomes: list[JobOutcome | None] = [None] * len(jobs)
        remaining = len(jobs)
        try:
            while remaining:
                try:
                    ev = events.get(timeout=0.5)
                except queue.Empty:
                    if self._closed.is_set():
                        raise FolifarmError("the farm backend closed during a call") from None
                    continue
                if isinstance(ev, Feedback):
                    on_feedback(ev.job, ev.samples, ev.tags)
                    continue
                remaining -= 1
                if isinstance(ev, Finished):
                    outcomes[ev.index] = JobOutcome(ev.job, ev.result)
                elif isinstance(ev, Withdrawn):
                    outcomes[ev.index] = JobOutcome(ev.job, None)
        finally:
            with self._lock:
                effects = self.book.close_call(call_id)
                del self._calls[call_id]
                self.store.unpin(key)
                p, n = self._problems[key]
                if n == 1:
                    del self._problems[key]
                else:
                    self._problems[key] = (p, n - 1)
            with contextlib.suppress(Exception):  # interrupted call: stop its workers
                self._carry_out(effects)
        return [o if o is not None else JobOutcome(j, None)
                for o, j in zip(outcomes, jobs, strict=True)]

    def close(self) -> None:
        """Stop serving; answer held job requests; close the session if owned."""
        if self._closed.is_set():
            return
        self._closed.set()
        self._house.join(timeout=2.0)
        with self._lock:
            effects = self.book.close()
        self._carry_out(effects)
        for d in self._decls:
            with contextlib.suppress(Exception):
                d.undeclare()
        if self.owns_session:
            self.session.close()

    # -- introspection --------------------------------------------------------------------
    def status(self, problems_in_flight: Sequence[ProblemInFlight] = ()) -> FarmStatus:
        """Workers (gone ones too), queue length, running jobs, counters."""
        with self._lock:
            return self.book.status(time.monotonic(), problems_in_flight)

    def feedback_ledger(self) -> list[LedgerEntry]:
        with self._lock:
            return self.book.feedback_ledger()

    def owner_of(self, job_id: str) -> str | None:
        """The worker currently holding job ``job_id`` (the id the worker sees)."""
        with self._lock:
            return self.book.owner_of(job_id)

    def worker_pid(self, worker_id: str) -> int:
        with self._lock:
            w = self.book.registry.find(worker_id)
            return -1 if w is None or w.pid is None else w.pid

    @property
    def batches_dropped(self) -> int:
        return self.book.batches_dropped

    # -- problems -------------------------------------------------------------------------
    def register_problem(self, problem: Problem) -> str:
        """Serve ``problem`` on ``<p>/problem/<key>``; returns the key (a content hash)."""
        raw = problem.to_bytes()  # outside the lock
        with self._lock:
            return self.store.add(raw)

    def _on_problem(self, query: Any) -> None:
        ke = str(query.key_expr)
        key = ke.rsplit("/", 1)[-1]
        if payload_of(query):
            reply_error(query, ErrorCode.MALFORMED, "a problem query takes no payload")
            return
        if not valid_chunk(key):
            reply_error(query, ErrorCode.MALFORMED, f"problem key {clip(repr(key))} is "
                        "not a valid key chunk")
            return
        with self._lock:
            raw = self.store.get(key)
        if raw is None:
            reply_error(query, ErrorCode.UNKNOWN_PROBLEM, f"no problem {key!r} here")
        else:
            reply_ok(query, ke, raw)

    # -- zenoh callbacks ------------------------------------------------------------------
    def _malformed(self, what: str, exc: Exception, query: Any = None) -> None:
        with self._lock:
            self.malformed += 1
        if query is not None:
            reply_error(query, ErrorCode.MALFORMED, str(exc))
        else:
            log.warning("malformed %s dropped: %s", what, exc)

    def _on_job_request(self, query: Any) -> None:
        try:
            req = JobRequest.decode(payload_of(query))
            if not valid_chunk(req.worker_id):
                raise MessageError(f"worker id {clip(repr(req.worker_id))} is not a valid "
                                   "key chunk")
        except MessageError as exc:
            self._malformed("job request", exc, query)
            return
        if self._closed.is_set():
            reply_ok(query, self.keys.job_next, JobOffer(None).encode())
            return
        self._step(lambda now: self.book.job_request(query, req.worker_id, now))

    def _on_result(self, query: Any) -> None:
        try:
            msg = JobResultMessage.decode(payload_of(query))
        except MessageError as exc:
            self._malformed("result", exc, query)
            return
        verdict = None
        if msg.result.solved:  # checked outside the lock (milliseconds)
            with self._lock:
                found = self.book.job_of_result(msg)
                problem = None if found is None else self._problems.get(found[0])
            if found is not None and problem is not None:
                verdict = self.verifier.verify(found[0], problem[0], found[1], msg.result)
        if verdict is not None and not verdict.ok:
            reason = verdict.reason
            taken = self._step(lambda now: self.book.reject(msg, reason, now))
        else:
            taken = self._step(lambda now: self.book.result(msg, now))
        reply_ok(query, self.keys.job_result,
                 ResultAck(msg.job_id, msg.attempt, taken).encode())

    def _on_feedback(self, sample: Any) -> None:
        try:
            batch = FeedbackBatch.decode(payload_of(sample))
        except MessageError as exc:
            self._malformed("feedback", exc)
            return
        self._step(lambda now: self.book.feedback(batch, now))

    def _on_heartbeat(self, sample: Any) -> None:
        try:
            hb = WorkerHeartbeat.decode(payload_of(sample))
            if self.keys.worker_id_of(str(sample.key_expr)) != hb.worker_id:
                raise MessageError("heartbeat key and worker id differ")
        except MessageError as exc:
            self._malformed("heartbeat", exc)
            return
        self._step(lambda now: self.book.heartbeat(hb, now))

    def _on_liveliness(self, sample: Any) -> None:
        wid = self.keys.worker_id_of(str(sample.key_expr))
        if wid is not None:
            present = sample.kind != self._delete
            self._step(lambda now: self.book.token(wid, present, now))

    def _housekeeping(self) -> None:
        while not self._closed.wait(HOUSEKEEPING_PERIOD):
            self._step(self.book.tick)

    # -- effects --------------------------------------------------------------------------
    def _step(self, action: Any) -> Any:
        """Run ``action(now)`` on the book under the lock, then carry out its effects;
        returns its value when it returns ``(value, effects)``."""
        with self._lock:
            out = action(time.monotonic())
            value, effects = out if isinstance(out, tuple) else (None, out)
            effects = self._deliver(effects)
        self._carry_out(effects)
        return value

    def _deliver(self, effects: list[Effect]) -> list[Effect]:
        """Under the lock: put deliveries into their call's queue; returns the rest."""
        rest: list[Effect] = []
        for e in effects:
            if isinstance(e, Deliver):
                q = self._calls.get(e.call_id)
                if q is not None:
                    q.put(e.event)
            else:
                rest.append(e)
        return rest

    def _carry_out(self, effects: list[Effect]) -> None:
        """Outside the lock: answer job requests, publish cancels."""
        for e in effects:
            if isinstance(e, SendOffer):
                reply_ok(e.token, self.keys.job_next, JobOffer(e.job).encode())
            elif isinstance(e, SendCancel):
                self._cancel_pub.put(CancelMessage(e.job_ids).encode())
