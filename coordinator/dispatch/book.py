"""The job book: every rule of farm dispatch, as plain state and return values.

:class:`JobBook` owns the jobs, the queue, attempts, owners, feedback sequence numbers, the
feedback ledger and every deadline (held job requests, hung workers, cancelled jobs). It
has no Zenoh, no threads and no clock of its own: each method takes the time ``now`` (s,
monotonic) and returns the :mod:`effects <folifarm.coordinator.dispatch.events>` its
adapter must carry out. The adapter calls it under one lock. Its options and the records
of calls and jobs it keeps are in :mod:`folifarm.coordinator.dispatch.jobs`.

**Pull dispatch.** An idle worker's job request is held (``token``) until a job is queued or
``hold_seconds`` pass (then answered with no job). A queued job goes to exactly one
worker, which becomes its owner. A worker asks only when idle, so a job it still owns when
it asks again was lost and is requeued.

**Requeue.** A worker whose token vanishes, or whose heartbeats stop for
``heartbeat_timeout`` s, loses its job: the job is queued again first, with ``attempt + 1``
and a seed derived from the job's seed and the attempt. A result with status
``COULD_NOT_RUN`` (the worker could not run the job: infrastructure, not planning) requeues
the job the same way, up to ``could_not_run_retries`` times; after that it is delivered.

**Results.** A result is accepted only from the job's current owner, for its current
attempt, while it runs; anything else (a late result of a requeued attempt, a job given
up, an unknown job) is ignored, so counts never double. The first accepted result of a
call that is not ``SOLVED`` (with ``cancel_on_failure``) withdraws the call's queued jobs
and cancels its running ones; a cancelled job's result is awaited ``cancel_grace`` s, then
the job is withdrawn (by :meth:`tick`, whatever the call's other jobs stream meanwhile).

**Feedback accounting** (exact). A batch is accepted iff it comes from the job's current
owner, for its current attempt, while that attempt runs, with the next sequence number.
When a result is accepted, the samples of the attempt not yet delivered are delivered as
one final batch taken from the result, so for the accepted attempt the delivered samples
are exactly the result's. A batch of an abandoned attempt is accepted only until it was
abandoned. Hence the delivered samples = the sum over the ledger of its batches.

**Counted feedback** (a call opened with a ``classifier``: its workers classify their
samples into the roadmap's components and stream ``[K, n_tags]`` counts). A counted batch
is accepted from the current owner of the running attempt when its ``seq`` is not below
the next expected one; a jump counts the missing batches in ``seq_gaps`` (they were lost
or overtaken) and a late one is dropped. The accepted result carries the attempt's total
counts, so the final delivery is ``total − delivered`` per component and tag: the
attempt's delivered counts equal its result's whatever was lost on the way. A raw batch
ahead of the expected ``seq`` is dropped (its samples' positions are unknown) and counted
in ``seq_gaps``; the result's samples past the last accepted batch are delivered with
the result, as before. Neither is fatal to the attempt's accounting. A batch that arrives
after its attempt's result was accepted (Zenoh hands queries to the coordinator on
another path than publications, so a result can overtake its attempt's last batches) is
counted in ``batches_late``, not ``batches_dropped``: its samples came with the result.

A batch accepted from a worker counts as a sign of life as good as a heartbeat (a worker
streaming samples is planning), so a flood of feedback that delays heartbeats does not
get its sender declared hung.
"""

from __future__ import annotations

import logging
import secrets
from collections import OrderedDict, deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from folifarm.coordinator.dispatch.events import (
    Counts,
    Deliver,
    Effect,
    Feedback,
    Finished,
    JobPhase,
    LedgerEntry,
    SendCancel,
    SendOffer,
    Withdrawn,
)
from folifarm.coordinator.dispatch.jobs import CallRecord, DispatchOptions, JobRecord
from folifarm.coordinator.dispatch.registry import WorkerInfo, WorkerRegistry
from folifarm.shared.messages import (
    FarmStatus,
    FeedbackBatch,
    JobResultMessage,
    ProblemInFlight,
    WorkerHeartbeat,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus

log = logging.getLogger("folifarm.dispatch")

LEDGER_SIZE = 100_000
"""Attempts kept in :meth:`JobBook.feedback_ledger` (the oldest are forgotten)."""


class JobBook:
    """See the module docstring. ``coordinator_id`` prefixes the job ids workers see."""

    def __init__(self, options: DispatchOptions, coordinator_id: str = "coord", *,
                 new_lease: Callable[[], str] | None = None) -> None:
        self.options = options
        #: a fresh lease token per offer (unguessable by default; tests may inject)
        self._new_lease = new_lease or (lambda: secrets.token_hex(16))
        self.coordinator_id = coordinator_id
        self.registry = WorkerRegistry(options.heartbeat_timeout, options.max_workers)
        self._counter = 0
        self._calls: dict[int, CallRecord] = {}
        self._jobs: dict[str, JobRecord] = {}
        self._queue: deque[str] = deque()
        self._waiting: deque[tuple[Any, str, float]] = deque()
        self._ledger: OrderedDict[tuple[str, int], list[int]] = OrderedDict()
        self._accepted_attempts: set[tuple[str, int]] = set()
        self.jobs_accepted = 0
        self.results_ignored = 0
        self.batches_dropped = 0
        self.requeued = 0
        #: jobs delivered as ``COULD_NOT_RUN`` after ``max_attempts`` attempts
        self.dead_letters = 0
        #: offers whose lease ran out before their result (requeued)
        self.leases_expired = 0
        #: since when jobs are queued with no worker alive (``None``: a worker is, or
        #: nothing is queued)
        self._no_worker_since: float | None = None
        self.results_rejected = 0
        self.seq_gaps = 0
        self.batches_late = 0
        self.samples_from_results = 0
        self.samples_delivered = 0

    # -- calls ----------------------------------------------------------------------------
    def open_call(self, problem_key: str, jobs: Sequence[MotionJob], now: float,
                  classifier: str | None = None, n_components: int = 0
                  ) -> tuple[int, list[Effect]]:
        """Queue ``jobs`` (one call); returns the call's id and the offers now possible.
        ``classifier``: key of the component model (``n_components`` of them) the workers
        classify their samples with (counted feedback), ``None`` for raw samples."""
        self._counter += 1
        call = CallRecord(self._counter, problem_key, [], classifier,
                          n_components if classifier is not None else 0)
        for i, job in enumerate(jobs):
            self._counter += 1
            st = JobRecord(f"{self.coordinator_id}.{self._counter}", job, i, call)
            call.jobs.append(st)
            self._jobs[st.uid] = st
            self._queue.append(st.uid)
        self._calls[call.call_id] = call
        return call.call_id, self._match(now)

    def close_call(self, call_id: int) -> list[Effect]:
        """Forget a call's jobs; a job still running is cancelled on its worker."""
        call = self._calls.pop(call_id)
        leftover: list[str] = []
        for st in call.jobs:
            if st.phase is JobPhase.QUEUED:
                self._queue.remove(st.uid)
            elif st.phase is JobPhase.RUNNING:
                leftover.append(st.uid)
                self._release(st)
            st.phase = JobPhase.DONE
            self._jobs.pop(st.uid, None)
        return [SendCancel(tuple(leftover))] if leftover else []

    def cancel_call(self, call_id: int, now: float) -> list[Effect]:
        """Give up a call's jobs: queued ones withdrawn, running ones cancelled (their
        results awaited ``cancel_grace`` s, as after a failure)."""
        call = self._calls.get(call_id)
        return [] if call is None else self._cancel_call(call, now)

    # -- worker messages ------------------------------------------------------------------
    def job_request(self, token: Any, worker_id: str, now: float) -> list[Effect]:
        """An idle worker asks for a job (``token``: its query, answered by an offer).
        A worker that never heartbeats is answered with no job once its heartbeats count
        as missed; with the registry full, an unknown worker too."""
        w = self.registry.get(worker_id, now)
        if w is None or self.registry.heartbeats_missed(w, now):
            return [SendOffer(token, None)]
        self.registry.mark_alive(w, "job request")
        out: list[Effect] = []
        if w.owned is not None:  # it is idle, so the job it holds was lost
            out += self._requeue_owned(w, "asked for a job while holding one", now)
        self._waiting.append((token, worker_id, now))
        return out + self._match(now)

    def _acceptable(self, msg: JobResultMessage) -> JobRecord | None:
        st = self._jobs.get(msg.job_id)
        if (st is None or st.phase is not JobPhase.RUNNING or st.attempt != msg.attempt
                or st.owner != msg.worker_id or msg.lease != st.lease
                or msg.result.samples.shape[1:] != st.job.start.shape
                or (msg.counts is not None
                    and msg.counts.shape[0] != st.call.n_components)):
            return None
        return st

    def job_of_result(self, msg: JobResultMessage) -> tuple[str, MotionJob] | None:
        """(problem key, the job as sent to its worker) of a result the book would take
        now; ``None`` for one it would ignore (the adapter verifies the former)."""
        st = self._acceptable(msg)
        return None if st is None else (st.call.problem_key, st.wire())

    def result(self, msg: JobResultMessage, now: float) -> tuple[bool, list[Effect]]:
        """A worker's result; returns whether it was taken, and the effects."""
        st = self._acceptable(msg)
        if st is None:
            self.results_ignored += 1
            log.info("result of %s attempt %d from %s ignored", msg.job_id, msg.attempt,
                     msg.worker_id)
            return False, []
        out = self._deliver_missing(st, msg)
        if (msg.result.status is MotionStatus.COULD_NOT_RUN and not st.cancelled
                and st.could_not_run < self.options.could_not_run_retries):
            st.could_not_run += 1
            w = self.registry.find(msg.worker_id)
            assert w is not None
            return True, out + self._requeue_owned(w, msg.result.message, now) + self._match(now)
        st.phase = JobPhase.DONE
        self._release(st)
        self.jobs_accepted += 1
        self._accepted_attempts.add((st.uid, st.attempt))
        out.append(Deliver(st.call.call_id, Finished(st.index, st.as_attempt(), msg.result)))
        if not msg.result.solved and self.options.cancel_on_failure:
            out += self._cancel_call(st.call, now)
        return True, out

    def reject(self, msg: JobResultMessage, reason: str, now: float
               ) -> tuple[bool, list[Effect]]:
        """A solved result that failed the coordinator's verification (``reason``): its
        worker is flagged (quarantined after ``quarantine_after`` refusals), the job is
        requeued to another worker, or after ``rejected_retries`` refusals delivered as
        ``COULD_NOT_RUN`` (never a path). Its samples are not delivered. Always returns
        ``False`` (the result is not taken), and the effects."""
        st = self._acceptable(msg)
        if st is None:
            self.results_ignored += 1
            return False, []
        self.results_rejected += 1
        w = self.registry.find(msg.worker_id)
        assert w is not None  # the owner is registered
        w.results_rejected += 1
        w.last_refusal = reason[:120]
        if w.results_rejected >= self.options.quarantine_after and not w.quarantined:
            w.quarantined = True
            w.quarantined_at = now
            log.warning("worker %s quarantined after %d refused results", w.worker_id,
                        w.results_rejected)
        log.warning("result of %s attempt %d from %s refused: %s", st.uid, st.attempt,
                    w.worker_id, reason)
        st.refused_by.add(w.worker_id)
        if len(st.refused_by) <= self.options.rejected_retries and not st.cancelled:
            return False, (self._requeue_owned(w, f"result refused: {reason}", now)
                           + self._match(now))
        self._release(st)
        return False, self._fail_refused(st, reason, msg.result.iterations,
                                         msg.result.planning_seconds, now)

    def _eligible(self, st: JobRecord) -> bool:
        """Whether an alive, unquarantined worker whose result for ``st`` was not refused
        exists (else a requeued job would wait forever)."""
        return any(w.alive and not w.quarantined and w.worker_id not in st.refused_by
                   for w in self.registry.workers())

    def _fail_refused(self, st: JobRecord, reason: str, iterations: int, seconds: float,
                      now: float) -> list[Effect]:
        """Deliver a job whose results were refused as ``COULD_NOT_RUN`` (never a path)."""
        return self._fail(st, f"result refused by the coordinator: {reason}", iterations,
                          seconds, now)

    def _fail(self, st: JobRecord, message: str, iterations: int, seconds: float,
              now: float) -> list[Effect]:
        """Deliver ``st`` as ``COULD_NOT_RUN`` with ``message`` (never a path)."""
        st.phase = JobPhase.DONE
        st.owner = None
        dof = len(st.job.start)
        failed = MotionResult(MotionStatus.COULD_NOT_RUN, np.zeros((0, dof)), 0.0,
                              iterations, seconds, np.zeros((0, dof)), np.zeros(0, np.uint8),
                              message[:200])
        out: list[Effect] = [Deliver(st.call.call_id,
                                     Finished(st.index, st.as_attempt(), failed))]
        if self.options.cancel_on_failure:
            out += self._cancel_call(st.call, now)
        return out

    def feedback(self, batch: FeedbackBatch, now: float) -> list[Effect]:
        """A feedback batch (see the module doc: raw and counted batches)."""
        st = self._jobs.get(batch.job_id)
        if (st is None or st.phase is not JobPhase.RUNNING or batch.attempt != st.attempt
                or batch.worker_id != st.owner or batch.lease != st.lease):
            if (batch.job_id, batch.attempt) in self._accepted_attempts:
                self.batches_late += 1  # overtaken by its result, which delivered it
            else:
                self.batches_dropped += 1
            return []
        if batch.counts is not None:
            if batch.counts.shape[0] != st.call.n_components or batch.seq < st.next_seq:
                self.batches_dropped += 1
                return []
            self.seq_gaps += batch.seq - st.next_seq
            st.next_seq = batch.seq
            self.registry.activity(batch.worker_id, now)
            return [self._deliver_counts(st, batch.counts)]
        if batch.n_samples and batch.samples.shape[1:] != st.job.start.shape:
            self.batches_dropped += 1
            return []
        if batch.seq != st.next_seq:
            if batch.seq > st.next_seq:  # ahead of the expected one: a gap (or reordering)
                self.seq_gaps += 1
            self.batches_dropped += 1
            return []
        self.registry.activity(batch.worker_id, now)
        return [self._deliver(st, batch.samples, batch.tags)]

    def heartbeat(self, hb: WorkerHeartbeat, now: float) -> list[Effect]:
        self.registry.heartbeat(hb, now)
        return []

    def token(self, worker_id: str, present: bool, now: float) -> list[Effect]:
        """A worker's liveliness token appeared (``present``) or vanished."""
        w = self.registry.token(worker_id, present, now)
        if w is None:  # registry full
            return []
        out = [] if present else self._requeue_owned(w, "liveliness token gone", now)
        return out + self._match(now)

    # -- time -----------------------------------------------------------------------------
    def tick(self, now: float) -> list[Effect]:
        """Every deadline: expire held job requests, count silent workers as hung (their
        jobs requeued), withdraw cancelled jobs whose result did not come in time."""
        out: list[Effect] = []
        while self._waiting and now - self._waiting[0][2] >= self.options.hold_seconds:
            token, _, _ = self._waiting.popleft()
            out.append(SendOffer(token, None))
        for w in self.registry.sweep_hung(now):
            out += self._requeue_owned(w, "missed heartbeats", now)
        self.registry.expire(now, self.options.forget_workers_after)
        for w in self.registry.workers():  # a quarantine expires (its refusals are reset)
            if w.quarantined and now - w.quarantined_at > self.options.quarantine_seconds:
                log.info("worker %s out of quarantine", w.worker_id)
                w.quarantined, w.results_rejected = False, 0
        for uid in [u for u in self._queue if self._jobs[u].refused_by]:
            st = self._jobs[uid]
            if self._eligible(st):
                st.stuck_since = None
            elif st.stuck_since is None:
                st.stuck_since = now
            elif now - st.stuck_since > self.options.refused_wait:
                self._queue.remove(uid)  # every worker that could plan it refused or left
                out += self._fail_refused(st, "no other worker to plan it", 0, 0.0, now)
        out += self._fail_if_no_worker(now)
        for st in list(self._jobs.values()):
            if (st.phase is JobPhase.RUNNING and not st.cancelled and st.owner is not None
                    and now > st.lease_deadline):
                w = self.registry.find(st.owner)
                if w is not None and w.owned == st.uid:  # a hoarded or stalled job
                    self.leases_expired += 1
                    out += self._requeue_owned(w, "lease expired", now)
                    continue
            if st.cancelled and st.phase is JobPhase.RUNNING and now > st.cancel_deadline:
                self._release(st)
                st.phase = JobPhase.DONE
                out.append(Deliver(st.call.call_id, Withdrawn(st.index, st.job)))
        return out + self._match(now)

    def _fail_if_no_worker(self, now: float) -> list[Effect]:
        """Jobs queued while no worker has been alive for ``no_worker_wait`` s are delivered
        as ``COULD_NOT_RUN`` (a call never waits for ever on a farm with no worker left,
        issue 25); the clock restarts whenever a worker is alive or nothing is queued."""
        if not self._queue or any(w.alive and not w.quarantined
                                  for w in self.registry.workers()):
            self._no_worker_since = None
            return []
        if self._no_worker_since is None:
            self._no_worker_since = now
            return []
        if now - self._no_worker_since <= self.options.no_worker_wait:
            return []
        out: list[Effect] = []
        waited = now - self._no_worker_since
        log.error("no worker alive for %.0f s: %d queued jobs fail", waited, len(self._queue))
        for uid in list(self._queue):
            st = self._jobs[uid]
            if st.phase is not JobPhase.QUEUED:
                continue  # withdrawn with a failed sibling meanwhile
            self._queue.remove(uid)
            out += self._fail(st, f"no worker alive for {waited:.0f} s", 0, 0.0, now)
        self._no_worker_since = None
        return out

    def close(self) -> list[Effect]:
        """Answer every held job request with no job."""
        out: list[Effect] = [SendOffer(token, None) for token, _, _ in self._waiting]
        self._waiting.clear()
        return out

    # -- introspection --------------------------------------------------------------------
    def status(self, now: float, problems_in_flight: Sequence[ProblemInFlight] = ()
               ) -> FarmStatus:
        running = sum(1 for j in self._jobs.values() if j.phase is JobPhase.RUNNING)
        return FarmStatus(self.coordinator_id, self.registry.status(now), len(self._queue),
                          running, tuple(problems_in_flight), self.jobs_accepted,
                          self.results_ignored, self.requeued, self.results_rejected,
                          batches_dropped=self.batches_dropped, seq_gaps=self.seq_gaps,
                          batches_late=self.batches_late,
                          samples_ingested=self.samples_delivered)

    def feedback_ledger(self) -> list[LedgerEntry]:
        """Every attempt that had feedback or a result accepted (see module doc)."""
        keys = set(self._ledger) | self._accepted_attempts
        return [LedgerEntry(j, a, tuple(self._ledger.get((j, a), ())),
                            (j, a) in self._accepted_attempts) for j, a in sorted(keys)]

    def owner_of(self, job_id: str) -> str | None:
        st = self._jobs.get(job_id)
        return None if st is None else st.owner

    def phase_of(self, job_id: str) -> JobPhase | None:
        st = self._jobs.get(job_id)
        return None if st is None else st.phase

    def attempt_of(self, job_id: str) -> int | None:
        st = self._jobs.get(job_id)
        return None if st is None else st.attempt

    # -- internals ------------------------------------------------------------------------
    def _ledger_add(self, st: JobRecord, n: int) -> None:
        st.next_seq += 1
        st.delivered += n
        self.samples_delivered += n
        key = (st.uid, st.attempt)
        if key not in self._ledger:
            self._ledger[key] = []
            while len(self._ledger) > LEDGER_SIZE:  # bounded memory: oldest attempts go
                old, _ = self._ledger.popitem(last=False)
                self._accepted_attempts.discard(old)
        self._ledger[key].append(int(n))

    def _deliver(self, st: JobRecord, samples: np.ndarray, tags: np.ndarray) -> Deliver:
        self._ledger_add(st, len(tags))
        return Deliver(st.call.call_id, Feedback(st.index, st.as_attempt(), samples, tags))

    def _deliver_counts(self, st: JobRecord, counts: np.ndarray) -> Deliver:
        if st.delivered_counts is None:
            st.delivered_counts = np.zeros_like(counts, dtype=np.int64)
        st.delivered_counts += counts
        self._ledger_add(st, int(counts.sum()))
        return Deliver(st.call.call_id, Counts(st.index, st.as_attempt(), counts))

    def _deliver_missing(self, st: JobRecord, msg: JobResultMessage) -> list[Effect]:
        """The attempt's samples not yet delivered, taken from its result: the counts not
        yet delivered for a counted result, else the raw samples past those delivered."""
        if msg.counts is not None:
            done = (st.delivered_counts if st.delivered_counts is not None
                    else np.zeros_like(msg.counts))
            missing = msg.counts - done
            if np.any(missing < 0):  # cannot happen with a conforming worker
                log.error("job %s: more counts streamed than its result holds", st.uid)
                missing = np.maximum(missing, 0)
            self.samples_from_results += int(missing.sum())
            return [self._deliver_counts(st, missing)] if missing.any() else []
        result = msg.result
        n = result.n_samples
        if st.delivered > n:  # cannot happen with a conforming worker
            log.error("job %s: %d samples streamed but the result holds %d", st.uid,
                      st.delivered, n)
        if st.delivered >= n:
            return []
        self.samples_from_results += n - st.delivered
        return [self._deliver(st, result.samples[st.delivered:], result.tags[st.delivered:])]

    def _release(self, st: JobRecord) -> None:
        if st.owner is not None:
            w = self.registry.find(st.owner)
            if w is not None and w.owned == st.uid:
                w.owned = None
        st.owner = None

    def _requeue_owned(self, w: WorkerInfo, why: str, now: float) -> list[Effect]:
        """Queue ``w``'s job again (``why``: the reason, logged), or, when it has had
        ``max_attempts`` attempts (every requeue reason counts), deliver it as a dead
        letter: ``COULD_NOT_RUN`` (a job that kills or hangs every worker it reaches must
        not go round the farm for ever, issue 25)."""
        uid, w.owned = w.owned, None
        st = self._jobs.get(uid) if uid else None
        if st is None or st.phase is not JobPhase.RUNNING or st.owner != w.worker_id:
            return []
        st.owner = None
        if st.cancelled:  # nobody wants it any more
            st.phase = JobPhase.DONE
            return [Deliver(st.call.call_id, Withdrawn(st.index, st.job))]
        if st.attempt + 1 - st.job.attempt >= self.options.max_attempts:
            log.error("job %s dead-lettered after %d attempts (last: %s: %s)", st.uid,
                      st.attempt + 1 - st.job.attempt, w.worker_id, why)
            self.dead_letters += 1
            return self._fail(st, f"dead letter after {self.options.max_attempts} attempts "
                              f"(last: {why})", 0, 0.0, now)
        log.warning("job %s attempt %d requeued (%s: %s)", st.uid, st.attempt, w.worker_id,
                    why)
        st.attempt += 1
        st.phase = JobPhase.QUEUED
        st.next_seq = 0
        st.delivered = 0
        st.delivered_counts = None
        self.requeued += 1
        self._queue.appendleft(st.uid)
        return []

    def _match(self, now: float) -> list[Effect]:
        """Pair held job requests with queued jobs (in order; a job never goes to a
        worker whose result for it was refused: that worker's request stays held). Each
        offer is a lease: a fresh token (:attr:`MotionJob.lease`) that the taker's feedback
        and result must carry, valid until the job's time limit plus ``lease_grace``."""
        out: list[Effect] = []
        held: list[tuple[Any, str, float]] = []
        while self._queue and self._waiting:
            token, wid, t = self._waiting.popleft()
            if not self.registry.can_take_job(wid):
                out.append(SendOffer(token, None))
                continue
            uid = next((u for u in self._queue if wid not in self._jobs[u].refused_by), None)
            if uid is None:
                held.append((token, wid, t))
                continue
            self._queue.remove(uid)
            st = self._jobs[uid]
            st.phase = JobPhase.RUNNING
            st.owner = wid
            owner = self.registry.find(wid)
            assert owner is not None  # can_take_job
            owner.owned = st.uid
            st.lease = self._new_lease()
            st.lease_deadline = now + st.job.time_limit + self.options.lease_grace
            out.append(SendOffer(token, st.wire()))
        self._waiting.extendleft(reversed(held))
        return out

    def _cancel_call(self, call: CallRecord, now: float) -> list[Effect]:
        """Withdraw the call's queued jobs, cancel its running ones."""
        out: list[Effect] = []
        to_cancel: list[str] = []
        for st in call.jobs:
            if st.phase is JobPhase.DONE or st.cancelled:
                continue
            st.cancelled = True
            if st.phase is JobPhase.QUEUED:
                self._queue.remove(st.uid)
                st.phase = JobPhase.DONE
                out.append(Deliver(call.call_id, Withdrawn(st.index, st.job)))
            else:
                st.cancel_deadline = now + self.options.cancel_grace
                to_cancel.append(st.uid)
        if to_cancel:
            out.append(SendCancel(tuple(to_cancel)))
        return out
