"""Malformed payloads on every key the coordinator and the workers serve or subscribe to;
workers started before the coordinator; a coordinator restart without restarting workers."""

from __future__ import annotations

import secrets
import time

import msgpack
import pytest

from folifarm.client import FarmClient, FarmError
from folifarm.coordinator.service import Coordinator
from folifarm.farm import free_port
from folifarm.shared import codec
from folifarm.shared.messages import (
    ErrorCode,
    ErrorReply,
    JobResultMessage,
    PlanRequest,
    WorkerHeartbeat,
    WorkerState,
)
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session
from folifarm.workers.process import WorkerOptions, start_workers, stop_workers

from .conftest import quick_jobs, wait_until

pytestmark = pytest.mark.slow  # every test here starts worker processes

GARBAGE = [b"", b"\xc1\xff garbage", msgpack.packb([1, 2, 3]), codec.pack("other", {}),
           codec.encode({"schema": 99, "type": "job_request", "body": {}}),
           codec.pack("job_request", {"worker_id": "no/slash*"}),
           codec.pack("job_result", {"job_id": 1}), codec.pack("feedback", {"samples": 3}),
           codec.pack("heartbeat", {"worker_id": "x"}), codec.pack("cancel", {"job_ids": 5}),
           codec.pack("plan_request", {"problem_name": None, "problem_bytes": None})]


def _errors(replies) -> list:
    out = []
    for r in replies:
        assert r.ok is None, "a malformed request must be answered with an error"
        out.append(ErrorReply.decode(r.err.payload.to_bytes()))
    return out


def test_malformed_payloads_everywhere(farm, simple) -> None:
    keys = farm.coordinator.keys
    # every worker's pid (a worker counted before its first heartbeat has none yet: in
    # one CI run the set was {pid, None} and the comparison at the end failed)
    deadline = time.monotonic() + 30
    while not all(w.pid for w in farm.coordinator.status().alive_workers):
        assert time.monotonic() < deadline, "a worker never reported its pid"
        time.sleep(0.1)
    pids = {w.pid for w in farm.coordinator.status().alive_workers}
    assert None not in pids
    # a real result, to be replayed later as a stale one
    done = farm.backend.solve_jobs(simple, quick_jobs(simple, 2), lambda *a: None)
    s = open_session(ZenohFlags(connect=(farm.endpoint,), mode=ZenohMode.CLIENT))
    try:
        for payload in GARBAGE:
            for key in (keys.job_next, keys.job_result, keys.plan):
                errs = _errors(s.get(key, payload=payload, timeout=5))
                assert [e.code for e in errs] == [ErrorCode.MALFORMED], (key, payload)
            for key in (keys.feedback, keys.cancel, keys.heartbeat("intruder")):
                s.put(key, payload)
            # status and problems take no payload; an unknown problem is an error
            if not payload:
                (ok,) = s.get(keys.status, timeout=5)
                assert ok.ok is not None
                errs = _errors(s.get(keys.problem("nope"), timeout=5))
                assert [e.code for e in errs] == [ErrorCode.UNKNOWN_PROBLEM]
                continue
            for key in (keys.status, keys.problem("nope")):
                errs = _errors(s.get(key, payload=payload, timeout=5))
                assert [e.code for e in errs] == [ErrorCode.MALFORMED], (key, payload)
        # well-formed but wrong: stale result, unknown planner/problem, spoofed heartbeat
        res = JobResultMessage("coord-x.1", 0, "w", done[0].result, 1)
        replies = list(s.get(keys.job_result, payload=res.encode(), timeout=5))
        assert replies[0].ok is not None  # acknowledged, not accepted
        for req, code in ((PlanRequest("simple", planner="nope"), ErrorCode.UNKNOWN_PLANNER),
                          (PlanRequest("no-such-problem"), ErrorCode.UNKNOWN_PROBLEM),
                          (PlanRequest(problem_bytes=b"junk"), ErrorCode.MALFORMED)):
            errs = _errors(s.get(keys.plan, payload=req.encode(), timeout=30))
            assert [e.code for e in errs] == [code]
        hb = WorkerHeartbeat("someone-else", "h", 1, 0.0, 0, WorkerState.IDLE)
        s.put(keys.heartbeat("intruder"), hb.encode())  # key and body disagree: dropped
    finally:
        s.close()
    # everyone survived and keeps serving: the same worker processes plan new jobs
    outcomes = farm.backend.solve_jobs(simple, quick_jobs(simple, 6), lambda *a: None)
    assert all(o.result.solved for o in outcomes)
    st = farm.coordinator.status()
    assert {w.pid for w in st.alive_workers} == pids
    assert "someone-else" not in {w.worker_id for w in st.workers}
    assert farm.backend.malformed > 0
    with FarmClient.connect(farm.endpoint, flags=ZenohFlags(prefix=keys.prefix)) as c:
        assert len(c.status().alive_workers) == 2
        with pytest.raises(FarmError):
            c.solve("simple", planner="nope")


def test_workers_before_coordinator_and_restart(simple) -> None:
    """Workers wait for a coordinator that is not up yet, and survive its restart."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"test-{secrets.token_hex(3)}"
    procs = start_workers(WorkerOptions(flags=ZenohFlags(connect=(ep,), prefix=prefix),
                                        heartbeat_period=0.2), 1)
    try:
        from folifarm.shared.keys import Keys

        for _round in range(2):  # first start, then a restart on the same endpoint
            session = open_session(ZenohFlags(listen=(ep,), mode=ZenohMode.ROUTER))
            coord = Coordinator(session, Keys(prefix), owns_session=True)
            try:
                wait_until(lambda c=coord: len(c.status().alive_workers) == 1, 60, "worker")
                outcomes = coord.backend.solve_jobs(simple, quick_jobs(simple, 3),
                                                    lambda *a: None)
                assert all(o.result.solved for o in outcomes)
            finally:
                coord.close()
        assert all(p.is_alive() for p in procs)
    finally:
        stop_workers(procs)
