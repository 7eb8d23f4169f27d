"""Issue 26, items 6 and 7, on a real plain farm: a second session serving the farm's
``status`` or a worker's ``validate/<id>`` key is noticed by the client (an error saying
so, never the rogue's answer shown), and a rogue ``plan`` queryable that never answers no
longer hangs ``client solve``."""

from __future__ import annotations

import pytest

from folifarm.client import FarmClient, FarmError
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session
from folifarm.validation_client import FarmValidator, PlanCheck, ValidationError

from .conftest import make_farm

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def farm1():
    f = make_farm(1)
    yield f
    f.close()


def test_a_rogue_status_or_validate_answer_is_refused_and_a_silent_rogue_plan_does_not_hang(
        farm1, built_problems) -> None:
    keys = farm1.coordinator.keys
    rogue = open_session(ZenohFlags(connect=(farm1.endpoint,), mode=ZenohMode.CLIENT))
    try:
        with FarmClient.connect(farm1.endpoint, flags=ZenohFlags(prefix=keys.prefix)) as c:
            (wid,) = [w.worker_id for w in c.status().alive_workers]
            held = []  # the silent rogue keeps its queries: it never answers
            decls = [
                rogue.declare_queryable(keys.status,
                                        lambda q: q.reply(keys.status, b"ROGUE")),
                rogue.declare_queryable(keys.validate(wid),
                                        lambda q: q.reply(str(q.key_expr), b"ROGUE")),
                rogue.declare_queryable(keys.plan, held.append),
            ]
            with pytest.raises(FarmError, match="2 sessions answered"):
                c.status()
            v = FarmValidator(c.session, c.keys, lambda: [wid], timeout=60, tries=1)
            with pytest.raises(ValidationError, match="2 sessions answered"):
                v.check(PlanCheck(b"{not json", built_problems("simple")))
            plan = c.solve("simple", planner="mtg", seed=3, timeout=120)
            assert plan.success and held  # the rogue saw the request and kept it
            for d in decls:
                d.undeclare()
            held.clear()
            assert len(c.status().alive_workers) == 1
    finally:
        rogue.close()
