"""A worker hung (SIGSTOP) while it holds a job, then resumed (SIGCONT).

Its liveliness token stays until its transport lease expires, so the coordinator first has
to notice the missed heartbeats: the job is requeued with ``attempt + 1`` and finished by the
other worker. When the hung worker resumes, its late feedback and result for the abandoned
attempt are ignored (exact accounting, checked against the dispatcher's feedback ledger),
and it rejoins the farm.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from typing import Any

import numpy as np
import pytest

from folifarm.client import FarmClient
from folifarm.farm import Farm
from folifarm.shared.messages import JobResultMessage, ResultAck
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.problem import Problem
from folifarm.shared.zenoh_config import ZenohFlags
from folifarm.workers.process import WorkerOptions

from .conftest import FeedbackObserver, long_job, make_farm, quick_jobs, wait_until

HEARTBEAT_TIMEOUT = 1.0
"""Silence (s) after which the coordinator counts a worker as hung."""
HEARTBEAT_PERIOD = 0.2
LEASE_MS = 3000
"""The workers' transport lease: well after the heartbeat timeout, so that the heartbeat
path is the one that requeues, and the lease expiry (token DELETE) comes later."""
TIME_LIMIT = 8.0
"""The long job's budget: the requeued attempt still runs when the hung worker resumes."""


def _tokens(observer: FeedbackObserver, farm: Farm) -> set[str]:
    """The worker ids whose liveliness token the router currently holds."""
    keys = farm.coordinator.keys
    out: set[str] = set()
    for reply in observer.session.liveliness().get(keys.worker_alive_any, timeout=2.0):
        if reply.ok is not None:
            wid = keys.worker_id_of(str(reply.ok.key_expr))
            if wid is not None:
                out.add(wid)
    return out


def _alive_in_status(farm: Farm, client: FarmClient, worker_id: str) -> bool:
    """Whether ``<p>/status`` (the queryable, answered within 2 s) lists the worker alive."""
    st = client.status(timeout=2.0)
    return any(w.worker_id == worker_id and w.alive for w in st.workers)


@pytest.mark.slow
def test_sigstop_while_holding_a_job(simple: Problem) -> None:
    wopts = WorkerOptions(feedback_period=0.05, heartbeat_period=HEARTBEAT_PERIOD,
                          lease_ms=LEASE_MS)
    farm = make_farm(2, worker=wopts, heartbeat_timeout=HEARTBEAT_TIMEOUT)
    observer = FeedbackObserver(farm)
    client = FarmClient.connect(farm.endpoint,
                                flags=ZenohFlags(prefix=farm.coordinator.keys.prefix))
    backend = farm.backend
    keys = farm.coordinator.keys
    victim: dict[str, Any] = {}
    stopped = threading.Event()
    fed: dict[tuple[str, int], int] = {}
    outcome: dict[str, Any] = {}
    try:
        workers = {w.worker_id for w in farm.coordinator.status().alive_workers}
        assert len(workers) == 2

        def on_feedback(j: MotionJob, samples: Any, tags: Any) -> None:
            fed[(j.job_id, j.attempt)] = fed.get((j.job_id, j.attempt), 0) + len(tags)
            if j.attempt == 0 and not stopped.is_set():
                uid = next(e.job_id for e in backend.feedback_ledger() if e.attempt == 0)
                owner = backend.owner_of(uid)
                victim.update(uid=uid, owner=owner, pid=backend.worker_pid(owner),
                              t=time.monotonic())
                os.kill(victim["pid"], signal.SIGSTOP)
                stopped.set()

        def solve_long() -> None:
            try:
                outcome["long"] = backend.solve_jobs(
                    simple, [long_job(simple, time_limit=TIME_LIMIT)], on_feedback)
            except BaseException as exc:  # reported by the main thread
                outcome["error"] = exc

        long_thread = threading.Thread(target=solve_long, daemon=True)
        long_thread.start()
        wait_until(stopped.is_set, 60, "the first feedback batch of the long job")
        uid, hung = victim["uid"], victim["owner"]
        (other,) = workers - {hung}

        # other work goes on while the worker is hung: a second call, status queries
        quick: dict[str, Any] = {}
        quick_thread = threading.Thread(
            target=lambda: quick.update(out=backend.solve_jobs(
                simple, quick_jobs(simple, 4), lambda *a: None)), daemon=True)
        quick_thread.start()

        # 1. missed heartbeats: the hung worker is gone although its token is still there
        wait_until(lambda: farm.coordinator.status().requeued == 1, 10, "the requeue")
        # (its last heartbeat came up to one period before the stop)
        assert time.monotonic() - victim["t"] >= HEARTBEAT_TIMEOUT - HEARTBEAT_PERIOD
        assert hung in _tokens(observer, farm), "requeued by the lease, not the heartbeats"
        assert not _alive_in_status(farm, client, hung)
        assert _alive_in_status(farm, client, other)
        wait_until(lambda: backend.owner_of(uid) == other, 10, "attempt 1 on the other worker")

        # 2. the lease expires: the token goes, nothing is requeued twice
        wait_until(lambda: hung not in _tokens(observer, farm), 3 * LEASE_MS / 1000,
                   "the hung worker's token to vanish")
        st = client.status(timeout=2.0)
        assert st.requeued == 1 and st.results_ignored == 0
        assert not _alive_in_status(farm, client, hung)
        quick_thread.join(3 * TIME_LIMIT)
        assert all(o.result is not None and o.result.solved for o in quick["out"])

        # 3. a result of attempt 0 (what the hung worker will send) while attempt 1 runs
        #    is acknowledged, not accepted
        ledger0 = {(e.job_id, e.attempt): e for e in backend.feedback_ledger()}[(uid, 0)]
        assert long_thread.is_alive() and backend.owner_of(uid) == other
        dof = len(simple.start.q)
        stale = MotionResult(MotionStatus.SOLVED, np.zeros((2, dof)), 1.0, 1, 0.1,
                             np.zeros((3, dof)), np.zeros(3, np.uint8))
        replies = list(observer.session.get(
            keys.job_result, payload=JobResultMessage(uid, 0, hung, stale, 1).encode(),
            timeout=5.0))
        assert len(replies) == 1 and replies[0].ok is not None
        assert not ResultAck.decode(replies[0].ok.payload.to_bytes()).accepted
        assert backend.owner_of(uid) == other and client.status().results_ignored == 1

        # 4. resume (the lease has expired: it reconnects): the late batches of attempt 0,
        #    sent while attempt 1 still runs, and its late result are ignored
        dropped = backend.batches_dropped
        os.kill(victim["pid"], signal.SIGCONT)
        stopped.clear()
        wait_until(lambda: _alive_in_status(farm, client, hung), 20, "the worker to rejoin")
        wait_until(lambda: backend.batches_dropped > dropped, 10, "late batches")
        assert long_thread.is_alive() and backend.owner_of(uid) == other
        wait_until(lambda: client.status(timeout=2.0).results_ignored == 2, TIME_LIMIT + 10,
                   "the late result of attempt 0")
        after0 = {(e.job_id, e.attempt): e for e in backend.feedback_ledger()}[(uid, 0)]
        assert after0 == ledger0 and not after0.result_accepted

        long_thread.join(3 * TIME_LIMIT)
        assert not long_thread.is_alive() and "error" not in outcome
        (out,) = outcome["long"]
        assert out.result is not None and out.job.attempt == 1  # requeued once
        assert out.result.status is MotionStatus.TIMEOUT

        # exact accounting: on_feedback saw the accepted batches of both attempts, no more
        ledger = {(e.job_id, e.attempt): e for e in backend.feedback_ledger()
                  if e.job_id == uid}
        assert set(ledger) == {(uid, 0), (uid, 1)}
        assert ledger[(uid, 1)].result_accepted and ledger[(uid, 0)] == ledger0
        assert fed[("long", 1)] == ledger[(uid, 1)].n_samples == out.result.n_samples
        assert fed[("long", 0)] == ledger0.n_samples > 0
        assert set(fed) == {("long", 0), ("long", 1)}
        # what was accepted of the hung attempt is exactly its first batches, as every
        # subscriber saw them (batches it had queued when stopped may be lost with its
        # transport when the lease expires: Zenoh is reliable per transport only)
        with observer._lock:
            sent0 = dict(observer.batches[(uid, 0)])
        assert [sent0.get(s) for s in range(len(ledger0.batch_sizes))] == \
            list(ledger0.batch_sizes)
        assert max(sent0) >= len(ledger0.batch_sizes)  # and it sent late ones
        st = farm.coordinator.status()
        assert st.requeued == 1 and st.results_ignored == 2

        # 4. the resumed worker serves again
        outcomes = backend.solve_jobs(simple, quick_jobs(simple, 4), lambda *a: None)
        assert all(o.result is not None and o.result.solved for o in outcomes)
        assert {w.worker_id for w in farm.coordinator.status().alive_workers} == workers
    finally:
        if "pid" in victim:
            os.kill(victim["pid"], signal.SIGCONT)
        client.close()
        observer.close()
        farm.close()
