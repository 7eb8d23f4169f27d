"""Typed, frozen values that flow through the dispatcher.

*Events* (:class:`Feedback`, :class:`Counts`, :class:`Finished`, :class:`Withdrawn`) are what one
:meth:`~folifarm.coordinator.dispatch.adapter.ZenohBackend.solve_jobs` call receives about
its jobs; *effects* (:class:`SendOffer`, :class:`SendCancel`, :class:`Deliver`) are what the
:class:`~folifarm.coordinator.dispatch.book.JobBook` asks its adapter to carry out (outside
the adapter's lock). The book never touches Zenoh; the adapter never decides anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult


class JobPhase(StrEnum):
    """Where a job is: waiting in the queue, held by a worker, or finished/given up."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"


# -- events (book -> one solve_jobs call) ---------------------------------------------------
@dataclass(frozen=True)
class Feedback:
    """An accepted batch of tagged samples of job ``index`` of the call; ``job`` carries the
    batch's attempt."""

    index: int
    job: MotionJob
    samples: NDArray[np.float64] = field(repr=False)
    tags: NDArray[np.uint8] = field(repr=False)


@dataclass(frozen=True)
class Counts:
    """Accepted feedback of job ``index`` already classified by its worker: ``counts``
    ``[K, n_tags]`` samples per roadmap component and tag (one or more batches added
    together: the adapter coalesces the counts of a job not yet consumed, so what waits
    for the consumer is bounded by the jobs, not by the batches)."""

    index: int
    job: MotionJob
    counts: NDArray[np.int64] = field(repr=False)

    @property
    def n_samples(self) -> int:
        return int(self.counts.sum())


@dataclass(frozen=True)
class Finished:
    """The accepted result of job ``index`` (``job`` carries the accepted attempt)."""

    index: int
    job: MotionJob
    result: MotionResult


@dataclass(frozen=True)
class Withdrawn:
    """Job ``index`` was given up without a result (withdrawn from the queue after a
    sibling failed, or cancelled and its result not received in time)."""

    index: int
    job: MotionJob


CallEvent = Feedback | Counts | Finished | Withdrawn


# -- effects (book -> adapter) --------------------------------------------------------------
@dataclass(frozen=True)
class SendOffer:
    """Answer the held job request ``token`` with ``job`` (``None``: ask again)."""

    token: Any
    job: MotionJob | None


@dataclass(frozen=True)
class SendCancel:
    """Publish a cancel naming ``job_ids`` (the ids the workers see)."""

    job_ids: tuple[str, ...]


@dataclass(frozen=True)
class Deliver:
    """Hand ``event`` to the call ``call_id``."""

    call_id: int
    event: CallEvent


Effect = SendOffer | SendCancel | Deliver


@dataclass(frozen=True)
class LedgerEntry:
    """Feedback accepted for one attempt of one job: batch sizes in order, and whether
    this attempt's result was the one accepted."""

    job_id: str
    attempt: int
    batch_sizes: tuple[int, ...]
    result_accepted: bool

    @property
    def n_samples(self) -> int:
        return int(sum(self.batch_sizes))
