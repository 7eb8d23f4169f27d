"""Item 2 of issue 12 on a real (plain, unauthenticated) farm: a fake worker written with a
raw Zenoh session takes a job and returns the forged path ``[start, [1.2345]*7, goal]``;
the coordinator refuses it, flags the worker in status and a real worker plans the job."""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np
import pytest

from folifarm.shared.messages import (
    JobOffer,
    JobRequest,
    JobResultMessage,
    ResultAck,
    WorkerHeartbeat,
    WorkerState,
)
from folifarm.shared.motion_result import MotionResult, MotionStatus, path_length
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session
from folifarm.workers.process import WorkerOptions, start_workers, stop_workers

from .conftest import long_job, make_farm, quick_jobs, wait_until

pytestmark = pytest.mark.slow  # every test here starts worker processes


def test_a_forged_path_is_refused_and_the_job_planned_elsewhere(simple) -> None:
    farm = make_farm(0)
    keys = farm.coordinator.keys
    fake = open_session(ZenohFlags(connect=(farm.endpoint,), mode=ZenohMode.CLIENT))
    procs = []
    try:
        fake.put(keys.heartbeat("liar"), WorkerHeartbeat(
            "liar", "nowhere", 1, 0.0, 0, WorkerState.IDLE).encode())
        outcomes: list = []
        jobs = quick_jobs(simple, 1)
        t = threading.Thread(target=lambda: outcomes.extend(
            farm.backend.solve_jobs(simple, jobs, lambda *a: None)))
        t.start()
        job = None
        while job is None:  # the fake worker asks until the job is queued
            (reply,) = fake.get(keys.job_next, payload=JobRequest("liar").encode(), timeout=5)
            job = JobOffer.decode(reply.ok.payload.to_bytes()).job
        threads: list[str] = []  # where the verifier runs: off Zenoh's callback thread
        verify = farm.backend.verifier.verify
        farm.backend.verifier.verify = lambda *a: (
            threads.append(threading.current_thread().name), verify(*a))[1]
        path = np.array([job.start, [1.2345] * 7, job.goal])
        res = MotionResult(MotionStatus.SOLVED, path, path_length(path), 1, 0.01,
                           np.zeros((0, 7)), np.zeros(0, np.uint8))
        (reply,) = fake.get(keys.job_result, payload=JobResultMessage(
            job.job_id, job.attempt, "liar", res, 0, lease=job.lease).encode(), timeout=5)
        assert not ResultAck.decode(reply.ok.payload.to_bytes()).accepted
        st = farm.coordinator.status()
        (liar,) = [w for w in st.workers if w.worker_id == "liar"]
        assert liar.results_refused == 1 and "step" in liar.last_refusal
        assert st.results_refused == 1 and st.queue_length == 1 and st.jobs_accepted == 0
        # the liar asking again gets nothing (its request is held, then answered empty)
        fake.put(keys.heartbeat("liar"), WorkerHeartbeat(
            "liar", "nowhere", 1, 0.0, 0, WorkerState.IDLE).encode())
        (reply,) = fake.get(keys.job_next, payload=JobRequest("liar").encode(), timeout=5)
        assert JobOffer.decode(reply.ok.payload.to_bytes()).job is None
        # a real worker plans it
        wopts = WorkerOptions(flags=replace(ZenohFlags(), prefix=keys.prefix,
                                            connect=(farm.endpoint,)),
                              heartbeat_period=0.2)
        procs = start_workers(wopts, 1)
        t.join(timeout=60)
        assert not t.is_alive()
        (out,) = outcomes
        assert out.result is not None and out.result.solved
        assert out.job.attempt == 1
        assert not np.any(np.all(np.isclose(out.result.path, 1.2345), axis=1))
        assert farm.backend.verifier.checked == 2 and farm.backend.verifier.refused == 1
        assert len(threads) == 2 and all(t.startswith("verify") for t in threads), threads
    finally:
        stop_workers(procs)
        fake.close()
        farm.close()


def test_results_forged_under_a_real_worker_s_id_are_ignored_not_held_against_it(
        simple) -> None:
    """Issue 26, items 1 and 3: an attacker reads the busy worker's id and job from
    ``status`` and sends forged solved paths and fake failures under them; without the
    offer's lease token they are ignored (``results_ignored``), never verified, so the
    real worker is neither refused nor quarantined, and its own result is the outcome."""
    farm = make_farm(1)
    keys = farm.coordinator.keys
    attacker = open_session(ZenohFlags(connect=(farm.endpoint,), mode=ZenohMode.CLIENT))
    try:
        outcomes: list = []
        t = threading.Thread(target=lambda: outcomes.extend(
            farm.backend.solve_jobs(simple, [long_job(simple, 4.0)], lambda *a: None)))
        t.start()
        wait_until(lambda: any(w.current_job for w in farm.coordinator.status().workers),
                   30, "the worker to take the job")
        (w,) = farm.coordinator.status().workers
        path = np.array([simple.start.q, [1.2345] * 7, simple.start.q])
        forged = [MotionResult(MotionStatus.SOLVED, path, path_length(path), 1, 0.01,
                               np.zeros((0, 7)), np.zeros(0, np.uint8)),
                  MotionResult(MotionStatus.TIMEOUT, np.zeros((0, 7)), 0.0, 1, 0.01,
                               np.zeros((3, 7)), np.zeros(3, np.uint8))]
        for i in range(30):
            msg = JobResultMessage(w.current_job, 0, w.worker_id, forged[i % 2], 0,
                                   lease="0" * 32)
            (reply,) = attacker.get(keys.job_result, payload=msg.encode(), timeout=5)
            assert not ResultAck.decode(reply.ok.payload.to_bytes()).accepted
        t.join(timeout=60)
        (out,) = outcomes
        assert out.result.status is MotionStatus.TIMEOUT and out.result.iterations > 1
        st = farm.coordinator.status()
        (w,) = st.workers
        assert st.results_ignored >= 30 and st.results_refused == 0
        assert w.alive and not w.quarantined and w.results_refused == 0
        assert farm.backend.verifier.checked == 0
        assert all(o.result.solved for o in farm.backend.solve_jobs(
            simple, quick_jobs(simple, 2), lambda *a: None))
    finally:
        attacker.close()
        farm.close()


def test_a_hoarded_job_goes_to_a_real_worker_when_its_lease_runs_out(simple) -> None:
    """Issue 26, item 2, on a real farm: a fake worker that heartbeats, takes a job and
    never answers held the solve for as long as it stayed; now the lease (time limit +
    ``lease_grace``) runs out and a real worker plans the job while the hoarder still
    heartbeats."""
    farm = make_farm(0, lease_grace=1.0)
    keys = farm.coordinator.keys
    hoarder = open_session(ZenohFlags(connect=(farm.endpoint,), mode=ZenohMode.CLIENT))
    procs = []
    try:
        beat = threading.Event()

        def heartbeats() -> None:
            while not beat.wait(0.2):
                hoarder.put(keys.heartbeat("hoarder"), WorkerHeartbeat(
                    "hoarder", "nowhere", 1, 0.0, 0, WorkerState.BUSY).encode())

        threading.Thread(target=heartbeats, daemon=True).start()
        outcomes: list = []
        t = threading.Thread(target=lambda: outcomes.extend(
            farm.backend.solve_jobs(simple, quick_jobs(simple, 1, time_limit=1.0),
                                    lambda *a: None)))
        t.start()
        job = None
        while job is None:
            (reply,) = hoarder.get(keys.job_next, payload=JobRequest("hoarder").encode(),
                                   timeout=5)
            job = JobOffer.decode(reply.ok.payload.to_bytes()).job
        procs = start_workers(WorkerOptions(flags=replace(
            ZenohFlags(), prefix=keys.prefix, connect=(farm.endpoint,)),
            heartbeat_period=0.2), 1)
        t.join(timeout=90)
        assert not t.is_alive()
        (out,) = outcomes
        assert out.result.solved and out.job.attempt == 1
        st = farm.coordinator.status()
        assert farm.backend.book.leases_expired == 1
        assert next(w for w in st.workers if w.worker_id == "hoarder").alive
        beat.set()
    finally:
        stop_workers(procs)
        hoarder.close()
        farm.close()
