"""The Zenoh farm as a :class:`~folifarm.coordinator.motion_backend.MotionBackend`: a thin
adapter around the :class:`~folifarm.coordinator.dispatch.book.JobBook` (where every rule
lives; read its module docstring first).

:class:`ZenohBackend` declares, on the coordinator's session (keys:
:mod:`folifarm.shared.keys`): the queryables ``<p>/jobs/next`` (job requests, held by the
book until a job or ``hold_seconds``), ``<p>/jobs/result`` (answered by a
:class:`ResultAck`) and ``<p>/problem/*`` (the :class:`ProblemStore`); the subscribers
``<p>/jobs/feedback`` and ``<p>/workers/heartbeat/*``; the liveliness subscriber
``<p>/alive/worker/*`` (with history); the publisher ``<p>/jobs/cancel``.

**Feedback ingest** (issue 14). A call given a ``classifier`` (the roadmap's
:class:`~folifarm.shared.components.ComponentModel`, served content-keyed beside the
problems) has its workers classify their samples and stream ``[K, n_tags]`` counts; the
adapter *coalesces* a job's counts not yet consumed into one array, so what waits between
the book and the consumer is at most one array per job, whatever the feedback rate. Raw
batches (no classifier, or a worker that could not fetch it) wait in the call's queue up
to ``max_pending_samples`` samples in all; beyond, the ingest thread waits for the
consumer. Feedback arrives in a bounded ring (``feedback_ring`` messages, the oldest
dropped when full) read by one ingest thread, so Zenoh never waits for Python: a saturated
coordinator loses *batches*, never *samples* — a lost batch is a ``seq`` gap, and the
accepted result completes its attempt (its counts, or its raw samples past the last
accepted batch), so the ledger stays exact and equals the accepted attempts' feedback.

**Liveness.** Heartbeats arrive in a bounded ring (``RingChannel``: a backlog drops the
oldest beats, never blocks Zenoh) drained by the housekeeping thread before every tick, so
a beat that arrived is always counted before a worker can be swept as hung; accepted
feedback counts as a beat too (:meth:`JobBook.feedback`). Workers publish heartbeats
``express`` at ``INTERACTIVE_HIGH`` priority, feedback at ``DATA_LOW``.

**One round trip per job.** A result may ask for the worker's next job (``wants_next``):
its query is answered twice, the :class:`ResultAck` at once, then held by the book like a
job request and answered by the :class:`JobOffer` (on ``jobs/result``). Workers ask on
``jobs/next`` only when such an offer brought no job.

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
from collections import OrderedDict
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from folifarm.coordinator.dispatch.book import JobBook
from folifarm.coordinator.dispatch.events import (
    CallEvent,
    Counts,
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
from folifarm.coordinator.motion_backend import CountsCallback, FeedbackCallback, JobOutcome
from folifarm.shared.components import ComponentModel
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
from folifarm.shared.replies import payload_of, reply_error, reply_more, reply_ok

log = logging.getLogger("folifarm.dispatch")

HOUSEKEEPING_PERIOD = 0.1
"""Seconds between two :meth:`JobBook.tick` calls."""
HEARTBEAT_RING = 8192
"""Heartbeats buffered between two housekeeping rounds at most (the oldest go first)."""
BYTES_CACHED = 8
"""Serialised problems / component models remembered per object (no re-serialising per
call: ``crossing`` costs 13 ms)."""


@dataclass(frozen=True)
class _CountsReady:
    """Queue marker: job ``index`` has coalesced counts waiting (see the module doc)."""

    index: int


@dataclass(frozen=True)
class _ViaResult:
    """A job request carried by a result (``wants_next``): the offer answers the result's
    query, on ``jobs/result``."""

    query: Any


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
        #: solved results are verified here, not on Zenoh's callback thread (2-4 ms each:
        #: it stalled every other message the thread carries; issue 25); one thread, as
        #: the verifier's worlds are used under its lock
        self._verify_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="verify")
        self._problems: dict[str, tuple[Problem, int]] = {}  # pinned problems, by key
        self.malformed = 0
        #: job requests received on ``jobs/next``, and carried by results (``wants_next``)
        self.job_requests = self.requests_with_results = 0
        self._lock = threading.Lock()
        self._space = threading.Condition(self._lock)  # raw samples consumed
        self._calls: dict[int, queue.Queue[CallEvent | _CountsReady]] = {}
        self._pending: dict[int, dict[int, tuple[MotionJob, Any]]] = {}  # coalesced counts
        self._raw_pending = 0  # raw samples queued for consumers
        self.peak_raw_pending = 0
        self._bytes: OrderedDict[int, tuple[object, bytes]] = OrderedDict()
        self._closed = threading.Event()
        self._delete = zenoh.SampleKind.DELETE
        self._heartbeats = session.declare_subscriber(
            self.keys.heartbeat_any, zenoh.handlers.RingChannel(HEARTBEAT_RING))
        self._feedback = session.declare_subscriber(
            self.keys.feedback, zenoh.handlers.RingChannel(self.options.feedback_ring))
        self._decls = [
            session.declare_queryable(self.keys.job_next, self._on_job_request),
            session.declare_queryable(self.keys.job_result, self._on_result),
            session.declare_queryable(self.keys.problem_any, self._on_problem),
            self._feedback,
            self._heartbeats,
            session.liveliness().declare_subscriber(self.keys.worker_alive_any,
                                                    self._on_liveliness, history=True),
        ]
        self._cancel_pub = session.declare_publisher(
            self.keys.cancel, congestion_control=zenoh.CongestionControl.BLOCK)
        self._house = threading.Thread(target=self._housekeeping, daemon=True,
                                       name="dispatch-housekeeping")
        self._house.start()
        self._ingest = threading.Thread(target=self._ingest_loop, daemon=True,
                                        name="dispatch-ingest")
        self._ingest.start()

    # -- MotionBackend --------------------------------------------------------------------
    accepts_counts = True
    """:meth:`solve_jobs` takes ``classifier``/``on_counts`` (counted feedback) and ``cancel``."""

    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob],
                   on_feedback: FeedbackCallback, *,
                   classifier: ComponentModel | None = None,
                   on_counts: CountsCallback | None = None,
                   cancel: threading.Event | None = None) -> list[JobOutcome]:
        """Plan ``jobs`` on the farm; outcomes in the order of ``jobs``. With a
        ``classifier`` and ``on_counts``, workers stream per-component tag counts and
        ``on_counts(job, counts [K, n_tags])`` gets them (raw batches still go to
        ``on_feedback``). ``cancel``: once set, the call's queued jobs are withdrawn and its
        running ones cancelled (speculative dispatch stops the losing sequences)."""
        if self._closed.is_set():
            raise FolifarmError("the farm backend is closed")
        if not jobs:
            return []
        key = self.register_problem(problem)
        ckey = None
        if classifier is not None and on_counts is not None:
            ckey = self._register(classifier)
        events: queue.Queue[CallEvent | _CountsReady] = queue.Queue()
        with self._lock:
            self.store.pin(key)
            if ckey is not None:
                self.store.pin(ckey)
            held = self._problems.get(key)
            self._problems[key] = (problem, 1 if held is None else held[1] + 1)
            call_id, effects = self.book.open_call(
                key, jobs, time.monotonic(), ckey,
                classifier.n_components if ckey is not None and classifier else 0)
            self._calls[call_id] = events
            self._pending[call_id] = {}
            effects = self._deliver(effects)
        self._carry_out(effects)
        outcomes: list[JobOutcome | None] = [None] * len(jobs)
        remaining = len(jobs)
        cancelled = False
        try:
            while remaining:
                if cancel is not None and not cancelled and cancel.is_set():
                    cancelled = True
                    self._step(lambda now: self.book.cancel_call(call_id, now))
                try:
                    ev = events.get(timeout=0.5 if cancel is None else 0.05)
                except queue.Empty:
                    if self._closed.is_set():
                        raise FolifarmError("the farm backend closed during a call") from None
                    continue
                if isinstance(ev, _CountsReady):
                    with self._lock:
                        job, counts = self._pending[call_id].pop(ev.index)
                    assert on_counts is not None
                    on_counts(job, counts)
                    continue
                if isinstance(ev, Feedback):
                    try:
                        on_feedback(ev.job, ev.samples, ev.tags)
                    finally:
                        self._consumed(len(ev.tags))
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
                del self._pending[call_id]
                self.store.unpin(key)
                if ckey is not None:
                    self.store.unpin(ckey)
                p, n = self._problems[key]
                if n == 1:
                    del self._problems[key]
                else:
                    self._problems[key] = (p, n - 1)
                left = 0  # raw samples of an interrupted call nobody will consume
                while True:
                    try:
                        ev = events.get_nowait()
                    except queue.Empty:
                        break
                    if isinstance(ev, Feedback):
                        left += len(ev.tags)
                self._raw_pending -= left
                self._space.notify_all()
            with contextlib.suppress(Exception):  # interrupted call: stop its workers
                self._carry_out(effects)
        return [o if o is not None else JobOutcome(j, None)
                for o, j in zip(outcomes, jobs, strict=True)]

    def _consumed(self, n: int) -> None:
        with self._lock:
            self._raw_pending -= n
            self._space.notify_all()

    def close(self) -> None:
        """Stop serving; answer held job requests; close the session if owned."""
        if self._closed.is_set():
            return
        self._closed.set()
        self._verify_pool.shutdown(wait=True, cancel_futures=True)
        self._house.join(timeout=2.0)
        self._ingest.join(timeout=2.0)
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
        """Workers (gone ones too), queue length, running jobs, counters (the heartbeats
        waiting in the ring counted first)."""
        self._drain_heartbeats()
        with self._lock:
            return replace(self.book.status(time.monotonic(), problems_in_flight),
                           malformed=self.malformed)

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
        """Serve ``problem`` on ``<p>/problem/<key>``; returns the key (a content hash).
        The bytes are made once per problem object (remembered for the last few)."""
        return self._register(problem)

    def _register(self, obj: Problem | ComponentModel) -> str:
        """Serve a problem or a component model (content-keyed) on ``<p>/problem/<key>``."""
        with self._lock:
            hit = self._bytes.get(id(obj))
            raw = hit[1] if hit is not None and hit[0] is obj else None
        if raw is None:
            raw = obj.to_bytes() if isinstance(obj, Problem) else obj.encode()  # unlocked
        with self._lock:
            self._bytes[id(obj)] = (obj, raw)
            self._bytes.move_to_end(id(obj))
            while len(self._bytes) > BYTES_CACHED:
                self._bytes.popitem(last=False)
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
        with self._lock:
            self.job_requests += 1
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
        if not msg.result.solved:
            self._take_result(query, msg)
            return
        try:  # answered from the pool thread (the query is kept until then)
            self._verify_pool.submit(self._take_result, query, msg)
        except RuntimeError:  # closing: the worker's result is not taken
            with contextlib.suppress(Exception):
                reply_ok(query, self.keys.job_result,
                         ResultAck(msg.job_id, msg.attempt, False).encode())

    def _take_result(self, query: Any, msg: JobResultMessage) -> None:
        """Verify a solved result (:class:`ResultVerifier`), hand the result to the book
        and answer the worker (the ack, then its next offer when it ``wants_next``)."""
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
        ack = ResultAck(msg.job_id, msg.attempt, taken).encode()
        if not msg.wants_next:
            reply_ok(query, self.keys.job_result, ack)
            return
        # the worker asks for its next job in the same query: the ack first, then the
        # query is held like a job request and answered by the offer (docs/protocol.md)
        with self._lock:
            self.requests_with_results += 1
        if not reply_more(query, self.keys.job_result, ack) or self._closed.is_set():
            reply_ok(query, self.keys.job_result, JobOffer(None).encode())
            return
        self._step(lambda now: self.book.job_request(_ViaResult(query), msg.worker_id, now))

    def _on_feedback(self, sample: Any) -> None:
        try:
            batch = FeedbackBatch.decode(payload_of(sample))
        except MessageError as exc:
            self._malformed("feedback", exc)
            return
        if batch.counts is None and batch.n_samples:
            with self._space:  # backpressure: wait until the consumers caught up
                while (self._raw_pending >= self.options.max_pending_samples
                       and not self._closed.is_set()):
                    self._space.wait(0.2)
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

    def _ingest_loop(self) -> None:
        """The feedback ring's one consumer (its own thread: Zenoh's receiving threads
        only push into the ring and never wait for Python, so keep-alives, heartbeats and
        results keep flowing whatever the feedback rate)."""
        while not self._closed.is_set():
            try:
                sample = self._feedback.try_recv()
            except Exception:  # undeclared on close
                return
            if sample is None:
                self._closed.wait(0.005)
                continue
            self._on_feedback(sample)

    def _housekeeping(self) -> None:
        while not self._closed.wait(HOUSEKEEPING_PERIOD):
            self._drain_heartbeats()  # every beat that arrived counts before the sweep
            self._step(self.book.tick)

    def _drain_heartbeats(self) -> None:
        for _ in range(HEARTBEAT_RING):
            try:
                sample = self._heartbeats.try_recv()
            except Exception:  # undeclared on close
                return
            if sample is None:
                return
            self._on_heartbeat(sample)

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
        """Under the lock: put deliveries into their call's queue (a job's counts coalesced
        while not consumed, raw samples counted against the bound); returns the rest."""
        rest: list[Effect] = []
        for e in effects:
            if isinstance(e, Deliver):
                q = self._calls.get(e.call_id)
                if q is None:
                    continue
                ev = e.event
                if isinstance(ev, Counts):
                    pend = self._pending[e.call_id]
                    if ev.index in pend:
                        acc = pend[ev.index][1]
                        acc += ev.counts
                        pend[ev.index] = (ev.job, acc)
                        continue
                    pend[ev.index] = (ev.job, ev.counts.astype(np.int64, copy=True))
                    q.put(_CountsReady(ev.index))
                    continue
                if isinstance(ev, Feedback):
                    self._raw_pending += len(ev.tags)
                    self.peak_raw_pending = max(self.peak_raw_pending, self._raw_pending)
                q.put(ev)
            else:
                rest.append(e)
        return rest

    def _carry_out(self, effects: list[Effect]) -> None:
        """Outside the lock: answer job requests, publish cancels."""
        for e in effects:
            if isinstance(e, SendOffer):
                if isinstance(e.token, _ViaResult):
                    reply_ok(e.token.query, self.keys.job_result, JobOffer(e.job).encode())
                else:
                    reply_ok(e.token, self.keys.job_next, JobOffer(e.job).encode())
            elif isinstance(e, SendCancel):
                self._cancel_pub.put(CancelMessage(e.job_ids).encode())
