"""Speculative dispatch through the coordinator service on real loopback Zenoh: a client
asks for it per request (``plan_request.speculative``), the coordinator's default applies
when it does not say, and a bad value is refused with ``malformed`` naming the field."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from folifarm.client import FarmClient
from folifarm.farm import Farm
from folifarm.shared import codec
from folifarm.shared.messages import ErrorCode, ErrorReply, PlanRequest
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session

from .conftest import make_farm


@pytest.fixture(scope="module")
def farm2() -> Iterator[Farm]:
    f = make_farm(2)
    yield f
    f.close()


def _client(farm: Farm) -> FarmClient:
    return FarmClient.connect(farm.endpoint, flags=ZenohFlags(prefix=farm.coordinator.keys.prefix))


@pytest.mark.slow
def test_a_request_chooses_speculative_dispatch_and_the_default_applies(farm2) -> None:
    coord = farm2.coordinator
    assert coord.speculative is True  # SolveOptions' one default
    base = coord.speculative_plans
    kw = dict(planner="mtg-repmap", max_loops=30, time_limit=2.0, seed=0, timeout=300)
    with _client(farm2) as c:
        on = c.request("simple", **kw)  # nil: the coordinator's default, on
        assert on.summary["speculative"] is True and on.success, on.summary
        assert coord.speculative_plans == base + 1
        off = c.request("simple", speculative=False, **kw)  # a client opts out
        assert off.summary["speculative"] is False and off.success, off.summary
        assert coord.speculative_plans == base + 1
        coord.speculative = False  # what `folifarm coordinator --no-speculative` gives
        try:
            dflt = c.request("simple", **kw)
            assert dflt.summary["speculative"] is False and coord.speculative_plans == base + 1
            spec = c.request("simple", speculative=True, **kw)  # a client opts in
            assert spec.summary["speculative"] is True and coord.speculative_plans == base + 2
        finally:
            coord.speculative = True


@pytest.mark.slow  # a 2-worker farm
def test_a_bad_speculative_value_is_refused(farm2) -> None:
    keys = farm2.coordinator.keys
    before = farm2.coordinator.speculative_plans
    s = open_session(ZenohFlags(connect=(farm2.endpoint,), mode=ZenohMode.CLIENT))
    try:
        for bad in ("yes", 1):
            body = {**PlanRequest("simple").to_wire(), "speculative": bad}
            replies = list(s.get(keys.plan, payload=codec.pack("plan_request", body),
                                 timeout=10))
            assert len(replies) == 1 and replies[0].ok is None
            err = ErrorReply.decode(replies[0].err.payload.to_bytes())
            assert err.code is ErrorCode.MALFORMED and "speculative" in err.message, err
    finally:
        s.close()
    assert farm2.coordinator.speculative_plans == before


def test_the_cli_flags_reach_the_request_and_the_default() -> None:
    from folifarm.cli import build_parser

    p = build_parser()
    solve = ["client", "solve", "simple", "--connect", "tcp/127.0.0.1:1"]
    assert p.parse_args(solve).speculative is None  # the coordinator's choice
    assert p.parse_args([*solve, "--speculative"]).speculative is True
    assert p.parse_args([*solve, "--no-speculative"]).speculative is False
    assert p.parse_args(["coordinator"]).speculative is True  # on unless --no-speculative
    assert p.parse_args(["coordinator", "--no-speculative"]).speculative is False
    assert p.parse_args(["up"]).speculative is True
    assert p.parse_args(["up", "--no-speculative"]).speculative is False
    paper = ["bench", "paper", "--out", "x"]
    assert p.parse_args(paper).speculative is False  # paper-faithful unless asked
    assert p.parse_args([*paper, "--speculative"]).speculative is True
