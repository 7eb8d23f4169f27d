"""Farm protocol: keys and message round trips; malformed payloads raise MessageError."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from folifarm.shared import codec
from folifarm.shared.errors import MessageError
from folifarm.shared.keys import Keys, valid_chunk
from folifarm.shared.messages import (
    CancelMessage,
    ErrorCode,
    ErrorReply,
    FarmStatus,
    FeedbackBatch,
    JobOffer,
    JobRequest,
    JobResultMessage,
    PlanReply,
    PlanRequest,
    ProblemInFlight,
    ResultAck,
    WorkerHeartbeat,
    WorkerState,
    WorkerStatus,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.problem import ManifoldRef


def _job() -> MotionJob:
    return MotionJob("j1", "abc", ManifoldRef(1, 3), np.zeros(7), np.ones(7),
                     np.zeros((2, 7)), np.tile(np.eye(7), (2, 1, 1)), 0.5, 1.5, 7, 2)


def _result() -> MotionResult:
    return MotionResult(MotionStatus.SOLVED, np.zeros((3, 7)), 1.0, 4, 0.1,
                        np.arange(14.0).reshape(2, 7), np.array([0, 3], np.uint8), "")


def _messages() -> list:
    return [
        ErrorReply(ErrorCode.MALFORMED, "bad"),
        JobRequest("w-1"),
        JobOffer(None), JobOffer(_job()),
        FeedbackBatch("j1", 2, 0, "w-1", np.zeros((3, 7)), np.zeros(3, np.uint8)),
        JobResultMessage("j1", 2, "w-1", _result(), 1),
        ResultAck("j1", 2, True),
        CancelMessage(("a", "b")),
        WorkerHeartbeat("w-1", "host", 12, 0.5, 3, WorkerState.BUSY, "j1"),
        FarmStatus("c", (WorkerStatus("w-1", "h", 1, True, 2, 0.1, "", 0.2),), 1, 0,
                   (ProblemInFlight("r", "simple", "mtg", 1.0),), 3, 0, 1),
        PlanRequest(problem_name="simple"), PlanRequest(problem_bytes=b"xyz", seed=3),
        PlanReply({"success": True}, {"tasks": []}),
    ]


@pytest.mark.parametrize("msg", _messages(), ids=lambda m: type(m).__name__)
def test_round_trip(msg) -> None:
    back = type(msg).decode(msg.encode())
    assert type(back) is type(msg)
    assert codec.encode(back.to_wire()) == codec.encode(msg.to_wire())


@pytest.mark.parametrize("cls", sorted({type(m) for m in _messages()}, key=lambda c: c.KIND),
                         ids=lambda c: c.__name__)
@pytest.mark.parametrize("payload", [
    b"", b"\xff\x00garbage", msgpack.packb([1, 2]), codec.pack("other", {}),
    codec.encode({"schema": 99, "type": "job_request", "body": {}}),
    codec.pack("job_request", {"worker_id": 5}),
], ids=["empty", "garbage", "list", "wrong-kind", "schema", "mistyped"])
def test_malformed_raises_message_error(cls, payload: bytes) -> None:
    with pytest.raises(MessageError):
        cls.decode(payload)


def test_field_validation() -> None:
    with pytest.raises(MessageError):  # tags and samples of different length
        FeedbackBatch.decode(codec.pack("feedback", {
            "job_id": "j", "attempt": 0, "seq": 0, "worker_id": "w",
            "samples": np.zeros((2, 7)), "tags": np.zeros(3, np.uint8)}))
    with pytest.raises(MessageError):  # unknown tag value
        FeedbackBatch.decode(codec.pack("feedback", {
            "job_id": "j", "attempt": 0, "seq": 0, "worker_id": "w",
            "samples": np.zeros((1, 7)), "tags": np.array([9], np.uint8)}))
    with pytest.raises(MessageError):
        PlanRequest(problem_name="a", problem_bytes=b"b")
    with pytest.raises(MessageError):
        PlanRequest.decode(codec.pack("plan_request", {**PlanRequest("simple").to_wire(),
                                                       "rho": 3.0}))
    with pytest.raises(MessageError):  # a NaN start inside an offered job
        JobOffer.decode(codec.pack("job_offer", {"job": {**_job().to_wire(),
                                                         "start": np.full(7, np.nan)}}))


@pytest.mark.parametrize("edit,why", [
    ({"rho": 0.8, "means": np.zeros((0, 7)), "choleskys": np.zeros((0, 7, 7))},
     "needs at least one Gaussian"),  # rho > 0, empty distribution list
    ({"rho": 0.8, "means": np.zeros((1, 7)), "choleskys": np.zeros((1, 7, 7))},
     "diagonal entry <= 0"),  # a singular factor
    ({"rho": 0.8, "means": np.zeros((2, 7)),
      "choleskys": np.stack([np.eye(7), -np.eye(7)])}, "factor 1"),
], ids=["no-gaussians", "singular", "negative-diagonal"])
def test_a_poison_job_is_refused_before_it_reaches_a_planner(edit, why) -> None:
    """Issue 25, item 2: jobs that made the worker's sampler raise (and killed worker after
    worker) are malformed messages now."""
    with pytest.raises(MessageError, match=why):
        JobOffer.decode(codec.pack("job_offer", {"job": {**_job().to_wire(), **edit}}))


def test_keys() -> None:
    k = Keys("lab/farm")
    assert k.job_next == "lab/farm/jobs/next"
    assert k.worker_id_of(k.worker_alive("w-1")) == "w-1"
    assert k.worker_id_of(k.heartbeat("w-1")) == "w-1"
    assert k.worker_id_of("lab/farm/plan") is None
    assert valid_chunk("abc-1.2_x") and not valid_chunk("a/b") and not valid_chunk("a*")
    for bad in ("", "a//b", "a*", "$x"):
        with pytest.raises(ValueError):
            Keys(bad)
    with pytest.raises(ValueError):
        k.problem("x/y")


@pytest.mark.parametrize("field,value", [
    ("seed", "7"), ("attempt", True), ("rho", "0.5"), ("manifold", [1.0, 3]),
    ("start", [0.0] * 7), ("choleskys", np.zeros((2, 7))), ("job_id", 3),
])
def test_a_job_is_decoded_as_strictly_as_every_other_message(field, value) -> None:
    body = {"job": {**_job().to_wire(), field: value}}
    with pytest.raises(MessageError, match=field):
        JobOffer.decode(codec.pack("job_offer", body))


@pytest.mark.parametrize("field,value", [
    ("status", "exploded"), ("iterations", 1.5), ("path", np.zeros(7)),
    ("planning_seconds", float("nan")), ("tags", np.array([0], np.uint8)),
])
def test_a_result_is_validated(field, value) -> None:
    body = {**JobResultMessage("j", 0, "w", _result(), 0).to_wire()}
    body["result"] = {**body["result"], field: value}
    with pytest.raises(MessageError):
        JobResultMessage.decode(codec.pack("job_result", body))
