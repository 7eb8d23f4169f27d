"""The problems the farm's jobs refer to, served to workers on ``<p>/problem/<key>``.

A problem is keyed by **content**: the key is a hash of its serialised bytes, so two equal
problems share one key and two different ones never do (whatever their names or the
object they are). Serialising costs about 1 ms (``simple``) to 13 ms (``crossing``) per
registration, once per call of ``solve_jobs``, next to seconds of planning. At most ``kept``
problems are held; the least recently used unpinned ones (no call running on them) go.
Not thread-safe: the adapter calls it under its lock.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

from folifarm.shared.keys import valid_chunk


def content_key(raw: bytes) -> str:
    """The problem key of serialised problem bytes (20 hex digits, a valid key chunk)."""
    key = hashlib.sha256(raw).hexdigest()[:20]
    assert valid_chunk(key)
    return key


class ProblemStore:
    def __init__(self, kept: int = 32) -> None:
        self.kept = kept
        self._raw: OrderedDict[str, bytes] = OrderedDict()
        self._pinned: dict[str, int] = {}

    def add(self, raw: bytes) -> str:
        """Hold the serialised problem ``raw``, mark it most recently used; its key."""
        key = content_key(raw)
        self._raw[key] = raw
        self._raw.move_to_end(key)
        for k in list(self._raw):
            if len(self._raw) <= self.kept:
                break
            if self._pinned.get(k, 0) == 0 and k != key:
                del self._raw[k]
        return key

    def get(self, key: str) -> bytes | None:
        return self._raw.get(key)

    def pin(self, key: str) -> None:
        self._pinned[key] = self._pinned.get(key, 0) + 1

    def unpin(self, key: str) -> None:
        self._pinned[key] -= 1
        if self._pinned[key] == 0:
            del self._pinned[key]
