"""Keep local worker processes running: restart one that dies, with back-off.

:class:`Supervisor` holds ``count`` slots; :meth:`Supervisor.poll` (called from the main
thread every ~0.5 s by ``folifarm up`` and ``folifarm worker``) reaps a process that
exited (no ``<defunct>`` left) and starts a new one in its slot after a back-off that
doubles per quick death (``initial``, ``2·initial``, … up to ``maximum`` s) and is reset
once a process has lived ``stable_after`` s. The clock is injected for tests. Workers exit
on their own when the supervising process dies (:mod:`folifarm.workers.lifeline`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

log = logging.getLogger("folifarm.supervise")


@dataclass
class _Slot:
    process: Any | None
    started: float
    backoff: float
    restart_at: float | None = None


class Supervisor:
    """``start()`` returns a started process (``is_alive``/``join``/``exitcode``/``pid``)."""

    def __init__(self, start: Callable[[], Any], processes: list[Any], *,
                 initial: float = 1.0, maximum: float = 30.0, stable_after: float = 60.0,
                 clock: Callable[[], float] = time.monotonic, echo: bool = True) -> None:
        self._start, self._clock = start, clock
        #: also print each restart on stdout (``folifarm up``/``worker``); off where stdout
        #: is a command's result (an embedded farm under ``solve --json``): logged only
        self.echo = echo
        self.initial, self.maximum, self.stable_after = initial, maximum, stable_after
        now = clock()
        self._slots = [_Slot(p, now, initial) for p in processes]
        self.restarts = 0

    @property
    def processes(self) -> list[Any]:
        """The live processes (a slot waiting for its restart has none)."""
        return [s.process for s in self._slots if s.process is not None]

    def poll(self) -> None:
        """Reap dead processes, schedule and carry out restarts."""
        now = self._clock()
        for i, s in enumerate(self._slots):
            p = s.process
            if p is not None and not p.is_alive():
                p.join(0)
                lived = now - s.started
                s.backoff = self.initial if lived >= self.stable_after else s.backoff
                s.restart_at = now + s.backoff
                log.warning("worker %d (pid %s) exited with %s after %.1f s; restarting in "
                            "%.1f s", i, p.pid, p.exitcode, lived, s.backoff)
                if self.echo:
                    print(f"folifarm: worker {i} (pid {p.pid}) exited with {p.exitcode}; "
                          f"restarting in {s.backoff:.1f} s", flush=True)
                s.backoff = min(self.maximum, 2 * s.backoff)
                s.process = None
            if s.process is None and s.restart_at is not None and now >= s.restart_at:
                s.process, s.started, s.restart_at = self._start(), now, None
                self.restarts += 1
