"""The workers as the coordinator sees them: heartbeats, liveliness, hung detection.

No Zenoh, no threads: every method takes the current time ``now`` (s, monotonic) from the
caller, so the rules are tested with a fake clock. A worker counts as **gone** when its
liveliness token disappears, or when it has sent heartbeats and then none for
``heartbeat_timeout`` s (a hung process keeps its token until its transport lease
expires). It counts as **alive** again on a heartbeat or a job request; a re-declared
token alone does not revive a worker whose heartbeats stopped (a resumed worker's session
re-declares it on reconnection, before its first heartbeat).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from folifarm.shared.messages import WorkerHeartbeat, WorkerStatus

log = logging.getLogger("folifarm.dispatch")


@dataclass
class WorkerInfo:
    """Mutable record of one worker (owned by a :class:`WorkerRegistry`). ``host``/``pid``
    are ``None`` until its first heartbeat; ``owned``: the job it holds (book's uid)."""

    worker_id: str
    host: str | None = None
    pid: int | None = None
    alive: bool = True
    jobs_done: int = 0
    load: float = 0.0
    last_heartbeat: float | None = None
    owned: str | None = None


class WorkerRegistry:
    """Every worker ever seen (gone ones too), by id."""

    def __init__(self, heartbeat_timeout: float) -> None:
        self.heartbeat_timeout = heartbeat_timeout
        self._workers: dict[str, WorkerInfo] = {}

    def get(self, worker_id: str) -> WorkerInfo:
        """The worker's record, created on first sight."""
        w = self._workers.get(worker_id)
        if w is None:
            w = self._workers[worker_id] = WorkerInfo(worker_id)
        return w

    def find(self, worker_id: str) -> WorkerInfo | None:
        return self._workers.get(worker_id)

    def mark_alive(self, w: WorkerInfo, why: str) -> None:
        """Count ``w`` as alive on evidence ``why`` (logged when it was counted gone)."""
        if not w.alive:
            log.info("worker %s is back (%s)", w.worker_id, why)
        w.alive = True

    def heartbeat(self, hb: WorkerHeartbeat, now: float) -> WorkerInfo:
        w = self.get(hb.worker_id)
        w.host, w.pid, w.load, w.jobs_done = hb.host, hb.pid, hb.load, hb.jobs_done
        w.last_heartbeat = now
        self.mark_alive(w, "heartbeat")
        return w

    def token(self, worker_id: str, present: bool, now: float) -> WorkerInfo:
        """A liveliness token appeared (``present``) or vanished."""
        w = self.get(worker_id)
        if not present:
            w.alive = False
        elif not self.heartbeats_missed(w, now):
            self.mark_alive(w, "liveliness token")
        return w

    def heartbeats_missed(self, w: WorkerInfo, now: float) -> bool:
        """Whether the worker has sent heartbeats and none for ``heartbeat_timeout`` s."""
        return w.last_heartbeat is not None and now - w.last_heartbeat > self.heartbeat_timeout

    def sweep_hung(self, now: float) -> list[WorkerInfo]:
        """Count the alive workers whose heartbeats stopped as gone; returns them."""
        hung = [w for w in self._workers.values()
                if w.alive and self.heartbeats_missed(w, now)]
        for w in hung:
            log.warning("worker %s missed its heartbeats: counted as gone", w.worker_id)
            w.alive = False
        return hung

    def can_take_job(self, worker_id: str) -> bool:
        w = self._workers.get(worker_id)
        return w is not None and w.alive and w.owned is None

    def status(self, now: float) -> tuple[WorkerStatus, ...]:
        """Every worker, sorted by id (``current_job`` ``None`` when idle)."""
        return tuple(
            WorkerStatus(w.worker_id, w.host, w.pid, w.alive, w.jobs_done, w.load, w.owned,
                         -1.0 if w.last_heartbeat is None else now - w.last_heartbeat)
            for w in sorted(self._workers.values(), key=lambda w: w.worker_id))
