"""The problems the farm's jobs refer to, served to workers on ``<p>/problem/<key>``.

A problem is keyed by **content**: the key is a hash of its serialised bytes, so two equal
problems share one key and two different ones never do. A problem that carries a
construction :attr:`~folifarm.shared.problem.Problem.cache_key` (a hash of what it was built
from) is serialised once; others are serialised on each registration. At most ``kept``
problems are held; the least recently used unpinned ones (no call running on them) go.
Not thread-safe: the adapter calls it under its lock.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

from folifarm.shared.keys import valid_chunk
from folifarm.shared.problem import Problem


def content_key(raw: bytes) -> str:
    """The problem key of serialised problem bytes (20 hex digits, a valid key chunk)."""
    key = hashlib.sha256(raw).hexdigest()[:20]
    assert valid_chunk(key)
    return key


class ProblemStore:
    def __init__(self, kept: int = 32) -> None:
        self.kept = kept
        self._raw: OrderedDict[str, bytes] = OrderedDict()
        self._by_build: dict[tuple[str, str], str] = {}
        self._pinned: dict[str, int] = {}

    def key_of(self, problem: Problem) -> tuple[str, bytes | None]:
        """The problem's key, and its bytes if they had to be computed (else ``None``)."""
        build = (problem.name, problem.cache_key)
        if problem.cache_key and build in self._by_build and self._by_build[build] in self._raw:
            return self._by_build[build], None
        raw = problem.to_bytes()
        return content_key(raw), raw

    def add(self, problem: Problem, key: str, raw: bytes | None) -> None:
        """Hold ``problem`` (as returned by :meth:`key_of`) and mark it most recently used."""
        if raw is not None:
            self._raw[key] = raw
            if problem.cache_key:
                self._by_build[(problem.name, problem.cache_key)] = key
        self._raw.move_to_end(key)
        for k in list(self._raw):
            if len(self._raw) <= self.kept:
                break
            if self._pinned.get(k, 0) == 0 and k != key:
                del self._raw[k]
        live = set(self._raw)
        self._by_build = {b: k for b, k in self._by_build.items() if k in live}

    def get(self, key: str) -> bytes | None:
        return self._raw.get(key)

    def pin(self, key: str) -> None:
        self._pinned[key] = self._pinned.get(key, 0) + 1

    def unpin(self, key: str) -> None:
        self._pinned[key] -= 1
        if self._pinned[key] == 0:
            del self._pinned[key]
