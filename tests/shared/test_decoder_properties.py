"""Property tests (hypothesis) of every decoder of the wire protocol: whatever arrives —
random bytes, random msgpack values in the right envelope, a valid message with one field
replaced by a random value — decoding either returns a message of the right class or
raises :class:`MessageError`; nothing else escapes. Valid messages round-trip."""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from folifarm.shared import codec, messages
from folifarm.shared.errors import FolifarmError, MessageError
from folifarm.shared.messages import (
    CancelMessage,
    ErrorCode,
    ErrorReply,
    FeedbackBatch,
    JobOffer,
    JobRequest,
    JobResultMessage,
    PlanReply,
    PlanRequest,
    ResultAck,
    WorkerHeartbeat,
    WorkerState,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.problem import ManifoldRef, Problem
from folifarm.shared.wire import WireMessage

SENT = sorted((c for c in vars(messages).values()
               if isinstance(c, type) and issubclass(c, WireMessage) and c.KIND),
              key=lambda c: c.KIND)
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

_arrays = st.builds(
    lambda dt, shape, fill: np.full(shape, fill).astype(dt),
    st.sampled_from(["<f8", "<f4", "<i8", "|u1", "|b1"]),
    st.lists(st.integers(0, 4), min_size=0, max_size=3).map(tuple),
    st.integers(0, 9))
_scalars = (st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats()
            | st.text(max_size=40) | st.binary(max_size=40) | _arrays)
VALUES = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=10), inner, max_size=4),
                      max_leaves=12)


def _job() -> MotionJob:
    z = np.zeros(7)
    return MotionJob("coord-1.2", "abc", ManifoldRef(0, 1), z, z + 0.1, np.zeros((1, 7)),
                     np.eye(7)[None], 0.5, 2.0, 3)


def _result() -> MotionResult:
    return MotionResult(MotionStatus.SOLVED, np.zeros((2, 7)), 0.0, 3, 0.1,
                        np.ones((2, 7)), np.zeros(2, np.uint8))


EXAMPLES: dict[str, WireMessage] = {m.KIND: m for m in (
    ErrorReply(ErrorCode.MALFORMED, "x"), JobRequest("w1"), JobOffer(_job()),
    FeedbackBatch("j", 0, 0, "w1", np.ones((2, 7)), np.zeros(2, np.uint8)),
    JobResultMessage("j", 0, "w1", _result(), 1), ResultAck("j", 0, True),
    CancelMessage(("a", "b")), WorkerHeartbeat("w1", "h", 1, 0.1, 2, WorkerState.BUSY, "j"),
    PlanRequest(problem_name="simple"), PlanReply({"success": True}, {"a": [1]}),
    messages.FarmStatus("c", (messages.WorkerStatus("w", None, None, True, 0, 0.0, None,
                                                   -1.0),), 0, 0, (), 0, 0, 0),
    messages.ComponentModel(np.zeros((2, 7)), np.tile(np.eye(7), (2, 1, 1)), np.zeros(2),
                            np.zeros(2)),
)}


def test_every_sent_message_has_an_example() -> None:
    assert sorted(EXAMPLES) == [c.KIND for c in SENT]


def _decodes_or_refuses(cls: type, payload: bytes) -> None:
    try:
        msg = cls.decode(payload)
    except MessageError:
        return
    assert isinstance(msg, cls)


@pytest.mark.parametrize("cls", SENT, ids=lambda c: c.KIND)
@SETTINGS
@given(payload=st.binary(max_size=200))
def test_random_bytes(cls, payload) -> None:
    _decodes_or_refuses(cls, payload)


@pytest.mark.slow  # ~1-2 s a kind: 150 random msgpack trees with arrays
@pytest.mark.parametrize("cls", SENT, ids=lambda c: c.KIND)
@SETTINGS
@given(body=VALUES)
def test_random_bodies_in_the_right_envelope(cls, body) -> None:
    _decodes_or_refuses(cls, codec.pack(cls.KIND, body))


@pytest.mark.slow  # as above
@pytest.mark.parametrize("cls", SENT, ids=lambda c: c.KIND)
@SETTINGS
@given(data=st.data())
def test_one_field_replaced(cls, data) -> None:
    body = EXAMPLES[cls.KIND].to_wire()
    name = data.draw(st.sampled_from([f.name for f in dataclasses.fields(cls)]))
    body[name] = data.draw(VALUES)
    _decodes_or_refuses(cls, codec.pack(cls.KIND, body))


@pytest.mark.parametrize("cls", SENT, ids=lambda c: c.KIND)
def test_examples_round_trip(cls) -> None:
    msg = EXAMPLES[cls.KIND]
    again = cls.decode(msg.encode())
    assert again.encode() == msg.encode()


@SETTINGS
@given(body=VALUES)
def test_problem_decoder(body) -> None:
    with contextlib.suppress(FolifarmError):
        Problem.from_bytes(codec.pack("problem", body), allow_files=False)


@pytest.mark.slow  # as above, on a whole problem
@SETTINGS
@given(data=st.data())
def test_problem_with_one_field_replaced(data, built_problems) -> None:
    body = built_problems("simple").to_wire()
    name = data.draw(st.sampled_from(sorted(body)))
    body[name] = data.draw(VALUES)
    with contextlib.suppress(FolifarmError):
        Problem.from_bytes(codec.pack("problem", body), allow_files=False)
