"""``plan_request.speculative``: an optional bool (absent or nil = the coordinator's
default); anything else is refused naming the field."""

from __future__ import annotations

import pytest

from folifarm.shared import codec
from folifarm.shared.errors import MessageError
from folifarm.shared.messages import PlanRequest


def test_speculative_round_trips_and_is_optional() -> None:
    for value in (True, False, None):
        req = PlanRequest("simple", speculative=value)
        assert PlanRequest.decode(req.encode()).speculative is value
    body = PlanRequest("simple").to_wire()
    del body["speculative"]  # an older client
    assert PlanRequest.decode(codec.pack("plan_request", body)).speculative is None


@pytest.mark.parametrize("bad", ["yes", 1, 0, 1.0, [True], {}])
def test_a_speculative_that_is_not_a_bool_is_refused(bad) -> None:
    body = {**PlanRequest("simple").to_wire(), "speculative": bad}
    with pytest.raises(MessageError, match="speculative"):
        PlanRequest.decode(codec.pack("plan_request", body))
    with pytest.raises(MessageError, match="speculative"):
        PlanRequest("simple", speculative=bad)
