"""Farm worker processes: pull jobs from the coordinator, plan them, stream feedback.

A :class:`Worker` (one per process; :func:`start_workers` spawns them) opens its own Zenoh
session (client of the coordinator's router by default, blocking until it appears —
started before the coordinator, a worker waits; after a coordinator restart it reconnects
by itself), declares a liveliness token ``<p>/alive/worker/<id>``, publishes a
:class:`WorkerHeartbeat` every ``heartbeat_period`` and loops:

1. ``get <p>/jobs/next`` with a :class:`JobRequest` (the coordinator holds the query up to
   about a second when its queue is empty; a worker asks only when idle);
2. fetch the job's problem once (``get <p>/problem/<key>``) and keep it;
3. plan with a :class:`MotionPlanner` cached per (problem, manifold) — its planning world
   is built once — re-seeded per job, in this process's main thread, while a streaming
   thread publishes :class:`FeedbackBatch` es of the samples drawn so far every
   ``feedback_period`` s (or ``feedback_samples`` samples) on ``<p>/jobs/feedback`` with
   ``CongestionControl.BLOCK``;
4. publish the last batch, then send the :class:`JobResultMessage` (``get
   <p>/jobs/result``, answered by a :class:`ResultAck`); it asks for the next job too
   (``wants_next``), so the same query's second reply is the next :class:`JobOffer` and
   step 1 is needed only when that offer brought no job.

A :class:`CancelMessage` naming the current job sets the planner's cancel event (the
planner checks it at every extension step); a cancel that arrives before its job starts
(it raced the offer) is remembered and stops the job when it starts. A job the worker
cannot run at all (its problem unavailable, the manifold unknown, the job malformed, or
the motion planner raising on it: a poison job never ends the worker) is
reported with status ``COULD_NOT_RUN``, which the coordinator requeues and the planning
loop never reports to a task planner. Malformed messages are logged and dropped.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import secrets
import signal
import socket
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from folifarm.shared.components import ComponentModel
from folifarm.shared.errors import FolifarmError, MessageError
from folifarm.shared.keys import Keys
from folifarm.shared.messages import (
    CancelMessage,
    FeedbackBatch,
    JobOffer,
    JobRequest,
    JobResultMessage,
    ResultAck,
    WorkerHeartbeat,
    WorkerState,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.problem import Problem
from folifarm.shared.replies import error_of, payload_of
from folifarm.shared.zenoh_config import (
    DEFAULT_ENDPOINT,
    ZenohFlags,
    ZenohMode,
    open_session,
    shm_configured,
    worker_id_prefix,
)
from folifarm.workers.job_planner import job_gaussians
from folifarm.workers.sample_log import SampleLog
from folifarm.workers.streamer import Streamer

if TYPE_CHECKING:
    from folifarm.workers.job_planner import JobPlanners
    from folifarm.workers.planner import PlannerOptions

log = logging.getLogger("folifarm.worker")

CANCELS_KEPT = 1024
"""Job ids of recent cancel messages a worker remembers (for cancels that overtake their
offer)."""


def default_worker_id(identity: str | None = None) -> str:
    """``<host>-<pid>-<4 hex>``, a valid key chunk; ``<identity>-<host>-<pid>-<4 hex>``
    for a worker identity of a secure set-up (:func:`worker_id_prefix`)."""
    host = "".join(c if c.isalnum() or c in "-_." else "-" for c in socket.gethostname())
    own = f"{host or 'host'}-{os.getpid()}-{secrets.token_hex(2)}"
    return own if identity is None else f"{identity}-{own}"


@dataclass(frozen=True)
class WorkerOptions:
    """How a worker connects and behaves (picklable: passed to spawned processes).

    ``flags``: Zenoh flags (mode defaults to client, connect to :data:`DEFAULT_ENDPOINT`).
    ``poll_timeout``: seconds a job request waits for an answer. ``planner_cache``: planning
    worlds kept (one per manifold). ``lease_ms``: transport lease of the worker's session,
    so that a hung worker is dropped by the router within about that time.
    ``exit_with_parent``: stop when the spawning process dies (:mod:`.lifeline`).
    """

    flags: ZenohFlags = field(default_factory=ZenohFlags)
    worker_id: str | None = None
    heartbeat_period: float = 0.5
    exit_with_parent: bool = True
    feedback_period: float = 0.2
    feedback_samples: int = 5000
    poll_timeout: float = 10.0
    planner_cache: int = 64
    lease_ms: int = 2000
    planner: PlannerOptions | None = None
    """Base planner options (the job sets ``rho``, ``time_limit`` and ``seed``)."""
    validation_slots: int = 1
    """Execution checks run at once beside the job loop (``<p>/validate/<id>``, each in its
    own simulation process: :mod:`.validation_server`); 0: serve none."""


class Worker:
    """One farm worker (see the module docstring). :meth:`run` blocks until ``stop``."""

    def __init__(self, options: WorkerOptions) -> None:
        self.options = options
        self.worker_id = options.worker_id or default_worker_id(
            worker_id_prefix(options.flags))
        self.keys = Keys(options.flags.prefix)
        self.host = socket.gethostname()
        self.jobs_done = 0
        self._current: MotionJob | None = None
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._problems: dict[str, Problem] = {}
        self._planners: JobPlanners | None = None
        self._cancelled: OrderedDict[str, None] = OrderedDict()  # recent cancels, bounded
        self._session: Any = None
        self._publisher: Any = None
        self._beat_publisher: Any = None
        self._models: dict[str, ComponentModel | None] = {}  # classifier key -> model

    # -- lifecycle ------------------------------------------------------------------------
    def run(self, stop: threading.Event) -> None:
        flags = self.options.flags.with_defaults(mode=ZenohMode.CLIENT,
                                                 connect=(DEFAULT_ENDPOINT,))
        if flags.lease_ms is None:
            flags = replace(flags, lease_ms=self.options.lease_ms)
        import zenoh

        # the robot model and the compiled kernels first (seconds holding the GIL): loaded
        # while holding a job, they would delay the heartbeats past a short heartbeat timeout
        self._job_planners()
        from folifarm.shared.robot import default_robot
        from folifarm.workers.warmup import warm_up

        warm_up(default_robot())
        session = open_session(flags, wait_for_router=True)
        self._session = session
        try:
            # execution checks: beside the job loop, never in it; declared before the token,
            # so that a worker the coordinator lists as alive already serves them
            checks = None
            if self.options.validation_slots > 0:
                from folifarm.workers.validation_server import ValidationServer

                checks = ValidationServer(session, self.keys, self.worker_id, self._problem,
                                          slots=self.options.validation_slots)
            token = session.liveliness().declare_token(self.keys.worker_alive(self.worker_id))
            # feedback may wait (BLOCK: backpressure, never lost) at a low priority;
            # heartbeats go first, unbatched, and are dropped rather than waiting
            self._publisher = session.declare_publisher(
                self.keys.feedback, congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.DATA_LOW)
            self._beat_publisher = session.declare_publisher(
                self.keys.heartbeat(self.worker_id),
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
            cancel_sub = session.declare_subscriber(self.keys.cancel, self._on_cancel)
            beat = threading.Thread(target=self._heartbeats, args=(stop,), daemon=True,
                                    name="heartbeat")
            beat.start()
            log.info("worker %s up (pid %d)", self.worker_id, os.getpid())
            job: MotionJob | None = None
            while not stop.is_set():
                if job is None:
                    job = self._next_job(stop)
                if job is not None:  # the next one comes with the result's answer
                    job = self._run_job(job, stop)
            if checks is not None:
                checks.close()
            cancel_sub.undeclare()
            token.undeclare()
        finally:
            session.close()

    def request_stop(self, stop: threading.Event) -> None:
        """Stop (signal-handler safe): cancel the plan in progress, leave the loop. The job
        in progress is not reported; the coordinator requeues it when the token vanishes."""
        stop.set()
        self._cancel.set()

    def _heartbeats(self, stop: threading.Event) -> None:
        ncpu = os.cpu_count() or 1
        while not stop.is_set():
            with self._lock:
                cur = self._current
            hb = WorkerHeartbeat(self.worker_id, self.host, os.getpid(),
                                 os.getloadavg()[0] / ncpu, self.jobs_done,
                                 WorkerState.BUSY if cur else WorkerState.IDLE,
                                 cur.job_id if cur else None)
            try:
                self._beat_publisher.put(hb.encode())
            except Exception as exc:  # session closing
                log.debug("heartbeat not sent: %s", exc)
            stop.wait(self.options.heartbeat_period)

    def _on_cancel(self, sample: Any) -> None:
        try:
            msg = CancelMessage.decode(payload_of(sample))
        except MessageError as exc:
            log.warning("malformed cancel message dropped: %s", exc)
            return
        with self._lock:
            for job_id in msg.job_ids:  # remembered: a cancel may overtake its offer
                self._cancelled[job_id] = None
            while len(self._cancelled) > CANCELS_KEPT:
                self._cancelled.popitem(last=False)
            if self._current is not None and self._current.job_id in msg.job_ids:
                self._cancel.set()

    def _begin(self, job: MotionJob) -> None:
        """Make ``job`` the current one; set its cancel event if it was cancelled already."""
        with self._lock:
            self._cancel.clear()
            self._current = job
            if job.job_id in self._cancelled:
                self._cancel.set()

    # -- jobs -----------------------------------------------------------------------------
    def _next_job(self, stop: threading.Event) -> MotionJob | None:
        payload = JobRequest(self.worker_id).encode()
        got_answer = False
        try:
            replies = self._session.get(self.keys.job_next, payload=payload,
                                        timeout=self.options.poll_timeout)
            for reply in replies:
                got_answer = True
                if reply.ok is None:
                    self._log_error("job request refused", reply)
                    continue
                try:
                    offer = JobOffer.decode(payload_of(reply.ok))
                except MessageError as exc:
                    log.warning("malformed job offer dropped: %s", exc)
                    continue
                if offer.job is not None:
                    return offer.job
        except Exception as exc:
            log.debug("job request failed: %s", exc)
        if not got_answer:  # no coordinator yet (or restarting): ask again shortly
            stop.wait(0.2)
        return None

    def _log_error(self, what: str, reply: Any) -> None:
        err = error_of(reply)
        log.warning("%s: %s: %s", what, err.code.value, err.message)

    def _problem(self, key: str) -> Problem:
        if key in self._problems:
            return self._problems[key]
        for reply in self._session.get(self.keys.problem(key), timeout=30.0):
            if reply.ok is not None:
                problem = Problem.from_bytes(payload_of(reply.ok))
                self._problems[key] = problem
                return problem
            self._log_error(f"problem {key}", reply)
        raise FolifarmError(f"problem {key} is not available from the coordinator")

    def _model(self, key: str | None) -> ComponentModel | None:
        """The component model a job names (fetched once); ``None`` without one, or when it
        cannot be had (the job then streams raw samples: slower, still exact)."""
        if key is None:
            return None
        if key not in self._models:
            model = None
            try:
                for reply in self._session.get(self.keys.problem(key), timeout=30.0):
                    if reply.ok is not None:
                        model = ComponentModel.decode(payload_of(reply.ok))
                        break
                    self._log_error(f"component model {key}", reply)
            except Exception as exc:  # noqa: BLE001 - fall back to raw samples
                log.warning("component model %s unavailable (%s): streaming raw samples",
                            key, exc)
            if len(self._models) >= 8:
                self._models.pop(next(iter(self._models)))
            self._models[key] = model
        return self._models[key]

    def _job_planners(self) -> JobPlanners:
        if self._planners is None:  # this process's robot model, built on first use
            from folifarm.shared.robot import default_robot
            from folifarm.workers.job_planner import JobPlanners

            self._planners = JobPlanners(default_robot(), self.options.planner,
                                         self.options.planner_cache)
        return self._planners

    def _run_job(self, job: MotionJob, stop: threading.Event) -> MotionJob | None:
        """Plan ``job`` and send its result; the next job, when the result's answer
        brought one."""
        if stop.is_set():
            return None
        self._begin(job)
        sink = SampleLog(len(job.start))
        model = self._model(job.classifier)
        if model is not None and model.dof != len(job.start):
            log.warning("component model %s has %d joints, the job %d: raw samples",
                        job.classifier, model.dof, len(job.start))
            model = None
        streamer = Streamer(self.publish_batch, job, self.worker_id, sink,
                            self.options.feedback_period, self.options.feedback_samples,
                            model)
        try:
            try:
                problem = self._problem(job.problem_key)
                planners = self._job_planners()
                planner = planners.planner_for(job.problem_key, problem, job)
                gaussians = job_gaussians(job)
            except Exception as exc:  # infrastructure or a malformed job: not a plan
                log.warning("job %s cannot run: %s", job.job_id, exc)
                result = self._could_not_run(job, exc)
            else:
                streamer.start()
                try:
                    result = planner.plan(job.start, job.goal, gaussians,
                                          cancel=self._cancel, sink=sink)
                except Exception as exc:  # noqa: BLE001 - a poison job must not end the worker
                    log.exception("job %s failed in the motion planner", job.job_id)
                    result = self._could_not_run(job, FolifarmError(
                        f"the motion planner raised {type(exc).__name__}: {exc}"))
            n_batches = streamer.finish(result)
            if stop.is_set():  # stopping: no result; the coordinator requeues the job
                return None
            counts = streamer.total
            if counts is not None:  # every sample went as counts: the result holds none
                dof = len(job.start)
                result = replace(result, samples=np.empty((0, dof)),
                                 tags=np.empty(0, np.uint8))
            nxt = self._send_result(JobResultMessage(
                job.job_id, job.attempt, self.worker_id, result, n_batches, counts,
                wants_next=not stop.is_set(), lease=job.lease), stop)
            self.jobs_done += 1
            return nxt
        finally:
            with self._lock:
                self._current = None

    def _could_not_run(self, job: MotionJob, exc: Exception) -> MotionResult:
        dof = len(job.start)
        why = exc if isinstance(exc, FolifarmError | MessageError | ValueError) else \
            f"{type(exc).__name__}: {exc}"
        return MotionResult(MotionStatus.COULD_NOT_RUN, np.empty((0, dof)), 0.0, 0, 0.0,
                            np.empty((0, dof)), np.empty(0, np.uint8),
                            f"job cannot run on worker {self.worker_id}: {why}")

    def _send_result(self, msg: JobResultMessage, stop: threading.Event
                     ) -> MotionJob | None:
        """Send ``msg`` until answered (3 tries); with ``msg.wants_next`` the answer's
        second reply is a :class:`JobOffer`: its job (``None`` when it brought none; then
        the loop asks with a :class:`JobRequest`)."""
        import zenoh

        payload = msg.encode()
        for _ in range(3):
            acked = False
            try:
                # at the default priority, above the feedback's: under a feedback flood a
                # result must not wait behind it (the batches it overtakes are counted
                # as late by the coordinator: their samples come with the result)
                # no consolidation: the ack and the offer share the key, and the default
                # (latest per key) would keep only the offer
                for reply in self._session.get(self.keys.job_result, payload=payload,
                                               timeout=self.options.poll_timeout,
                                               consolidation=zenoh.ConsolidationMode.NONE):
                    if reply.ok is None:
                        self._log_error("result refused", reply)
                        return None
                    if acked:  # the offer of the next job
                        return JobOffer.decode(payload_of(reply.ok)).job
                    ack = ResultAck.decode(payload_of(reply.ok))
                    acked = True
                    if not ack.accepted:
                        log.info("result of %s attempt %d not accepted (stale attempt)",
                                 msg.job_id, msg.attempt)
                    if not msg.wants_next:
                        return None
            except Exception as exc:
                log.debug("result not delivered: %s", exc)
            if acked:  # answered, but no offer came: ask with a job request
                return None
            if stop.wait(0.5):
                return None
        log.warning("result of %s attempt %d could not be delivered", msg.job_id,
                    msg.attempt)
        return None

    def publish_batch(self, batch: FeedbackBatch) -> None:
        self._publisher.put(batch.encode())


# -- processes ----------------------------------------------------------------------------
def worker_main(options: WorkerOptions) -> None:
    """Entry point of a worker process: run until SIGTERM/SIGINT."""
    logging.basicConfig(level=os.environ.get("FOLIFARM_LOG", "WARNING").upper(),
                        format="%(asctime)s %(name)s[%(process)d] %(levelname)s %(message)s")
    stop = threading.Event()

    worker = Worker(options)

    def _stop(signum: int, frame: Any) -> None:
        worker.request_stop(stop)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    if options.exit_with_parent:
        from folifarm.workers.lifeline import watch_parent

        watch_parent(lambda: worker.request_stop(stop))
    try:
        worker.run(stop)
    finally:
        if shm_configured(options.flags):  # a --config turned shared memory on
            from folifarm.shared.shm_hygiene import clean_stale_segments

            clean_stale_segments()


def start_workers(options: WorkerOptions, count: int) -> list[multiprocessing.Process]:
    """Spawn ``count`` worker processes (``multiprocessing`` spawn context)."""
    if count < 1:
        raise FolifarmError("the worker count must be at least 1")
    ctx = multiprocessing.get_context("spawn")
    procs = []
    for i in range(count):
        opts = options if options.worker_id is None or count == 1 else replace(
            options, worker_id=f"{options.worker_id}-{i}")
        p = ctx.Process(target=worker_main, args=(opts,), name=f"folifarm-worker-{i}",
                        daemon=False)
        p.start()
        procs.append(p)
    return procs


def stop_workers(procs: list[multiprocessing.Process], timeout: float = 10.0) -> None:
    """SIGTERM the processes and wait for them (SIGKILL after ``timeout``)."""
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + timeout
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join()
