"""Every Zenoh key expression of the farm, under one configurable prefix (default
``folifarm``).

The protocol (see ``docs/protocol.md``):

====================================  ===========  ===========  ===================================
key                                   kind         served by    payload
====================================  ===========  ===========  ===================================
``<p>/jobs/next``                     queryable    coordinator  JobRequest → JobOffer
``<p>/jobs/result``                   queryable    coordinator  JobResultMessage → ResultAck
``<p>/jobs/feedback``                 pub/sub      coordinator  FeedbackBatch (BLOCK, reliable)
``<p>/jobs/cancel``                   pub/sub      workers      CancelMessage
``<p>/problem/<problem key>``         queryable    coordinator  (none) → serialised Problem
``<p>/workers/heartbeat/<worker id>`` pub/sub      coordinator  WorkerHeartbeat
``<p>/alive/worker/<worker id>``      liveliness   (workers)    token per worker process
``<p>/alive/coordinator``             liveliness   (coord.)     token of the coordinator
``<p>/plan``                          queryable    coordinator  PlanRequest → PlanReply
``<p>/status``                        queryable    coordinator  (none) → FarmStatus
``<p>/validate/<worker id>``          queryable    each worker  ValidateRequest → ValidateReply
====================================  ===========  ===========  ===================================

Every reply is sent on the query's own key (a reply's key must intersect the query's).
Identifiers used as key chunks (worker ids, problem keys) must be :func:`valid_chunk`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

DEFAULT_PREFIX = "folifarm"
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")
MAX_CHUNK = 64
"""Longest identifier used as a key chunk (worker ids, problem keys), characters."""


def valid_chunk(text: str) -> bool:
    """Whether ``text`` may be used as one key-expression chunk: 1 to :data:`MAX_CHUNK`
    letters, digits, ``_ - .`` (no ``/ * $ # ?``)."""
    return isinstance(text, str) and bool(_CHUNK.match(text))


@dataclass(frozen=True)
class Keys:
    """The farm's key expressions under ``prefix`` (one or more chunks, ``a/b`` allowed)."""

    prefix: str = DEFAULT_PREFIX

    def __post_init__(self) -> None:
        if not self.prefix or not all(valid_chunk(c) for c in self.prefix.split("/")):
            raise ValueError(f"invalid key prefix {self.prefix!r}: use letters, digits, "
                             "'_', '-', '.' and '/' between chunks")

    # -- dispatch -------------------------------------------------------------------------
    @property
    def job_next(self) -> str:
        return f"{self.prefix}/jobs/next"

    @property
    def job_result(self) -> str:
        return f"{self.prefix}/jobs/result"

    @property
    def feedback(self) -> str:
        return f"{self.prefix}/jobs/feedback"

    @property
    def cancel(self) -> str:
        return f"{self.prefix}/jobs/cancel"

    # -- problems -------------------------------------------------------------------------
    def problem(self, problem_key: str) -> str:
        if not valid_chunk(problem_key):
            raise ValueError(f"problem key {problem_key!r} is not a valid key chunk")
        return f"{self.prefix}/problem/{problem_key}"

    @property
    def problem_any(self) -> str:
        return f"{self.prefix}/problem/*"

    # -- workers --------------------------------------------------------------------------
    def heartbeat(self, worker_id: str) -> str:
        if not valid_chunk(worker_id):
            raise ValueError(f"worker id {worker_id!r} is not a valid key chunk")
        return f"{self.prefix}/workers/heartbeat/{worker_id}"

    @property
    def heartbeat_any(self) -> str:
        return f"{self.prefix}/workers/heartbeat/*"

    def worker_alive(self, worker_id: str) -> str:
        if not valid_chunk(worker_id):
            raise ValueError(f"worker id {worker_id!r} is not a valid key chunk")
        return f"{self.prefix}/alive/worker/{worker_id}"

    @property
    def worker_alive_any(self) -> str:
        return f"{self.prefix}/alive/worker/*"

    def worker_id_of(self, key: str) -> str | None:
        """The worker id of a ``worker_alive``/``heartbeat`` key (``None`` if it is neither)."""
        for base in (f"{self.prefix}/alive/worker/", f"{self.prefix}/workers/heartbeat/"):
            if key.startswith(base):
                rest = key[len(base):]
                return rest if valid_chunk(rest) else None
        return None

    @property
    def coordinator_alive(self) -> str:
        return f"{self.prefix}/alive/coordinator"

    # -- query API ------------------------------------------------------------------------
    @property
    def plan(self) -> str:
        return f"{self.prefix}/plan"

    @property
    def status(self) -> str:
        return f"{self.prefix}/status"

    # -- execution checks (workers) -------------------------------------------------------
    def validate(self, worker_id: str) -> str:
        """The queryable of ``worker_id``'s execution checks (SAPIEN, issue 13 item 4)."""
        if not valid_chunk(worker_id):
            raise ValueError(f"worker id {worker_id!r} is not a valid key chunk")
        return f"{self.prefix}/validate/{worker_id}"

    @property
    def validate_any(self) -> str:
        return f"{self.prefix}/validate/*"
