"""The Zenoh worker farm as a :class:`~folifarm.coordinator.motion_backend.MotionBackend`.

:class:`ZenohBackend` serves, on the coordinator's session (keys: :mod:`folifarm.shared.keys`):

* ``<p>/jobs/next`` — **pull dispatch**: an idle worker's ``get`` pops one job from the
  queue under the lock and records the worker as its owner; with an empty queue the query
  is held (at most ``hold_seconds``) and answered by the next enqueued job, or by an empty
  :class:`JobOffer`. A job therefore goes to exactly one worker. A worker asks only when it
  is idle, so a job it still owns when it asks again was lost (e.g. the offer never
  arrived) and is requeued.
* ``<p>/jobs/result`` — results, acknowledged with a :class:`ResultAck`. A result is
  accepted only from the job's current owner for the job's current attempt; anything else
  (a late result of a requeued attempt, a job cancelled and given up, an unknown job) is
  ignored (``accepted`` false), so counts never double.
* ``<p>/jobs/feedback`` — streamed :class:`FeedbackBatch` es, consumed as they arrive.
* ``<p>/problem/*`` — the problems of the jobs, fetched once per worker.
* liveliness ``<p>/alive/worker/*`` (with history) and ``<p>/workers/heartbeat/*``: a
  worker whose token disappears (DELETE), or whose heartbeats stop for
  ``heartbeat_timeout`` s (a hung process), has its job requeued with ``attempt + 1``
  (and a seed derived from the job's seed and the attempt), first in the queue.

**Feedback accounting** (exact). A batch is *accepted* iff it comes from the job's current
owner, for its current attempt, while that attempt runs, with the next sequence number
(``seq`` = number of batches accepted so far for that attempt). Accepted batches are
passed to ``on_feedback`` — in :meth:`solve_jobs`'s thread, in arrival order, with the job
carrying the batch's ``attempt`` — and recorded in :meth:`feedback_ledger`. When a result
is accepted, the samples of the attempt not yet accepted (batches lost or still in flight)
are delivered as one final batch taken from the result itself, and later batches of that
attempt are dropped: for the attempt whose result is accepted, the samples passed to
``on_feedback`` are exactly the result's ``samples``/``tags``, in order. A batch of an
*abandoned* attempt (its worker died or hung) is accepted only until the moment it was
abandoned (callbacks cannot be retracted; those samples were really checked); later ones
are dropped. Hence: the samples passed to ``on_feedback`` = the sum, over the ledger's
attempts, of their accepted batches — exactly, with no batch counted twice.

On the first accepted result of a :meth:`solve_jobs` call that is not ``SOLVED`` (with
``cancel_on_failure``), the call's queued jobs are withdrawn (outcome ``None``) and its
running jobs are cancelled (``<p>/jobs/cancel``); their ``CANCELLED`` results are awaited
at most ``cancel_grace`` s.

Several :meth:`solve_jobs` calls (several problems) may run at once, from different threads.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import queue
import secrets
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import Enum, StrEnum
from typing import Any

import numpy as np

from folifarm.coordinator.motion_backend import FeedbackCallback, JobOutcome
from folifarm.shared.errors import FolifarmError, MessageError
from folifarm.shared.keys import Keys, valid_chunk
from folifarm.shared.messages import (
    CancelMessage,
    ErrorCode,
    ErrorReply,
    FarmStatus,
    FeedbackBatch,
    JobOffer,
    JobRequest,
    JobResultMessage,
    ProblemInFlight,
    ResultAck,
    WorkerHeartbeat,
    WorkerStatus,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult
from folifarm.shared.problem import Problem

log = logging.getLogger("folifarm.dispatch")

LEDGER_SIZE = 100_000
"""Attempts kept in :meth:`ZenohBackend.feedback_ledger` (the oldest are forgotten)."""


class JobPhase(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"


class _Event(Enum):
    FEEDBACK = 1
    RESULT = 2
    WITHDRAWN = 3


@dataclass(frozen=True)
class DispatchOptions:
    """``hold_seconds``: how long an idle worker's job request is held when the queue is
    empty. ``heartbeat_timeout``: silence (s) after which a worker counts as hung.
    ``cancel_grace``: how long a cancelled job's result is awaited."""

    hold_seconds: float = 1.0
    heartbeat_timeout: float = 3.0
    cancel_grace: float = 5.0
    cancel_on_failure: bool = True
    problems_kept: int = 32


class _Call:
    """One :meth:`ZenohBackend.solve_jobs` invocation."""

    def __init__(self, problem_key: str) -> None:
        self.problem_key = problem_key
        self.events: queue.Queue[tuple[Any, ...]] = queue.Queue()


class _Job:
    """Mutable dispatch state of one job (guarded by the backend's lock)."""

    __slots__ = ("uid", "job", "index", "call", "attempt", "phase", "owner", "next_seq",
                 "delivered", "cancelled", "cancel_deadline")

    def __init__(self, uid: str, job: MotionJob, index: int, call: _Call) -> None:
        self.uid = uid
        self.job = job
        self.index = index
        self.call = call
        self.attempt = job.attempt
        self.phase = JobPhase.QUEUED
        self.owner: str | None = None
        self.next_seq = 0
        self.delivered = 0
        self.cancelled = False
        self.cancel_deadline = 0.0

    def wire(self) -> MotionJob:
        """The job as sent to a worker: a requeued attempt gets a seed derived from the
        job's seed and the attempt, so that it does not redraw the abandoned attempt's
        samples (which were already delivered as feedback)."""
        seed = self.job.seed
        if self.attempt != self.job.attempt:
            seed = int(np.random.SeedSequence([self.job.seed, self.attempt])
                       .generate_state(1)[0])
        return replace(self.job, job_id=self.uid, attempt=self.attempt, seed=seed,
                       problem_key=self.call.problem_key)


class _WorkerInfo:
    __slots__ = ("worker_id", "host", "pid", "alive", "jobs_done", "load", "last_heartbeat",
                 "owned")

    def __init__(self, worker_id: str) -> None:
        self.worker_id = worker_id
        self.host = ""
        self.pid = -1
        self.alive = True
        self.jobs_done = 0
        self.load = 0.0
        self.last_heartbeat: float | None = None
        self.owned: str | None = None


@dataclass(frozen=True)
class LedgerEntry:
    """Feedback accepted for one attempt of one job: batch sizes in order, and whether
    this attempt's result was the one accepted."""

    job_id: str
    attempt: int
    batch_sizes: tuple[int, ...]
    result_accepted: bool

    @property
    def n_samples(self) -> int:
        return int(sum(self.batch_sizes))


class ZenohBackend:
    """The farm's dispatcher (see the module docstring). ``session``: an open Zenoh session
    (closed by :meth:`close` only when ``owns_session``)."""

    def __init__(self, session: Any, keys: Keys | None = None,
                 options: DispatchOptions | None = None, *, owns_session: bool = False) -> None:
        self.session = session
        self.keys = keys or Keys()
        self.options = options or DispatchOptions()
        self.owns_session = owns_session
        self.coordinator_id = f"coord-{secrets.token_hex(4)}"
        self._lock = threading.RLock()
        self._counter = 0
        self._jobs: dict[str, _Job] = {}
        self._queue: deque[str] = deque()
        self._waiting: deque[tuple[Any, str, float]] = deque()
        self._workers: dict[str, _WorkerInfo] = {}
        self._problems: OrderedDict[str, bytes] = OrderedDict()
        self._problem_ids: OrderedDict[int, tuple[Problem, str]] = OrderedDict()
        self._pinned: dict[str, int] = {}
        self._ledger: OrderedDict[tuple[str, int], list[int]] = OrderedDict()
        self._accepted_attempts: set[tuple[str, int]] = set()
        self.jobs_accepted = 0
        self.results_ignored = 0
        self.batches_dropped = 0
        self.requeued = 0
        self.malformed = 0
        self._closed = threading.Event()
        import zenoh

        self._zenoh = zenoh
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
        """Plan ``jobs`` on the farm; outcomes in the order of ``jobs`` (see module doc)."""
        if self._closed.is_set():
            raise FolifarmError("the farm backend is closed")
        if not jobs:
            return []
        key = self.register_problem(problem)
        call = _Call(key)
        states: list[_Job] = []
        with self._lock:
            self._pinned[key] = self._pinned.get(key, 0) + 1
            for i, job in enumerate(jobs):
                self._counter += 1
                st = _Job(f"{self.coordinator_id}.{self._counter}", job, i, call)
                self._jobs[st.uid] = st
                states.append(st)
                self._queue.append(st.uid)
            offers = self._match_waiting()
        self._send_offers(offers)
        outcomes: list[JobOutcome | None] = [None] * len(jobs)
        remaining = {st.uid for st in states}
        try:
            while remaining:
                try:
                    ev = call.events.get(timeout=0.25)
                except queue.Empty:
                    self._expire_cancelled(states)
                    continue
                kind, st = ev[0], ev[1]
                if kind is _Event.FEEDBACK:
                    _, _, attempt, samples, tags = ev
                    on_feedback(replace(st.job, attempt=attempt), samples, tags)
                elif kind is _Event.RESULT:
                    result: MotionResult = ev[2]
                    outcomes[st.index] = JobOutcome(replace(st.job, attempt=ev[3]), result)
                    remaining.discard(st.uid)
                    if not result.solved and self.options.cancel_on_failure:
                        self._cancel_others(states)
                elif kind is _Event.WITHDRAWN:
                    outcomes[st.index] = JobOutcome(st.job, None)
                    remaining.discard(st.uid)
        finally:
            self._finish_call(states, key)
        return [o if o is not None else JobOutcome(j, None)
                for o, j in zip(outcomes, jobs, strict=True)]

    def close(self) -> None:
        """Stop serving; answer held job requests; close the session if owned."""
        if self._closed.is_set():
            return
        self._closed.set()
        self._house.join(timeout=2.0)
        with self._lock:
            waiting = list(self._waiting)
            self._waiting.clear()
        for q, _, _ in waiting:
            self._reply(q, self.keys.job_next, JobOffer(None).encode())
        for d in self._decls:
            with contextlib.suppress(Exception):
                d.undeclare()
        if self.owns_session:
            self.session.close()

    # -- introspection --------------------------------------------------------------------
    def status(self, problems_in_flight: Sequence[ProblemInFlight] = ()) -> FarmStatus:
        """Workers (gone ones too), queue length, running jobs, counters."""
        now = time.monotonic()
        with self._lock:
            workers = tuple(
                WorkerStatus(w.worker_id, w.host, w.pid, w.alive, w.jobs_done, w.load,
                             w.owned or "",
                             -1.0 if w.last_heartbeat is None else now - w.last_heartbeat)
                for w in sorted(self._workers.values(), key=lambda w: w.worker_id))
            running = sum(1 for j in self._jobs.values() if j.phase is JobPhase.RUNNING)
            return FarmStatus(self.coordinator_id, workers, len(self._queue), running,
                              tuple(problems_in_flight), self.jobs_accepted,
                              self.results_ignored, self.requeued)

    def feedback_ledger(self) -> list[LedgerEntry]:
        """Every attempt that had feedback or a result accepted (see module doc)."""
        with self._lock:
            keys = set(self._ledger) | self._accepted_attempts
            return [LedgerEntry(j, a, tuple(self._ledger.get((j, a), ())),
                                (j, a) in self._accepted_attempts) for j, a in sorted(keys)]

    def owner_of(self, job_id: str) -> str | None:
        """The worker currently holding job ``job_id`` (the id the worker sees)."""
        with self._lock:
            st = self._jobs.get(job_id)
            return None if st is None else st.owner

    def worker_pid(self, worker_id: str) -> int:
        with self._lock:
            w = self._workers.get(worker_id)
            return -1 if w is None else w.pid

    # -- problems -------------------------------------------------------------------------
    def register_problem(self, problem: Problem) -> str:
        """Serve ``problem`` on ``<p>/problem/<key>``; returns the key (a content hash)."""
        with self._lock:
            hit = self._problem_ids.get(id(problem))
            if hit is not None and hit[0] is problem:
                self._problem_ids.move_to_end(id(problem))
                self._problems.move_to_end(hit[1])
                return hit[1]
        raw = problem.to_bytes()
        key = hashlib.sha256(raw).hexdigest()[:20]
        assert valid_chunk(key)
        with self._lock:
            self._problems[key] = raw
            self._problems.move_to_end(key)
            self._problem_ids[id(problem)] = (problem, key)
            while len(self._problem_ids) > self.options.problems_kept:
                self._problem_ids.popitem(last=False)
            for k in list(self._problems):
                if len(self._problems) <= self.options.problems_kept:
                    break
                if self._pinned.get(k, 0) == 0 and k != key:
                    del self._problems[k]
        return key

    def _on_problem(self, query: Any) -> None:
        ke = str(query.key_expr)
        key = ke.rsplit("/", 1)[-1]
        with self._lock:
            raw = self._problems.get(key)
        if raw is None:
            self._reply_err(query, ErrorCode.UNKNOWN_PROBLEM, f"no problem {key!r} here")
            return
        self._reply(query, ke, raw)

    # -- zenoh callbacks ------------------------------------------------------------------
    def _payload(self, obj: Any) -> bytes:
        p = obj.payload
        return b"" if p is None else p.to_bytes()

    def _reply(self, query: Any, key: str, payload: bytes) -> None:
        try:
            query.reply(key, payload)
        except Exception as exc:  # the querier may have gone
            log.debug("reply on %s failed: %s", key, exc)
        finally:
            with contextlib.suppress(Exception):
                query.drop()

    def _reply_err(self, query: Any, code: ErrorCode, message: str) -> None:
        with self._lock:
            self.malformed += code is ErrorCode.MALFORMED
        try:
            query.reply_err(ErrorReply(code, message).encode())
        except Exception as exc:
            log.debug("error reply failed: %s", exc)
        finally:
            with contextlib.suppress(Exception):
                query.drop()

    def _on_job_request(self, query: Any) -> None:
        try:
            req = JobRequest.decode(self._payload(query))
            if not valid_chunk(req.worker_id):
                raise MessageError(f"worker id {req.worker_id!r} is not a valid key chunk")
        except MessageError as exc:
            self._reply_err(query, ErrorCode.MALFORMED, str(exc))
            return
        if self._closed.is_set():
            self._reply(query, self.keys.job_next, JobOffer(None).encode())
            return
        with self._lock:
            w = self._worker(req.worker_id)
            self._mark_alive(w, "job request")
            if w.owned is not None:  # it is idle, so the job it holds was lost
                self._requeue_owned(w, "asked for a job while holding one")
            self._waiting.append((query, req.worker_id, time.monotonic()))
            offers = self._match_waiting()
        self._send_offers(offers)

    def _on_result(self, query: Any) -> None:
        try:
            msg = JobResultMessage.decode(self._payload(query))
        except MessageError as exc:
            self._reply_err(query, ErrorCode.MALFORMED, str(exc))
            return
        with self._lock:
            st = self._jobs.get(msg.job_id)
            accepted = (st is not None and st.phase is JobPhase.RUNNING
                        and st.attempt == msg.attempt and st.owner == msg.worker_id
                        and msg.result.samples.shape[1:] == st.job.start.shape)
            if accepted:
                assert st is not None
                self._accept_result(st, msg.result)
            else:
                self.results_ignored += 1
                log.info("result of %s attempt %d from %s ignored", msg.job_id, msg.attempt,
                         msg.worker_id)
        self._reply(query, self.keys.job_result,
                    ResultAck(msg.job_id, msg.attempt, accepted).encode())

    def _accept_result(self, st: _Job, result: MotionResult) -> None:
        """Under the lock: deliver the attempt's missing samples, then the result."""
        n = result.n_samples
        if st.delivered < n:
            self._deliver(st, result.samples[st.delivered:], result.tags[st.delivered:])
        elif st.delivered > n:  # cannot happen with a conforming worker
            log.error("job %s: %d samples streamed but the result holds %d", st.uid,
                      st.delivered, n)
        st.phase = JobPhase.DONE
        self._release(st)
        self.jobs_accepted += 1
        self._accepted_attempts.add((st.uid, st.attempt))
        st.call.events.put((_Event.RESULT, st, result, st.attempt))

    def _deliver(self, st: _Job, samples: np.ndarray, tags: np.ndarray) -> None:
        st.next_seq += 1
        st.delivered += len(tags)
        key = (st.uid, st.attempt)
        if key not in self._ledger:
            self._ledger[key] = []
            while len(self._ledger) > LEDGER_SIZE:  # bounded memory: oldest attempts go
                old, _ = self._ledger.popitem(last=False)
                self._accepted_attempts.discard(old)
        self._ledger[key].append(int(len(tags)))
        st.call.events.put((_Event.FEEDBACK, st, st.attempt, samples, tags))

    def _on_feedback(self, sample: Any) -> None:
        try:
            batch = FeedbackBatch.decode(self._payload(sample))
        except MessageError as exc:
            with self._lock:
                self.malformed += 1
            log.warning("malformed feedback dropped: %s", exc)
            return
        with self._lock:
            st = self._jobs.get(batch.job_id)
            if (st is None or st.phase is not JobPhase.RUNNING or batch.attempt != st.attempt
                    or batch.worker_id != st.owner or batch.seq != st.next_seq
                    or (batch.n_samples and batch.samples.shape[1:] != st.job.start.shape)):
                self.batches_dropped += 1
                return
            self._deliver(st, batch.samples, batch.tags)

    def _on_heartbeat(self, sample: Any) -> None:
        try:
            hb = WorkerHeartbeat.decode(self._payload(sample))
            if self.keys.worker_id_of(str(sample.key_expr)) != hb.worker_id:
                raise MessageError("heartbeat key and worker id differ")
        except MessageError as exc:
            with self._lock:
                self.malformed += 1
            log.warning("malformed heartbeat dropped: %s", exc)
            return
        with self._lock:
            w = self._worker(hb.worker_id)
            w.host, w.pid, w.load, w.jobs_done = hb.host, hb.pid, hb.load, hb.jobs_done
            w.last_heartbeat = time.monotonic()
            self._mark_alive(w, "heartbeat")

    def _on_liveliness(self, sample: Any) -> None:
        wid = self.keys.worker_id_of(str(sample.key_expr))
        if wid is None:
            return
        with self._lock:
            w = self._worker(wid)
            if sample.kind == self._zenoh.SampleKind.DELETE:
                w.alive = False
                self._requeue_owned(w, "liveliness token gone")
            elif not self._heartbeats_missed(w, time.monotonic()):
                # a token alone does not revive a worker counted as hung (a resumed
                # worker's session re-declares it on reconnection, before its first
                # heartbeat): its heartbeats decide
                self._mark_alive(w, "liveliness token")
            offers = self._match_waiting()
        self._send_offers(offers)

    # -- internals (call with the lock held unless noted) ---------------------------------
    def _worker(self, wid: str) -> _WorkerInfo:
        w = self._workers.get(wid)
        if w is None:
            w = self._workers[wid] = _WorkerInfo(wid)
        return w

    def _heartbeats_missed(self, w: _WorkerInfo, now: float) -> bool:
        """Whether the worker has sent heartbeats and none for ``heartbeat_timeout`` s."""
        return (w.last_heartbeat is not None
                and now - w.last_heartbeat > self.options.heartbeat_timeout)

    def _mark_alive(self, w: _WorkerInfo, why: str) -> None:
        """Count ``w`` as alive on evidence ``why`` (logged when it was counted gone)."""
        if not w.alive:
            log.info("worker %s is back (%s)", w.worker_id, why)
        w.alive = True

    def _release(self, st: _Job) -> None:
        if st.owner is not None:
            w = self._workers.get(st.owner)
            if w is not None and w.owned == st.uid:
                w.owned = None
        st.owner = None

    def _requeue_owned(self, w: _WorkerInfo, why: str) -> None:
        uid = w.owned
        w.owned = None
        st = self._jobs.get(uid) if uid else None
        if st is None or st.phase is not JobPhase.RUNNING or st.owner != w.worker_id:
            return
        st.owner = None
        if st.cancelled:  # nobody wants it any more
            st.phase = JobPhase.DONE
            st.call.events.put((_Event.WITHDRAWN, st))
            return
        log.warning("job %s attempt %d requeued (%s: %s)", st.uid, st.attempt, w.worker_id,
                    why)
        st.attempt += 1
        st.phase = JobPhase.QUEUED
        st.next_seq = 0
        st.delivered = 0
        self.requeued += 1
        self._queue.appendleft(st.uid)

    def _match_waiting(self) -> list[tuple[Any, bytes]]:
        """Pair held job requests with queued jobs; returns the replies to send."""
        offers: list[tuple[Any, bytes]] = []
        while self._queue and self._waiting:
            q, wid, _ = self._waiting.popleft()
            w = self._workers.get(wid)
            if w is None or not w.alive or w.owned is not None:
                offers.append((q, JobOffer(None).encode()))
                continue
            uid = self._queue.popleft()
            st = self._jobs[uid]
            st.phase = JobPhase.RUNNING
            st.owner = wid
            w.owned = uid
            offers.append((q, JobOffer(st.wire()).encode()))
        return offers

    def _send_offers(self, offers: list[tuple[Any, bytes]]) -> None:
        """Outside the lock."""
        for q, payload in offers:
            self._reply(q, self.keys.job_next, payload)

    def _cancel_others(self, states: list[_Job]) -> None:
        """Outside the lock (solve_jobs thread): withdraw queued, cancel running jobs."""
        to_cancel: list[str] = []
        deadline = time.monotonic() + self.options.cancel_grace
        with self._lock:
            for st in states:
                if st.phase is JobPhase.DONE or st.cancelled:
                    continue
                st.cancelled = True
                if st.phase is JobPhase.QUEUED:
                    with contextlib.suppress(ValueError):
                        self._queue.remove(st.uid)
                    st.phase = JobPhase.DONE
                    st.call.events.put((_Event.WITHDRAWN, st))
                else:
                    st.cancel_deadline = deadline
                    to_cancel.append(st.uid)
        if to_cancel:
            self._cancel_pub.put(CancelMessage(tuple(to_cancel)).encode())

    def _expire_cancelled(self, states: list[_Job]) -> None:
        now = time.monotonic()
        with self._lock:
            for st in states:
                if st.cancelled and st.phase is JobPhase.RUNNING and now > st.cancel_deadline:
                    self._release(st)
                    st.phase = JobPhase.DONE
                    st.call.events.put((_Event.WITHDRAWN, st))

    def _finish_call(self, states: list[_Job], key: str) -> None:
        leftover: list[str] = []
        with self._lock:
            for st in states:
                if st.phase is JobPhase.QUEUED:
                    with contextlib.suppress(ValueError):
                        self._queue.remove(st.uid)
                elif st.phase is JobPhase.RUNNING:
                    leftover.append(st.uid)
                    self._release(st)
                st.phase = JobPhase.DONE
                self._jobs.pop(st.uid, None)
            self._pinned[key] -= 1
            if self._pinned[key] == 0:
                del self._pinned[key]
        if leftover:  # interrupted call: stop the workers still on it
            with contextlib.suppress(Exception):
                self._cancel_pub.put(CancelMessage(tuple(leftover)).encode())

    def _housekeeping(self) -> None:
        """Expire held job requests; declare silent workers hung and requeue their jobs."""
        while not self._closed.wait(0.1):
            now = time.monotonic()
            idle: list[tuple[Any, bytes]] = []
            with self._lock:
                while self._waiting and now - self._waiting[0][2] >= self.options.hold_seconds:
                    q, _, _ = self._waiting.popleft()
                    idle.append((q, JobOffer(None).encode()))
                for w in self._workers.values():
                    if w.alive and self._heartbeats_missed(w, now):
                        log.warning("worker %s missed its heartbeats: counted as gone",
                                    w.worker_id)
                        w.alive = False
                        self._requeue_owned(w, "missed heartbeats")
                idle.extend(self._match_waiting())
            self._send_offers(idle)
