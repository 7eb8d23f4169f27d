"""A thread-safe, append-only log of tagged samples (configurations in rad, one
:class:`~folifarm.shared.tags.SampleTag` each), written by one planning call and read,
while it runs, by whoever streams its samples (the farm worker's feedback thread).

Readers take consecutive slices (:meth:`SampleLog.since`): the concatenation of what they
read is, in order, what the planner appended, so streamed batches are slices of the
result's ``samples``/``tags``.
"""

from __future__ import annotations

import threading

import numpy as np
from numpy.typing import NDArray


class SampleLog:
    """Samples of ``dof`` joints, appended by the planner, read from any thread."""

    def __init__(self, dof: int) -> None:
        self.dof = dof
        self._lock = threading.Lock()
        self._q: list[NDArray[np.float64]] = []
        self._t: list[int] = []

    def append(self, q: NDArray[np.float64], tag: int) -> None:
        with self._lock:
            self._q.append(q)
            self._t.append(int(tag))

    def extend(self, Q: NDArray[np.float64], tags: list[int]) -> None:
        """Append the rows of ``Q`` with their tags, in order (one lock)."""
        with self._lock:
            self._q.extend(Q)
            self._t.extend(int(t) for t in tags)

    def __len__(self) -> int:
        with self._lock:
            return len(self._t)

    def since(self, start: int, limit: int | None = None
              ) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
        """Samples ``start .. start + limit`` (fewer if fewer were appended), as arrays
        ``[m, dof]`` float64 and ``[m]`` uint8."""
        with self._lock:
            stop = len(self._t) if limit is None else min(len(self._t), start + limit)
            q = self._q[start:stop]
            t = self._t[start:stop]
        samples = np.array(q, dtype=np.float64).reshape(-1, self.dof) if q else \
            np.empty((0, self.dof))
        return samples, np.asarray(t, dtype=np.uint8)

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
        """Every sample so far."""
        return self.since(0)
