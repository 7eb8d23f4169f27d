"""``docs/protocol.md`` and the code say the same thing: every message and map the doc
names exists with exactly the doc's fields and round-trips, and every message the code
sends is in the doc."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from folifarm.shared import codec, messages
from folifarm.shared.errors import MessageError
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.problem import ManifoldRef
from folifarm.shared.wire import WireMessage

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
MAPS = {c.__name__: c for c in (MotionJob, MotionResult, messages.WorkerStatus,
                                messages.ProblemInFlight)}
SENT = {c.KIND: c for c in vars(messages).values()
        if isinstance(c, type) and issubclass(c, WireMessage) and c.KIND}


def _sections() -> dict[tuple[str, str], list[str]]:
    """``(message|map, name) -> [field, ...]`` from the doc's ``### message `x``` and
    ``### map `X``` sections (their tables' first column)."""
    out: dict[tuple[str, str], list[str]] = {}
    current = None
    for line in DOC.read_text().splitlines():
        m = re.match(r"^### (message|map) `([A-Za-z_]+)`", line)
        if m:
            current = out.setdefault((m[1], m[2]), [])
            continue
        if line.startswith("#"):
            current = None
        elif current is not None:
            f = re.match(r"^\| `([a-z_]+)` \|", line)
            if f:
                current.append(f[1])
    return out


def _example(cls: type) -> WireMessage:
    z = np.zeros((2, 7))
    res = MotionResult(MotionStatus.TIMEOUT, np.zeros((0, 7)), 0.0, 3, 0.1, z,
                       np.array([0, 2], np.uint8), "timeout")
    job = MotionJob("j", "k", ManifoldRef(1, 2), z[0], z[1], z, np.tile(np.eye(7), (2, 1, 1)),
                    0.5, 1.0, 2**63 - 1, 1)
    ws = messages.WorkerStatus("w", None, None, True, 0, 0.0, None, -1.0)
    examples = {
        messages.ErrorReply: messages.ErrorReply(messages.ErrorCode.PLAN_FAILED, "x"),
        messages.JobRequest: messages.JobRequest("w"),
        messages.JobOffer: messages.JobOffer(job),
        messages.FeedbackBatch: messages.FeedbackBatch("j", 1, 0, "w", z, res.tags),
        messages.JobResultMessage: messages.JobResultMessage("j", 1, "w", res, 1),
        messages.ResultAck: messages.ResultAck("j", 1, False),
        messages.CancelMessage: messages.CancelMessage(("j",)),
        messages.WorkerHeartbeat: messages.WorkerHeartbeat(
            "w", "h", 3, 0.2, 1, messages.WorkerState.IDLE, None),
        messages.FarmStatus: messages.FarmStatus(
            "c", (ws,), 0, 0, (messages.ProblemInFlight("r", "p", "mtg", 1.0),), 0, 0, 0),
        messages.PlanRequest: messages.PlanRequest(problem_bytes=b"p", seed=5),
        messages.PlanReply: messages.PlanReply({"success": False}, {"tasks": []}),
        messages.ComponentModel: messages.ComponentModel(
            z, np.tile(np.eye(7), (2, 1, 1)), np.zeros(2), np.zeros(2)),
    }
    return examples[cls]


def test_the_doc_names_every_message_the_code_sends_and_nothing_else() -> None:
    documented = {name for kind, name in _sections() if kind == "message"}
    assert documented - {"problem"} == set(SENT)
    assert {name for kind, name in _sections() if kind == "map"} == set(MAPS)
    assert "JobIdle" not in DOC.read_text()


@pytest.mark.parametrize("kind", sorted(SENT))
def test_each_documented_message_has_the_doc_fields_and_round_trips(kind: str) -> None:
    cls = SENT[kind]
    fields = [f.name for f in dataclasses.fields(cls)]
    assert _sections()[("message", kind)] == fields
    msg = _example(cls)
    back = cls.decode(msg.encode())
    assert codec.encode(back.to_wire()) == codec.encode(msg.to_wire())


@pytest.mark.parametrize("name", sorted(MAPS))
def test_each_documented_map_has_the_doc_fields(name: str) -> None:
    assert _sections()[("map", name)] == [f.name for f in dataclasses.fields(MAPS[name])]


def test_an_idle_worker_entry_carries_nil_not_placeholders() -> None:
    body = codec.unpack(_example(messages.FarmStatus).encode(), "status")
    (w,) = body["workers"]
    assert w["host"] is None and w["pid"] is None and w["current_job"] is None


@pytest.mark.parametrize("seed", [-1, 2**63])
def test_a_seed_outside_the_documented_range_is_malformed(seed: int) -> None:
    body = {**messages.PlanRequest(problem_name="simple").to_wire(), "seed": seed}
    with pytest.raises(MessageError, match="seed"):
        messages.PlanRequest.decode(codec.pack("plan_request", body))
