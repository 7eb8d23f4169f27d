"""``solve_jobs(cancel=)`` on real Zenoh (what speculative dispatch uses to stop the
losing sequences): once set, queued jobs are withdrawn and running ones cancelled; the
call returns within the cancel grace although its workers would take seconds."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from folifarm.bench.sim_workers import Replay, SimMode, SimOptions, run_sim_workers
from folifarm.shared.motion_job import MotionJob

from .conftest import wait_until
from .test_ingest_farm import _backend

pytestmark = pytest.mark.slow  # a real coordinator backend and simulated workers on Zenoh


def test_a_cancelled_call_returns_quickly_and_withdraws_its_queued_jobs(simple) -> None:
    backend, endpoint, prefix = _backend(cancel_grace=0.5)
    stop = threading.Event()
    opts = SimOptions(endpoint, prefix, SimMode.REPLAY, replay=Replay({}, default_seconds=4.0))
    t = threading.Thread(target=run_sim_workers, args=(opts, 1, stop), daemon=True)
    t.start()
    try:
        wait_until(lambda: len(backend.status().alive_workers) == 1, 60, "a sim worker")
        m, q = simple.start.manifold, simple.start.q
        jobs = [MotionJob(f"c{k}", simple.cache_key, m, q, q, np.zeros((0, 7)),
                          np.zeros((0, 7, 7)), 0.0, 4.0, k) for k in range(3)]
        cancel = threading.Event()
        threading.Timer(0.5, cancel.set).start()
        t0 = time.monotonic()
        out = backend.solve_jobs(simple, jobs, lambda *a: None, cancel=cancel)
        dt = time.monotonic() - t0
        assert dt < 2.5  # not the 4 s its running job takes, nor 12 s for all three
        # the running job stopped on the cancel; the queued ones were withdrawn
        assert [o.result.status.value if o.result else None for o in out] == [
            "cancelled", None, None]
        assert backend.status().queue_length == 0
    finally:
        stop.set()
        t.join(20)
        backend.close()
