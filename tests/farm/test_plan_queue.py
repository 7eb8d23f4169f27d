"""Issue 26, item 4: the coordinator's plan queue is bounded. Requests beyond
``max_plans`` running and ``max_queued_plans`` waiting are answered ``busy`` at once,
``status`` shows the waiting ones and their bytes, and the counts return to zero."""

from __future__ import annotations

import secrets
import threading

import pytest

from folifarm.client import FarmClient, FarmError
from folifarm.coordinator.service import Coordinator
from folifarm.farm import free_port
from folifarm.shared.keys import Keys
from folifarm.shared.messages import ErrorCode, PlanRequest
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session

from .conftest import wait_until

pytestmark = pytest.mark.slow


def test_plans_beyond_the_queue_are_answered_busy(built_problems) -> None:
    built_problems("simple")
    ep, prefix = f"tcp/127.0.0.1:{free_port()}", f"q-{secrets.token_hex(3)}"
    session = open_session(ZenohFlags(listen=(ep,), mode=ZenohMode.ROUTER, prefix=prefix))
    # no workers: the one plan thread's request waits for them, two more wait in the queue
    coord = Coordinator(session, Keys(prefix), owns_session=True, max_plans=1,
                        max_queued_plans=2)
    client = FarmClient.connect(ep, flags=ZenohFlags(prefix=prefix))
    answers: list[object] = []

    def ask(seed: int) -> None:
        try:
            answers.append(client.solve("simple", planner="mtg", seed=seed, timeout=60))
        except FarmError as exc:
            answers.append(exc)

    threads = [threading.Thread(target=ask, args=(s,), daemon=True) for s in range(3)]
    try:
        for t in threads:
            t.start()
        wait_until(lambda: (len(coord.problems_in_flight()) == 1
                            and client.status().plans_queued == 2), 60, "1 planning, 2 queued")
        size = len(PlanRequest("simple", planner="mtg", seed=9).encode())
        st = client.status()
        assert st.plans_queued_bytes == pytest.approx(2 * size, abs=8)
        with pytest.raises(FarmError, match="plan queue is full") as e:
            client.solve("simple", planner="mtg", seed=9, timeout=30)
        assert e.value.code is ErrorCode.BUSY and coord.plans_refused_busy == 1
        assert answers == []  # the queued ones still wait
    finally:
        coord.close()
        for t in threads:
            t.join(30)
        client.close()
    assert coord.status().plans_queued == 0 and coord.status().plans_queued_bytes == 0
    # the queued requests were told the coordinator stopped (not left to time out)
    assert sum(isinstance(a, FarmError) and a.code is ErrorCode.SHUTTING_DOWN
               for a in answers) >= 2
