"""The execution-check messages (``shared/validation.py``): strict decoding with the field
named, round trips, and ``docs/protocol.md`` naming exactly their fields."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from folifarm.shared import codec
from folifarm.shared.errors import MessageError
from folifarm.shared.keys import Keys
from folifarm.shared.validation import (
    Check,
    ContactEvent,
    ExecutionReport,
    Failure,
    ValidateReply,
    ValidateRequest,
    ValidationLimits,
)

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def _report(executed: bool = False) -> ExecutionReport:
    fails = () if executed else (Failure(Check.TILT, 31.0, 7.7, 2, 1.5, "cup tilted"),)
    return ExecutionReport(executed, 0.01, 31.0, 0.004,
                           (ContactEvent(0, 0.2, "panda_link7", "table", 3, 0.1, 0.002),),
                           4.4, 4.9, 1.0, 0.006, fails, (0.0, 1.2))


def test_request_and_reply_round_trip() -> None:
    req = ValidateRequest("r1", b'{"tasks": []}', ValidationLimits(3.0), problem_key="k1")
    back = ValidateRequest.decode(req.encode())
    assert back == req
    reply = ValidateReply("r1", "w-1", "simple", _report())
    again = ValidateReply.decode(reply.encode())
    assert again == reply and again.report.failures[0].check is Check.TILT
    assert again.report.to_json_dict()["failures"][0]["check"] == "max_object_tilt_deg"


def test_exactly_one_problem_source() -> None:
    for kw in ({}, {"problem_key": "k", "problem_bytes": b"p"}):
        body = {**ValidateRequest("r", b"{}", problem_key="k").to_wire(), **{
            "problem_key": kw.get("problem_key"), "problem_bytes": kw.get("problem_bytes")}}
        with pytest.raises(MessageError, match="exactly one"):
            ValidateRequest.decode(codec.pack("validate_request", body))


@pytest.mark.parametrize(("name", "value"), [("tilt_margin_deg", -1.0),
                                             ("max_final_error_m", 0.0),
                                             ("velocity_scale", 1.5),
                                             ("acceleration_scale", 0.0)])
def test_bad_limits_are_malformed_and_named(name: str, value: float) -> None:
    body = ValidateRequest("r", b"{}", problem_key="k").to_wire()
    body["limits"] = {**body["limits"], name: value}
    with pytest.raises(MessageError, match=name):
        ValidateRequest.decode(codec.pack("validate_request", body))


def test_a_report_that_contradicts_itself_is_malformed() -> None:
    body = ValidateReply("r", "w", "simple", _report()).to_wire()
    body["report"]["executed"] = True  # but it lists a failure
    with pytest.raises(MessageError, match="executed"):
        ValidateReply.decode(codec.pack("validate_reply", body))


def test_validate_key_is_per_worker() -> None:
    keys = Keys("farm/a")
    assert keys.validate("w-1") == "farm/a/validate/w-1"
    with pytest.raises(ValueError, match="worker id"):
        keys.validate("w/*")


def test_the_protocol_doc_names_their_fields() -> None:
    sections: dict[str, list[str]] = {}
    current = None
    for line in DOC.read_text().splitlines():
        m = re.match(r"^### message `([a-z_]+)`", line)
        if m:
            current = sections.setdefault(m[1], [])
        elif line.startswith("#"):
            current = None
        elif current is not None and (f := re.match(r"^\| `([a-z_]+)` \|", line)):
            current.append(f[1])
    for cls in (ValidateRequest, ValidateReply):
        assert sections[cls.KIND] == [f.name for f in dataclasses.fields(cls)]
    assert "`<p>/validate/<worker id>`" in DOC.read_text()
