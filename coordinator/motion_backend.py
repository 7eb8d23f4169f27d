"""The seam between the planning loop and motion planning.

The loop hands a backend the jobs of one task sequence; the backend plans them (in-process
with ``--local``, or on the Zenoh worker farm), reports tagged samples through
``on_feedback`` as they arrive (a job may report several batches), and returns one
:class:`JobOutcome` per job. Once one job of the sequence fails, a backend may cancel or
skip the others (their outcome is then ``CANCELLED`` or ``NOT_RUN``).

A backend whose ``accepts_counts`` is true also takes ``classifier=`` (a
:class:`~folifarm.shared.components.ComponentModel`) and ``on_counts=``: its workers
classify their samples and stream per-component tag counts (the farm's ingest path).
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
    def solve_jobs(self, problem: Problem, jobs: Sequence[MotionJob],
                   on_feedback: FeedbackCallback) -> list[JobOutcome]:
        """Plan ``jobs`` (the unsolved tasks of one sequence) and return their outcomes in
        the same order."""
        ...

    def close(self) -> None:
        ...
