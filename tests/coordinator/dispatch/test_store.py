"""The problem store: keyed by content, bounded, pinned problems kept."""

from __future__ import annotations

from folifarm.coordinator.dispatch import ProblemStore
from folifarm.coordinator.dispatch.store import content_key
from folifarm.shared.keys import valid_chunk


def test_keys_are_content_hashes() -> None:
    store = ProblemStore()
    a, b = store.add(b"problem a"), store.add(b"problem b")
    assert a != b and store.add(b"problem a") == a == content_key(b"problem a")
    assert valid_chunk(a) and store.get(a) == b"problem a" and store.get("nope") is None


def test_the_least_recently_used_unpinned_problems_go() -> None:
    store = ProblemStore(kept=2)
    pinned = store.add(b"p0")
    store.pin(pinned)
    k1 = store.add(b"p1")
    k2 = store.add(b"p2")
    assert store.get(pinned) is not None and store.get(k1) is None and store.get(k2)
    store.unpin(pinned)
    store.add(b"p3")
    assert store.get(pinned) is None
