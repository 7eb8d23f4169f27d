"""The coordinator service's once-only loads: concurrent first requests build a problem
once, a failed load is retried, nobody waits under a lock another caller needs."""

from __future__ import annotations

import threading

import pytest

from folifarm.coordinator.service import LoadOnce


def test_concurrent_first_callers_share_one_load() -> None:
    once = LoadOnce()
    started, release = threading.Event(), threading.Event()
    calls: list[int] = []

    def load() -> str:
        calls.append(1)
        started.set()
        release.wait(5)
        return "problem"

    got: list[str] = []
    threads = [threading.Thread(target=lambda: got.append(once.get("p", load)))
               for _ in range(4)]
    for t in threads:
        t.start()
    assert started.wait(5)
    assert once.get("other", lambda: "x") == "x"  # another key is not blocked meanwhile
    release.set()
    for t in threads:
        t.join(5)
    assert got == ["problem"] * 4 and len(calls) == 1


def test_a_failed_load_is_retried() -> None:
    once = LoadOnce()

    def boom() -> str:
        raise ValueError("broken file")

    with pytest.raises(ValueError, match="broken"):
        once.get("p", boom)
    assert once.get("p", lambda: "ok") == "ok"
