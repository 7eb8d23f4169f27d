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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.tags import SampleTag


class MotionStatus(StrEnum):
    """Outcome of a planning call. The string values are part of the wire protocol."""

    SOLVED = "solved"
    TIMEOUT = "timeout"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"
    CANCELLED = "cancelled"


@dataclass(frozen=True)
class MotionResult:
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
    path: NDArray[np.float64] = field(repr=False)
    path_length: float
    iterations: int
    planning_seconds: float
    samples: NDArray[np.float64] = field(repr=False)
    tags: NDArray[np.uint8] = field(repr=False)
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

    def to_wire(self) -> dict[str, Any]:
        """Plain data for :func:`folifarm.shared.codec.pack` (numpy arrays kept as arrays)."""
        return {
            "status": self.status.value, "path": self.path, "path_length": self.path_length,
            "iterations": self.iterations, "planning_seconds": self.planning_seconds,
            "samples": self.samples, "tags": self.tags, "message": self.message,
        }

    @staticmethod
    def from_wire(body: dict[str, Any]) -> MotionResult:
        return MotionResult(
            status=MotionStatus(body["status"]),
            path=np.asarray(body["path"], dtype=np.float64),
            path_length=float(body["path_length"]), iterations=int(body["iterations"]),
            planning_seconds=float(body["planning_seconds"]),
            samples=np.asarray(body["samples"], dtype=np.float64),
            tags=np.asarray(body["tags"], dtype=np.uint8), message=str(body["message"]))


def path_length(path: NDArray[np.float64]) -> float:
    """Joint-space length (rad) of a waypoint sequence ``[n, dof]``."""
    if len(path) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
