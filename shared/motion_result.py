"""Typed result of one motion-planning call (SPEC §4), shared by workers (who produce it)
and the coordinator (who consumes it).

Everything a worker sends back is in plain numpy arrays so that the result is ready for
msgpack (:mod:`folifarm.shared.codec`): the path ``[n, dof]`` (rad), and **all** sampled
configurations ``[m, dof]`` (float64, rad) with one :class:`~folifarm.shared.tags.SampleTag`
each (``uint8``), also when planning failed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import MessageError
from folifarm.shared.tags import SampleTag
from folifarm.shared.wire import WireMessage, array


class MotionStatus(StrEnum):
    """Outcome of a planning call. The string values are part of the wire protocol."""

    SOLVED = "solved"
    TIMEOUT = "timeout"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"
    CANCELLED = "cancelled"
    COULD_NOT_RUN = "could_not_run"
    """The job could not be run at all (its problem unavailable, the worker broken): an
    infrastructure failure, not a planning outcome; the dispatcher requeues it and the
    planning loop never reports it to a task planner."""

    @property
    def is_planning_outcome(self) -> bool:
        """Whether the status says something about the task (all but ``COULD_NOT_RUN``)."""
        return self is not MotionStatus.COULD_NOT_RUN


@dataclass(frozen=True)
class MotionResult(WireMessage):
    """Result of :meth:`folifarm.workers.planner.MotionPlanner.plan`.

    ``path``: ``[n, dof]`` joint waypoints (rad), start first and goal last, consecutive
    waypoints at most the planner's step size apart; empty ``[0, dof]`` unless solved.
    ``path_length``: sum of the waypoints' joint-space L2 distances (rad), 0 unless solved.
    ``iterations``: planner iterations (one random sample each). ``planning_seconds``:
    wall time of the call (s). ``samples``/``tags``: every configuration the planner sampled
    or generated while extending its trees, with its tag. ``message``: why a call failed
    (human readable, empty when solved).
    """

    status: MotionStatus
    path: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 2))
    path_length: float
    iterations: int
    planning_seconds: float
    samples: NDArray[np.float64] = field(repr=False, metadata=array(np.float64, 2))
    tags: NDArray[np.uint8] = field(repr=False, metadata=array(np.uint8, 1))
    message: str = ""

    @property
    def solved(self) -> bool:
        return self.status is MotionStatus.SOLVED

    @property
    def n_samples(self) -> int:
        return int(len(self.tags))

    def tag_counts(self) -> dict[SampleTag, int]:
        """How many samples carry each tag."""
        counts = np.bincount(self.tags, minlength=len(SampleTag))
        return {t: int(counts[int(t)]) for t in SampleTag}

    def wire_check(self) -> None:
        if len(self.samples) != len(self.tags):
            raise MessageError("motion result: samples [m, dof] and tags [m] differ in m")
        if self.tags.size and int(self.tags.max()) >= len(SampleTag):
            raise MessageError("motion result: unknown sample tag")
        if self.path.size and self.samples.size and self.path.shape[1] != self.samples.shape[1]:
            raise MessageError("motion result: path and samples differ in dof")


def path_length(path: NDArray[np.float64]) -> float:
    """Joint-space length (rad) of a waypoint sequence ``[n, dof]``."""
    if len(path) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
