"""Lightweight simulated farm workers for ``folifarm bench farm --simulated-workers K`` and
the farm's load tests: real Zenoh client sessions speaking the real protocol (liveliness
token, heartbeats, job requests, feedback, results), with synthetic work instead of
planning, so that one process can stand in for many workers and the coordinator's own
headroom shows.

A simulated worker pulls a job and, by :class:`SimMode`:

* ``EMPTY``: answers at once with a ``TIMEOUT`` result of no samples (dispatch rate);
* ``COUNTS``: streams counted feedback batches (synthetic ``[K, n_tags]`` counts of
  ``batch_samples`` samples each, as a worker that classifies its samples would) as fast as
  its ``BLOCK`` publisher lets it for ``stream_seconds``, then the result with the total;
* ``RAW``: the same with raw samples (``batch_samples × dof`` float64), the pre-issue-14
  path, for comparison;
* ``REPLAY``: sleeps the duration recorded for the job's task and answers with the
  recorded outcome (:class:`Replay`), to see a planning loop past this machine's cores.

Every simulated worker runs in a thread of one process (:func:`run_sim_workers`, spawned by
:func:`start_sim_process`); each records the round trip of its job requests that returned a
job (the offer latency under load).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np

from folifarm.shared.components import N_TAGS
from folifarm.shared.keys import Keys
from folifarm.shared.messages import (
    FeedbackBatch,
    JobOffer,
    JobRequest,
    JobResultMessage,
    WorkerHeartbeat,
    WorkerState,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.replies import payload_of
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session


class SimMode(StrEnum):
    EMPTY = "empty"
    COUNTS = "counts"
    RAW = "raw"
    REPLAY = "replay"


@dataclass(frozen=True)
class Replay:
    """Recorded motion outcomes: ``outcomes[(manifold, start, goal) key] = (solved, seconds,
    path, counts)`` looked up by :func:`task_key` (``counts``: the attempt's ``[K, n_tags]``
    feedback counts, or ``None``); a task never recorded fails after ``default_seconds``
    with no samples. Replaying the counts makes the task planner see what it saw when the
    outcomes were recorded, so it proposes the same sequences."""

    outcomes: dict[str, tuple[bool, float, list[list[float]], Any]] = field(
        default_factory=dict)
    default_seconds: float = 2.0
    speed: float = 1.0
    """Replayed durations are divided by this (> 1: faster than recorded)."""


def task_key(job: MotionJob) -> str:
    """The recorded-outcome key of a job's task (manifold and end configurations)."""
    return (f"{job.manifold.foliation}:{job.manifold.coparam}:"
            f"{np.round(job.start, 6).tobytes().hex()}:{np.round(job.goal, 6).tobytes().hex()}")


@dataclass(frozen=True)
class SimOptions:
    endpoint: str
    prefix: str
    mode: SimMode = SimMode.COUNTS
    batch_samples: int = 5000
    stream_seconds: float = 1.0
    components_per_job: int = 24
    """``COUNTS``: roadmap components a job's synthetic samples fall in."""
    raw_samples_per_job: int = 200_000
    """``RAW`` jobs stop streaming after this many samples (their result holds them all)."""
    heartbeat_period: float = 0.5
    dof: int = 7
    seed: int = 0
    replay: Replay | None = None
    piggyback: bool = True
    """Ask for the next job with each result (``wants_next``, one query per job), as real
    workers do; ``False``: a separate job request per job (the protocol before)."""


class SimWorker:
    """One simulated worker (see the module docstring); :meth:`run` until ``stop``."""

    def __init__(self, options: SimOptions, worker_id: str) -> None:
        self.options = options
        self.worker_id = worker_id
        self.keys = Keys(options.prefix)
        self.rng = np.random.default_rng([options.seed, abs(hash(worker_id)) % 2**31])
        self.offer_seconds: list[float] = []
        self.jobs_done = 0
        self.samples_sent = 0
        self.batches_sent = 0
        self._current: str | None = None
        self._session: Any = None
        self._cancelled = threading.Event()  # the current job was cancelled

    def run(self, stop: threading.Event) -> None:
        import zenoh

        flags = ZenohFlags(connect=(self.options.endpoint,), mode=ZenohMode.CLIENT,
                           prefix=self.options.prefix, lease_ms=2000)
        session = open_session(flags, wait_for_router=True)
        self._session = session
        try:
            token = session.liveliness().declare_token(self.keys.worker_alive(self.worker_id))
            feedback = session.declare_publisher(
                self.keys.feedback, congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.DATA_LOW)
            beats = session.declare_publisher(
                self.keys.heartbeat(self.worker_id), priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True, congestion_control=zenoh.CongestionControl.DROP)
            cancels = session.declare_subscriber(self.keys.cancel, self._on_cancel)
            beat = threading.Thread(target=self._beat, args=(beats, stop), daemon=True)
            beat.start()
            request = JobRequest(self.worker_id).encode()
            job: MotionJob | None = None
            t0 = time.perf_counter()
            while not stop.is_set():
                if job is None:
                    t0 = time.perf_counter()
                    for reply in session.get(self.keys.job_next, payload=request,
                                             timeout=10.0):
                        if reply.ok is not None:
                            job = JobOffer.decode(payload_of(reply.ok)).job
                    if job is None:
                        continue
                self.offer_seconds.append(time.perf_counter() - t0)
                self._cancelled.clear()
                self._current = job.job_id
                msg = replace(self._work(job, feedback, stop), lease=job.lease)
                if self.options.piggyback and not stop.is_set():
                    msg = replace(msg, wants_next=True)
                payload = msg.encode()
                t0 = time.perf_counter()
                job = None
                for _ in range(3):  # as a real worker: retried until answered
                    replies = [r for r in session.get(
                        self.keys.job_result, payload=payload, timeout=10.0,
                        consolidation=zenoh.ConsolidationMode.NONE) if r.ok is not None]
                    if replies:
                        if len(replies) > 1:  # the ack, then the next job's offer
                            job = JobOffer.decode(payload_of(replies[1].ok)).job
                        break
                self._current = None
                self.jobs_done += 1
            beat.join(timeout=2.0)
            cancels.undeclare()
            token.undeclare()
        finally:
            session.close()

    def _on_cancel(self, sample: Any) -> None:
        from folifarm.shared.messages import CancelMessage

        try:
            msg = CancelMessage.decode(payload_of(sample))
        except Exception:  # noqa: BLE001 - a bad cancel is ignored, as by a real worker
            return
        if self._current in msg.job_ids:
            self._cancelled.set()

    def _beat(self, publisher: Any, stop: threading.Event) -> None:
        while not stop.is_set():
            cur = self._current
            hb = WorkerHeartbeat(self.worker_id, "sim", os.getpid(), 0.0, self.jobs_done,
                                 WorkerState.BUSY if cur else WorkerState.IDLE, cur)
            try:
                publisher.put(hb.encode())
            except Exception:  # noqa: BLE001 - session closing
                return
            stop.wait(self.options.heartbeat_period)

    def _work(self, job: MotionJob, feedback: Any, stop: threading.Event) -> JobResultMessage:
        o = self.options
        dof = len(job.start)
        empty = MotionResult(MotionStatus.TIMEOUT, np.zeros((0, dof)), 0.0, 0, 0.0,
                             np.zeros((0, dof)), np.zeros(0, np.uint8), "simulated")
        if o.mode is SimMode.EMPTY:
            return JobResultMessage(job.job_id, job.attempt, self.worker_id, empty, 0)
        if o.mode is SimMode.REPLAY:
            return self._replay(job, empty, stop)
        counted = o.mode is SimMode.COUNTS and job.classifier is not None
        K = 0
        total = None
        if counted:
            K = self._k(job)
            total = np.zeros((K, N_TAGS), np.int64)
            rows = np.sort(self.rng.choice(K, min(K, o.components_per_job), replace=False))
        seq = 0
        raw_samples = self.rng.uniform(-2.0, 2.0, (o.batch_samples, dof))
        raw_tags = self.rng.integers(0, N_TAGS, o.batch_samples).astype(np.uint8)
        sent: list[np.ndarray] = []
        t_end = time.monotonic() + o.stream_seconds
        while time.monotonic() < t_end and not stop.is_set():
            if not counted and len(sent) * o.batch_samples >= o.raw_samples_per_job:
                break
            if counted:  # a task's samples fall in few components (near its Gaussians)
                counts = np.zeros((K, N_TAGS), np.int64)
                counts[rows] = self.rng.multinomial(
                    o.batch_samples, np.full(len(rows) * N_TAGS, 1.0 / (len(rows) * N_TAGS))
                ).reshape(len(rows), N_TAGS)
                total += counts
                b = FeedbackBatch(job.job_id, job.attempt, seq, self.worker_id,
                                  np.zeros((0, dof)), np.zeros(0, np.uint8), counts)
            else:
                b = FeedbackBatch(job.job_id, job.attempt, seq, self.worker_id,
                                  raw_samples, raw_tags)
                sent.append(raw_samples)
            feedback.put(replace(b, lease=job.lease).encode())
            seq += 1
            self.batches_sent += 1
            self.samples_sent += o.batch_samples
        if counted:
            return JobResultMessage(job.job_id, job.attempt, self.worker_id, empty, seq, total)
        n = len(sent) * o.batch_samples
        res = MotionResult(MotionStatus.TIMEOUT, np.zeros((0, dof)), 0.0, 0, 0.0,
                           np.vstack(sent) if sent else np.zeros((0, dof)),
                           np.tile(raw_tags, len(sent)) if n else np.zeros(0, np.uint8),
                           "simulated")
        return JobResultMessage(job.job_id, job.attempt, self.worker_id, res, seq)

    _k_cache: dict[str, int] = {}

    def _k(self, job: MotionJob) -> int:
        """Components of the job's classifier (fetched once per key: only its size)."""
        key = job.classifier
        assert key is not None
        if key not in SimWorker._k_cache:
            from folifarm.shared.components import ComponentModel

            for reply in self._session.get(self.keys.problem(key), timeout=10.0):
                if reply.ok is not None:
                    SimWorker._k_cache[key] = ComponentModel.decode(
                        payload_of(reply.ok)).n_components
            if key not in SimWorker._k_cache:
                raise RuntimeError(f"classifier {key} unavailable")
        return SimWorker._k_cache[key]

    def _replay(self, job: MotionJob, empty: MotionResult, stop: threading.Event
                ) -> JobResultMessage:
        rep = self.options.replay or Replay()
        solved, seconds, path, counts = rep.outcomes.get(
            task_key(job), (False, rep.default_seconds, [], None))
        seconds = min(seconds, job.time_limit) / rep.speed
        t_end = time.monotonic() + seconds
        while not (stop.is_set() or self._cancelled.is_set()) and time.monotonic() < t_end:
            self._cancelled.wait(min(0.05, max(0.0, t_end - time.monotonic())))
        dof = len(job.start)
        if self._cancelled.is_set():
            res = MotionResult(MotionStatus.CANCELLED, np.zeros((0, dof)), 0.0, 1, seconds,
                               np.zeros((0, dof)), np.zeros(0, np.uint8), "cancelled")
            return JobResultMessage(job.job_id, job.attempt, self.worker_id, res, 0)
        if solved:
            p = np.asarray(path, float).reshape(-1, dof)
            res = MotionResult(MotionStatus.SOLVED, p,
                               float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), 1,
                               seconds, np.zeros((0, dof)), np.zeros(0, np.uint8))
        else:
            res = MotionResult(MotionStatus.TIMEOUT, np.zeros((0, dof)), 0.0, 1, seconds,
                               np.zeros((0, dof)), np.zeros(0, np.uint8), "replayed")
        if job.classifier is not None and counts is not None and len(counts) == self._k(job):
            return JobResultMessage(job.job_id, job.attempt, self.worker_id, res, 0,
                                    np.asarray(counts, np.int64))
        return JobResultMessage(job.job_id, job.attempt, self.worker_id, res, 0)


def run_sim_workers(options: SimOptions, count: int, stop: threading.Event,
                    prefix_id: str = "sim") -> list[SimWorker]:
    """Run ``count`` simulated workers in threads of this process until ``stop``."""
    workers = [SimWorker(options, f"{prefix_id}-{i}") for i in range(count)]
    threads = [threading.Thread(target=w.run, args=(stop,), daemon=True, name=f"sim-{i}")
               for i, w in enumerate(workers)]
    for t in threads:
        t.start()
    stop.wait()
    for t in threads:
        t.join(timeout=15.0)
    return workers


def _process_main(options: SimOptions, count: int, conn: Any) -> None:
    stop = threading.Event()

    def watch() -> None:
        conn.recv()  # any message (or the pipe closing) stops the workers
        stop.set()

    threading.Thread(target=watch, daemon=True).start()
    workers = run_sim_workers(options, count, stop, f"sim{os.getpid()}")
    conn.send({"offer_seconds": [s for w in workers for s in w.offer_seconds],
               "jobs_done": sum(w.jobs_done for w in workers),
               "samples_sent": sum(w.samples_sent for w in workers),
               "batches_sent": sum(w.batches_sent for w in workers)})


class SimProcess:
    """``count`` simulated workers in one spawned process; :meth:`stop` returns their
    statistics (offer round trips in s, jobs done, samples and batches sent)."""

    def __init__(self, options: SimOptions, count: int) -> None:
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_process_main, args=(options, count, child),
                                   name="folifarm-sim-workers", daemon=True)
        self.process.start()

    def stop(self, timeout: float = 30.0) -> dict[str, Any]:
        stats: dict[str, Any] = {}
        try:
            self._conn.send("stop")
            if self._conn.poll(timeout):
                stats = self._conn.recv()
        except (EOFError, OSError):
            pass
        self.process.join(timeout=5.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        return stats


def start_sim_process(options: SimOptions, count: int) -> SimProcess:
    return SimProcess(options, count)
