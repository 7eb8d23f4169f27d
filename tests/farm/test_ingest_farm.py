"""Feedback ingest on real Zenoh (issue 14): real workers stream counted feedback; a slow
consumer does not grow memory without bound and accounting stays exact (backpressure);
heartbeats survive a feedback flood; malformed and counted-but-wrong batches are counted
in the status and the farm keeps serving."""

from __future__ import annotations

import secrets
import threading
import time

import numpy as np
import pytest

from folifarm.bench.sim_workers import SimMode, SimOptions, SimProcess, run_sim_workers
from folifarm.coordinator.dispatch import DispatchOptions, ZenohBackend
from folifarm.coordinator.roadmap import load_default_roadmap
from folifarm.farm import free_port
from folifarm.shared.components import N_TAGS
from folifarm.shared.keys import Keys
from folifarm.shared.messages import FeedbackBatch
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session

from .conftest import FeedbackObserver, long_job, make_farm, quick_jobs, wait_until

pytestmark = pytest.mark.slow  # every test here starts worker processes


@pytest.fixture(scope="module")
def roadmap():
    return load_default_roadmap()


def test_real_workers_stream_counts_and_the_ledger_is_exact(simple, roadmap) -> None:
    farm = make_farm(2)
    obs = FeedbackObserver(farm)
    try:
        jobs = quick_jobs(simple, 2) + [long_job(simple, time_limit=1.0)]
        got: dict[str, np.ndarray] = {}
        raw: list[int] = []

        def on_counts(job: MotionJob, counts: np.ndarray) -> None:
            got[job.job_id] = got.get(job.job_id, 0) + counts

        out = farm.backend.solve_jobs(simple, jobs, lambda j, s, t: raw.append(len(t)),
                                      classifier=roadmap.components.model,
                                      on_counts=on_counts)
        assert all(o.result is not None for o in out) and not raw
        ledger = farm.backend.feedback_ledger()
        assert sum(int(c.sum()) for c in got.values()) == sum(e.n_samples for e in ledger)
        assert got["long"].shape == (roadmap.n_components, N_TAGS)
        assert int(got["long"].sum()) > 100  # a real constrained plan samples a lot
        wait_until(lambda: obs.batches, 5.0, "observed batches")
        assert farm.backend.status().samples_ingested == sum(e.n_samples for e in ledger)
    finally:
        obs.close()
        farm.close()


def _backend(**options):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"test-{secrets.token_hex(3)}"
    session = open_session(ZenohFlags(listen=(endpoint,), mode=ZenohMode.ROUTER,
                                      prefix=prefix))
    backend = ZenohBackend(session, Keys(prefix),
                           DispatchOptions(cancel_on_failure=False, **options),
                           owns_session=True)
    return backend, endpoint, prefix


def _sim(options: SimOptions, n: int):
    stop = threading.Event()
    box: list = []
    t = threading.Thread(target=lambda: box.extend(run_sim_workers(options, n, stop)),
                         daemon=True)
    t.start()
    return stop, t, box


def _jobs(simple, n: int, time_limit: float) -> list[MotionJob]:
    m, q = simple.start.manifold, simple.start.q
    return [MotionJob(f"s{k}", simple.cache_key, m, q, q, np.zeros((0, 7)),
                      np.zeros((0, 7, 7)), 0.0, time_limit, k) for k in range(n)]


@pytest.mark.slow
def test_slow_consumer_backpressure_bounds_raw_samples_and_keeps_accounting(simple) -> None:
    """Raw batches wait for a slow consumer: while the workers stream (before any result,
    which holds its attempt's samples anyway), what waits never exceeds the bound plus a
    batch, although the producers are far faster than the consumer."""
    bound, per_batch, per_job = 10_000, 2000, 100_000
    backend, endpoint, prefix = _backend(max_pending_samples=bound, heartbeat_timeout=2.0)
    stop, t, box = _sim(SimOptions(endpoint, prefix, SimMode.RAW, batch_samples=per_batch,
                                   stream_seconds=60.0, raw_samples_per_job=per_job), 3)
    peak_streaming = [0]
    watching = threading.Event()

    def watch() -> None:
        while not watching.is_set():
            if backend.book.jobs_accepted == 0:
                peak_streaming[0] = max(peak_streaming[0], backend._raw_pending)
            time.sleep(0.002)

    w = threading.Thread(target=watch, daemon=True)
    try:
        wait_until(lambda: len(backend.status().alive_workers) == 3, 60, "3 sim workers")
        seen = [0]

        def slow(job, samples, tags) -> None:
            time.sleep(0.01)  # ~0.2 M samples/s: far slower than the producers
            seen[0] += len(tags)

        w.start()
        out = backend.solve_jobs(simple, _jobs(simple, 3, 60.0), slow)
        watching.set()
        w.join()
        assert all(o.result is not None for o in out)
        assert 0 < peak_streaming[0] <= bound + per_batch
        ledger = backend.feedback_ledger()
        assert seen[0] == sum(e.n_samples for e in ledger) == 3 * per_job
        assert sum(e.n_samples for e in ledger if e.result_accepted) == sum(
            o.result.n_samples for o in out)
        assert backend.status().requeued == 0
    finally:
        watching.set()
        stop.set()
        t.join(20)
        backend.close()
    assert sum(w.samples_sent for w in box) == seen[0]


@pytest.mark.slow
def test_heartbeats_survive_a_counted_feedback_flood(simple, roadmap) -> None:
    """8 simulated workers (another process) stream counted feedback as fast as the
    coordinator takes it for 3 s, with a 1.5 s heartbeat timeout: nobody is declared gone,
    and every sample sent is counted exactly once."""
    backend, endpoint, prefix = _backend(heartbeat_timeout=1.5)
    sim = SimProcess(SimOptions(endpoint, prefix, SimMode.COUNTS, batch_samples=5000,
                                stream_seconds=3.0, heartbeat_period=0.3), 8)
    stats: dict = {}
    try:
        wait_until(lambda: len(backend.status().alive_workers) == 8, 60, "8 sim workers")
        total = [0]

        def on_counts(job, counts) -> None:
            total[0] += int(counts.sum())

        out = backend.solve_jobs(simple, _jobs(simple, 8, 10.0), lambda *a: None,
                                 classifier=roadmap.components.model, on_counts=on_counts)
        st = backend.status()
        assert all(o.result is not None for o in out)
        assert st.requeued == 0 and len(st.alive_workers) == 8  # no false requeues
        assert st.malformed == 0
        assert total[0] == sum(e.n_samples for e in backend.feedback_ledger()) > 0
        # a saturated coordinator loses batches in its ring (seq gaps), never samples
        assert st.batches_dropped == 0
    finally:
        stats = sim.stop()
        backend.close()
    assert stats["samples_sent"] == total[0]


def test_malformed_and_wrong_counted_batches_are_counted_not_fatal(simple, roadmap) -> None:
    import zenoh

    backend, endpoint, prefix = _backend()
    keys = Keys(prefix)
    stop, t, _ = _sim(SimOptions(endpoint, prefix, SimMode.COUNTS, stream_seconds=0.3), 1)
    s = open_session(ZenohFlags(connect=(endpoint,), mode=ZenohMode.CLIENT))
    try:
        wait_until(lambda: len(backend.status().alive_workers) == 1, 60, "a sim worker")
        pub = s.declare_publisher(keys.feedback, congestion_control=zenoh.CongestionControl.BLOCK)
        pub.put(b"\x00garbage")
        neg = FeedbackBatch("x", 0, 0, "w", np.zeros((0, 7)), np.zeros(0, np.uint8)).to_wire()
        neg["counts"] = {"components": 4, "rows": np.arange(4, dtype=np.int32),
                         "counts": -np.ones((4, N_TAGS), np.int64)}
        from folifarm.shared import codec

        pub.put(codec.pack("feedback", neg))  # negative counts
        pub.put(FeedbackBatch("nope", 0, 0, "w", np.zeros((0, 7)), np.zeros(0, np.uint8),
                              np.ones((4, N_TAGS), np.int64)).encode())  # unknown job
        wait_until(lambda: backend.status().malformed == 2, 10, "2 malformed counted")
        wait_until(lambda: backend.status().batches_dropped == 1, 10, "1 dropped")
        total = [0]
        out = backend.solve_jobs(simple, _jobs(simple, 2, 5.0), lambda *a: None,
                                 classifier=roadmap.components.model,
                                 on_counts=lambda j, c: total.__setitem__(0, total[0] + c.sum()))
        assert all(o.result is not None for o in out) and total[0] > 0
    finally:
        s.close()
        stop.set()
        t.join(20)
        backend.close()
