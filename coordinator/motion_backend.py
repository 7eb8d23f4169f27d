"""The seam between the planning loop and motion planning.

The loop hands a backend the jobs of one task sequence; the backend plans them (in-process
with ``--local``, or on the Zenoh worker farm), reports tagged samples through
``on_feedback`` as they arrive (a job may report several batches), and returns one
:class:`JobOutcome` per job. Once one job of the sequence fails, a backend may cancel or
skip the others (their outcome is then ``CANCELLED`` or ``NOT_RUN``).

Every backend says whether it takes more than that (:attr:`MotionBackend.accepts_counts`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult
from folifarm.shared.problem import Problem

FeedbackCallback = Callable[[MotionJob, "object", "object"], None]
"""``on_feedback(job, samples [m, dof], tags [m])``, called once per batch."""
CountsCallback = Callable[[MotionJob, "object"], None]
"""``on_counts(job, counts [K, n_tags])``: samples of ``job`` already classified into the
roadmap's components by the worker (a backend with ``accepts_counts`` takes it)."""


@dataclass(frozen=True)
class JobOutcome:
    """``result`` is ``None`` only when the job was never run (skipped after a failure)."""

    job: MotionJob
    result: MotionResult | None


class MotionBackend(Protocol):
    accepts_counts: bool = False
    """``True``: :meth:`solve_jobs` also takes the keyword arguments ``classifier=`` (a
    :class:`~folifarm.shared.components.ComponentModel`) with ``on_counts=`` (its workers
    classify their samples and stream per-component tag counts: the farm's ingest path) and
    ``cancel=`` (a ``threading.Event``: once set, the call's jobs are withdrawn or cancelled;
    speculative dispatch needs it). ``False`` (the default): :meth:`solve_jobs` is called
    with ``on_feedback`` alone (raw samples, counted by the coordinator), and speculative
    dispatch falls back to the paper's loop. The loop reads the attribute: a class that
    subclasses this protocol inherits ``False``; one that implements it structurally states
    it (``accepts_counts = False``)."""

    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob],
                   on_feedback: FeedbackCallback) -> list[JobOutcome]:
        """Plan ``jobs`` (the unsolved tasks of one sequence) and return their outcomes in
        the same order."""
        ...

    def close(self) -> None:
        ...
