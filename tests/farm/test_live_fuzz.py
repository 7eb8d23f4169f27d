"""Item 5 of issue 12: 1,000 random payloads to every key of a live farm while it solves a
problem. The solve succeeds, the farm keeps serving, and each query that is not a valid
request gets an error reply (one reply per query, always)."""

from __future__ import annotations

import threading

import msgpack
import numpy as np
import pytest
import zenoh

from folifarm.client import FarmClient
from folifarm.shared import codec
from folifarm.shared.errors import MessageError
from folifarm.shared.messages import (
    CancelMessage,
    ErrorReply,
    FeedbackBatch,
    JobRequest,
    JobResultMessage,
    PlanRequest,
    WorkerHeartbeat,
)
from folifarm.shared.validation import ValidateRequest
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session

from .conftest import wait_until

pytestmark = pytest.mark.slow
N = 1000


def _random_value(rng: np.random.Generator, depth: int = 0):
    k = rng.integers(0, 9 if depth < 3 else 6)
    if k == 0:
        return None
    if k == 1:
        return bool(rng.integers(2))
    if k == 2:
        return int(rng.integers(-2**62, 2**62))
    if k == 3:
        return float(rng.choice([rng.normal(), np.inf, np.nan, -1e308]))
    if k == 4:
        return "".join(chr(c) for c in rng.integers(32, 0x2FF, rng.integers(0, 30)))
    if k == 5:
        return rng.bytes(int(rng.integers(0, 40)))
    if k == 6:
        return [_random_value(rng, depth + 1) for _ in range(rng.integers(0, 4))]
    if k == 7:
        return {"__nd__": [str(rng.choice(["<f8", "|u1", "<i8", "zz"])),
                           [int(x) for x in rng.integers(-1, 5, rng.integers(0, 3))],
                           rng.bytes(int(rng.integers(0, 64)))]}
    return {str(_random_value(rng, 3)): _random_value(rng, depth + 1)
            for _ in range(rng.integers(0, 4))}


def _payloads(rng: np.random.Generator, kind: str, fields: list[str]) -> list[bytes]:
    out = []
    for i in range(N):
        r = i % 4
        if r == 0:
            out.append(rng.bytes(int(rng.integers(0, 200))))
        elif r == 1:
            out.append(msgpack.packb(_random_value(rng)))
        elif r == 2:
            out.append(codec.pack(kind, _random_value(rng)))
        else:  # the right field names, random values
            out.append(codec.pack(kind, {f: _random_value(rng) for f in fields}))
    return out


def _decodes(cls, payload: bytes) -> bool:
    try:
        cls.decode(payload)
    except MessageError:
        return False
    return True


def _fields(cls) -> list[str]:
    import dataclasses

    return [f.name for f in dataclasses.fields(cls)]


def test_a_thousand_random_payloads_per_key_while_solving(farm) -> None:
    keys = farm.coordinator.keys
    rng = np.random.default_rng(12)
    plans: list = []
    fuzzing = threading.Event()
    fuzzing.set()

    def solve() -> None:  # solves one after the other for as long as the fuzzing lasts
        with FarmClient.connect(farm.endpoint, flags=ZenohFlags(prefix=keys.prefix)) as c:
            while fuzzing.is_set() or not plans:
                plans.append(c.solve("simple", planner="mtg", seed=len(plans), timeout=300))

    t = threading.Thread(target=solve)
    t.start()
    s = open_session(ZenohFlags(connect=(farm.endpoint,), mode=ZenohMode.CLIENT))
    try:
        queries = [(keys.plan, PlanRequest), (keys.job_next, JobRequest),
                   (keys.job_result, JobResultMessage), (keys.status, None),
                   (keys.problem("abc"), None),
                   # a worker's execution checks (served by the worker, not the coordinator)
                   (keys.validate(farm.backend.status().alive_workers[0].worker_id),
                    ValidateRequest)]
        for key, cls in queries:
            kind = cls.KIND if cls else "x"
            for payload in _payloads(rng, kind, _fields(cls) if cls else ["a"]):
                if not payload:
                    payload = b"\x00"  # status/problem with no payload are valid queries
                replies = list(s.get(key, payload=payload, timeout=10))
                assert len(replies) == 1, (key, payload[:40])
                (r,) = replies
                if r.ok is None:
                    ErrorReply.decode(r.err.payload.to_bytes())
                else:  # only a request that decodes may be served
                    assert cls is not None and _decodes(cls, payload), f"served bad {kind}"
        for key, cls in ((keys.feedback, FeedbackBatch), (keys.cancel, CancelMessage),
                         (keys.heartbeat("fuzz"), WorkerHeartbeat)):
            for payload in _payloads(rng, cls.KIND, _fields(cls)):
                # BLOCK: a put is never dropped by congestion, so each one reaches the farm
                s.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
    finally:
        fuzzing.clear()
        s.close()
    t.join(timeout=300)
    assert plans and all(p.success for p in plans)
    # puts are fire-and-forget: on a loaded machine the last ones are still being decoded
    wait_until(lambda: farm.backend.malformed > 3 * N, 60, "every bad put counted")
    st = farm.coordinator.status()
    assert len(st.alive_workers) >= 2 and farm.backend.malformed > 3 * N
