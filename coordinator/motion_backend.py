"""The seam between the planning loop and motion planning.

The loop hands a backend the jobs of one task sequence; the backend plans them (in-process
with ``--local``, or on the Zenoh worker farm), reports tagged samples through
``on_feedback`` as they arrive (a job may report several batches), and returns one
:class:`JobOutcome` per job. Once one job of the sequence fails, a backend may cancel or
skip the others (their outcome is then ``CANCELLED`` or ``NOT_RUN``).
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
