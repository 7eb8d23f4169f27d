"""Item 3 of issue 12 on real farms: bounded ids and strings, short error echoes, size
limits, payload-free queries, seed range, ghost workers forgotten, and the job of an owner
that never heartbeats requeued."""

from __future__ import annotations

import contextlib
import threading

import pytest

from folifarm.shared import codec
from folifarm.shared.errors import FolifarmError
from folifarm.shared.messages import (
    MAX_PROBLEM_BYTES,
    ErrorCode,
    ErrorReply,
    FarmStatus,
    JobOffer,
    JobRequest,
    WorkerHeartbeat,
    WorkerState,
)
from folifarm.shared.replies import MAX_ERROR_CHARS
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session

from .conftest import make_farm, quick_jobs, wait_until

pytestmark = pytest.mark.slow  # every test here starts worker processes


def _one_error(replies) -> ErrorReply:
    (r,) = list(replies)
    assert r.ok is None, "expected an error reply"
    return ErrorReply.decode(r.err.payload.to_bytes())


def _client(farm):
    return open_session(ZenohFlags(connect=(farm.endpoint,), mode=ZenohMode.CLIENT))


def test_bounded_fields_short_errors_and_payload_free_queries(farm) -> None:
    keys = farm.coordinator.keys
    s = _client(farm)
    try:
        huge = "w" * 1_000_000
        err = _one_error(s.get(keys.job_next, payload=codec.pack(
            "job_request", {"worker_id": huge}), timeout=5))
        assert err.code is ErrorCode.MALFORMED and "worker_id" in err.message
        assert len(err.message) <= MAX_ERROR_CHARS + 40
        # a long but valid-looking chunk is refused too (ids are at most 64 characters)
        err = _one_error(s.get(keys.job_next, payload=codec.pack(
            "job_request", {"worker_id": "w" * 65}), timeout=5))
        assert err.code is ErrorCode.MALFORMED
        st = FarmStatus.decode(next(iter(s.get(keys.status, timeout=5))).ok.payload.to_bytes())
        assert all(len(w.worker_id) <= 64 for w in st.workers)
        # a 10 MB problem name is not echoed back
        body = {"problem_name": "p" * 10_000_000, "problem_bytes": None,
                "planner": "mtg-repmap", "max_loops": 1, "time_limit": 1.0, "rho": 0.5,
                "seed": 0}
        err = _one_error(s.get(keys.plan, payload=codec.pack("plan_request", body),
                               timeout=10))
        assert err.code is ErrorCode.MALFORMED and len(err.message) <= MAX_ERROR_CHARS + 40
        # an unknown name within the bounds is echoed only as a prefix
        body["problem_name"] = "q" * 200
        err = _one_error(s.get(keys.plan, payload=codec.pack("plan_request", body),
                               timeout=10))
        assert err.code is ErrorCode.UNKNOWN_PROBLEM and "q" * 61 not in err.message
        # a problem larger than allowed
        body.update(problem_name=None, problem_bytes=b"\0" * (MAX_PROBLEM_BYTES + 1))
        err = _one_error(s.get(keys.plan, payload=codec.pack("plan_request", body),
                               timeout=30))
        assert err.code is ErrorCode.MALFORMED and "problem_bytes" in err.message
        assert "allowed" in err.message
        # the seed range
        body.update(problem_name="simple", problem_bytes=None, seed=2**63)
        err = _one_error(s.get(keys.plan, payload=codec.pack("plan_request", body),
                               timeout=10))
        assert err.code is ErrorCode.MALFORMED and "seed" in err.message
        # status and problem/<key> take no payload
        for key in (keys.status, keys.problem("abc")):
            err = _one_error(s.get(key, payload=b"x", timeout=5))
            assert err.code is ErrorCode.MALFORMED and "payload" in err.message
    finally:
        s.close()


def test_ghost_workers_expire_and_a_silent_owner_loses_its_job(simple) -> None:
    farm = make_farm(0, heartbeat_timeout=1.0, forget_workers_after=1.5)
    keys = farm.coordinator.keys
    s = _client(farm)
    try:
        s.put(keys.heartbeat("ghost"), WorkerHeartbeat(
            "ghost", "h", 1, 0.0, 0, WorkerState.IDLE).encode())
        wait_until(lambda: [w.worker_id for w in farm.coordinator.status().workers]
                   == ["ghost"], 5, "the ghost in status")
        wait_until(lambda: not farm.coordinator.status().workers, 10,
                   "the ghost forgotten")
        # a worker that never heartbeats (and declares no token) takes a job
        def solve() -> None:
            with contextlib.suppress(FolifarmError):  # the farm closes under the call
                farm.backend.solve_jobs(simple, quick_jobs(simple, 1), lambda *a: None)

        t = threading.Thread(target=solve, daemon=True)
        t.start()
        job = None
        while job is None:
            (r,) = s.get(keys.job_next, payload=JobRequest("silent").encode(), timeout=5)
            job = JobOffer.decode(r.ok.payload.to_bytes()).job
        assert farm.coordinator.status().running_jobs == 1
        wait_until(lambda: farm.coordinator.status().requeued == 1, 10,
                   "the silent owner's job requeued")
        st = farm.coordinator.status()
        assert st.queue_length == 1 and st.running_jobs == 0
        assert not st.workers[0].alive
    finally:
        s.close()
        farm.close()
