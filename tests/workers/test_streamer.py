"""Streaming a plan's samples while it runs: the batches are consecutive slices of the
result, numbered from 0, whatever the timing."""

from __future__ import annotations

import threading
import time

import numpy as np

from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.problem import ManifoldRef
from folifarm.workers.sample_log import SampleLog
from folifarm.workers.streamer import Streamer


def test_batches_are_consecutive_slices_of_the_result() -> None:
    z = np.zeros(3)
    job = MotionJob("j", "k", ManifoldRef(0, 0), z, z, np.zeros((0, 3)), np.zeros((0, 3, 3)))
    log = SampleLog(3)
    sent: list = []
    s = Streamer(sent.append, job, "w", log, period=0.005, limit=7)
    s.start()

    def plan() -> None:
        for i in range(200):
            log.append(np.full(3, float(i)), i % 4)
            if i % 20 == 0:
                time.sleep(0.01)

    t = threading.Thread(target=plan)
    t.start()
    t.join()
    samples, tags = log.arrays()
    n = s.finish(MotionResult(MotionStatus.TIMEOUT, np.zeros((0, 3)), 0.0, 1, 0.1,
                              samples, tags))
    assert n == len(sent) > 200 // 7 and [b.seq for b in sent] == list(range(n))
    assert all(b.n_samples <= 7 and b.job_id == "j" and b.worker_id == "w" for b in sent)
    np.testing.assert_array_equal(np.vstack([b.samples for b in sent]), samples)
    np.testing.assert_array_equal(np.concatenate([b.tags for b in sent]), tags)


def test_an_empty_result_still_sends_one_empty_batch() -> None:
    z = np.zeros(3)
    job = MotionJob("j", "k", ManifoldRef(0, 0), z, z, np.zeros((0, 3)), np.zeros((0, 3, 3)))
    sent: list = []
    s = Streamer(sent.append, job, "w", SampleLog(3), period=0.01, limit=5)
    e = np.empty((0, 3))
    assert s.finish(MotionResult(MotionStatus.COULD_NOT_RUN, e, 0.0, 0, 0.0, e,
                                 np.empty(0, np.uint8))) == 1
    assert sent[0].n_samples == 0
