"""The workers as the coordinator sees them: heartbeats, liveliness, hung detection.

No Zenoh, no threads: every method takes the current time ``now`` (s, monotonic) from the
caller, so the rules are tested with a fake clock. A worker counts as **gone** when its
liveliness token disappears, or when no heartbeat came for ``heartbeat_timeout`` s
(counted from its last heartbeat, or from when it was first seen if it never sent one: a
worker that never heartbeats loses its job too; a hung process keeps its token until its
transport lease expires). It counts as **alive** again on a heartbeat or a job
request; a re-declared token alone does not revive a worker whose heartbeats stopped (a
resumed worker's session re-declares it on reconnection, before its first heartbeat), and
a heartbeat does not revive a worker whose token is gone (heartbeats are drained from a
ring every 0.1 s, so one sent just before a process died can be read after its token
vanished).

At most ``max_workers`` are tracked (a new id beyond is not registered); a gone worker
holding no job and silent for ``forget_after`` s is forgotten (:meth:`expire`), so that
status stays bounded.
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
    first_seen: float = 0.0
    last_seen: float = 0.0
    results_rejected: int = 0
    last_refusal: str = ""
    quarantined: bool = False
    quarantined_at: float = 0.0
    last_activity: float | None = None  # last accepted feedback batch (as good as a beat)
    token_gone: bool = False  # its liveliness token vanished (and has not come back)


class WorkerRegistry:
    """Every worker ever seen (gone ones too), by id."""

    def __init__(self, heartbeat_timeout: float, max_workers: int = 1024) -> None:
        self.heartbeat_timeout = heartbeat_timeout
        self.max_workers = max_workers
        self._workers: dict[str, WorkerInfo] = {}

    def get(self, worker_id: str, now: float) -> WorkerInfo | None:
        """The worker's record, created on first sight (``None``: the registry is full);
        its ``last_seen`` set to ``now``."""
        w = self._workers.get(worker_id)
        if w is None:
            if len(self._workers) >= self.max_workers and not self._evict_stale(now):
                log.warning("worker registry full (%d): %s not registered",
                            self.max_workers, worker_id[:40])
                return None
            w = self._workers[worker_id] = WorkerInfo(worker_id, first_seen=now)
        w.last_seen = now
        return w

    def _evict_stale(self, now: float) -> bool:
        """Make room in a full registry: forget the entry seen longest ago among those
        holding no job and silent for ``heartbeat_timeout`` s (ids sent once by a flood of
        fake workers go first; issue 26: 1,100 of them kept restarted real workers out for
        ~60 s). ``False`` when every entry is active or holds a job."""
        stale = [w for w in self._workers.values()
                 if w.owned is None and now - w.last_seen > self.heartbeat_timeout]
        if not stale:
            return False
        del self._workers[min(stale, key=lambda w: w.last_seen).worker_id]
        return True

    def workers(self) -> list[WorkerInfo]:
        return list(self._workers.values())

    def __len__(self) -> int:
        return len(self._workers)

    def find(self, worker_id: str) -> WorkerInfo | None:
        return self._workers.get(worker_id)

    def mark_alive(self, w: WorkerInfo, why: str) -> None:
        """Count ``w`` as alive on evidence ``why`` (logged when it was counted gone)."""
        if not w.alive:
            log.info("worker %s is back (%s)", w.worker_id, why)
        w.alive = True

    def heartbeat(self, hb: WorkerHeartbeat, now: float) -> WorkerInfo | None:
        w = self.get(hb.worker_id, now)
        if w is None:
            return None
        w.host, w.pid, w.load, w.jobs_done = hb.host, hb.pid, hb.load, hb.jobs_done
        w.last_heartbeat = now
        if not w.token_gone:  # a beat sent before its token vanished revives nobody
            self.mark_alive(w, "heartbeat")
        return w

    def activity(self, worker_id: str, now: float) -> None:
        """An accepted feedback batch of ``worker_id``: it is alive and planning (counts
        like a heartbeat for :meth:`heartbeats_missed`; a gone worker is not revived)."""
        w = self._workers.get(worker_id)
        if w is not None:
            w.last_activity = now
            w.last_seen = now

    def token(self, worker_id: str, present: bool, now: float) -> WorkerInfo | None:
        """A liveliness token appeared (``present``) or vanished."""
        w = self.get(worker_id, now) if present else self.find(worker_id)
        if w is None:
            return None
        w.token_gone = not present
        if not present:
            w.alive = False
        elif not self.heartbeats_missed(w, now):
            self.mark_alive(w, "liveliness token")
        return w

    def heartbeats_missed(self, w: WorkerInfo, now: float) -> bool:
        """Whether no heartbeat came for ``heartbeat_timeout`` s (since the last one, or
        since the worker was first seen)."""
        last = w.first_seen if w.last_heartbeat is None else w.last_heartbeat
        if w.last_activity is not None:
            last = max(last, w.last_activity)
        return now - last > self.heartbeat_timeout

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
        return w is not None and w.alive and w.owned is None and not w.quarantined

    def expire(self, now: float, forget_after: float) -> list[str]:
        """Forget the gone workers holding no job, unseen for ``forget_after`` s."""
        old = [wid for wid, w in self._workers.items()
               if not w.alive and w.owned is None and now - w.last_seen > forget_after]
        for wid in old:
            del self._workers[wid]
        return old

    def status(self, now: float) -> tuple[WorkerStatus, ...]:
        """Every worker, sorted by id (``current_job`` ``None`` when idle)."""
        return tuple(
            WorkerStatus(w.worker_id, w.host, w.pid, w.alive, w.jobs_done, w.load, w.owned,
                         -1.0 if w.last_heartbeat is None else now - w.last_heartbeat,
                         w.results_rejected, w.quarantined, w.last_refusal)
            for w in sorted(self._workers.values(), key=lambda w: w.worker_id))
