"""The worker's own bookkeeping, without a session: a cancel that overtakes its offer, and
what a job that cannot run reports."""

from __future__ import annotations

import numpy as np

from folifarm.shared.errors import FolifarmError
from folifarm.shared.messages import CancelMessage
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionStatus
from folifarm.shared.problem import ManifoldRef
from folifarm.workers.process import Worker, WorkerOptions


class _Payload:
    def __init__(self, raw: bytes) -> None:
        self.raw = raw

    def to_bytes(self) -> bytes:
        return self.raw


class _Sample:
    def __init__(self, raw: bytes) -> None:
        self.payload = _Payload(raw)


def _job(job_id: str) -> MotionJob:
    z = np.zeros(7)
    return MotionJob(job_id, "pk", ManifoldRef(0, 0), z, z, np.zeros((0, 7)),
                     np.zeros((0, 7, 7)))


def test_a_cancel_that_arrives_before_its_job_starts_still_cancels_it() -> None:
    w = Worker(WorkerOptions(worker_id="w"))
    w._on_cancel(_Sample(CancelMessage(("j1",)).encode()))
    w._begin(_job("j2"))
    assert not w._cancel.is_set()
    w._begin(_job("j1"))
    assert w._cancel.is_set()


def test_a_cancel_during_the_job_sets_the_event_and_garbage_is_dropped() -> None:
    w = Worker(WorkerOptions(worker_id="w"))
    w._begin(_job("j1"))
    w._on_cancel(_Sample(b"\x00garbage"))
    assert not w._cancel.is_set()
    w._on_cancel(_Sample(CancelMessage(("j0", "j1")).encode()))
    assert w._cancel.is_set()


def test_a_job_that_cannot_run_reports_could_not_run_not_a_planning_failure() -> None:
    w = Worker(WorkerOptions(worker_id="w"))
    r = w._could_not_run(_job("j"), FolifarmError("problem pk is not available"))
    assert r.status is MotionStatus.COULD_NOT_RUN and not r.status.is_planning_outcome
    assert "not available" in r.message and r.samples.shape == (0, 7)


class _RaisingPlanner:
    def plan(self, *args, **kwargs):
        raise ValueError("rho > 0 needs at least one Gaussian in the distribution list")


class _Planners:
    def planner_for(self, *args):
        return _RaisingPlanner()


def test_a_planner_that_raises_reports_could_not_run_and_the_worker_goes_on() -> None:
    """Issue 25, item 2: an exception inside ``planner.plan`` (a poison job) used to end the
    worker process, and the requeued job killed the next worker too. It is the job's
    ``COULD_NOT_RUN`` result now, naming the exception's type (the session and the
    problem fetch are replaced; the planning path is the worker's own)."""
    import threading

    w = Worker(WorkerOptions(worker_id="w", feedback_period=0.01))
    sent = []
    w._problem = lambda key: None
    w._model = lambda key: None
    w._job_planners = lambda: _Planners()
    w.publish_batch = lambda batch: None
    w._send_result = lambda msg, stop: sent.append(msg)
    assert w._run_job(_job("poison"), threading.Event()) is None
    (msg,) = sent
    assert msg.result.status is MotionStatus.COULD_NOT_RUN
    assert "ValueError" in msg.result.message and "Gaussian" in msg.result.message
    assert w.jobs_done == 1 and w._current is None
