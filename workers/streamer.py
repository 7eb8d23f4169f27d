"""Streaming a running plan's samples as :class:`FeedbackBatch` es (the farm worker's
feedback thread), read from the call's :class:`SampleLog`.

With a :class:`~folifarm.shared.components.ComponentModel` (the job names a
``classifier``) each batch is classified here, on the worker, and sent as ``[K, n_tags]``
counts (a few kB whatever the batch's size) instead of the raw samples; :attr:`total`
accumulates the attempt's counts for its result."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from folifarm.shared.components import N_TAGS, ComponentModel
from folifarm.shared.messages import FeedbackBatch
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult
from folifarm.workers.sample_log import SampleLog

log = logging.getLogger("folifarm.worker")


class Streamer:
    """Publishes a running plan's samples in batches while it plans.

    Reads the call's :class:`SampleLog` (the planner's ``sink``) from a thread: a batch
    every ``feedback_period`` s, or as soon as ``feedback_samples`` samples are waiting.
    The batches of one attempt are consecutive slices of its result's ``samples``/``tags``.
    """

    def __init__(self, publish: Callable[[FeedbackBatch], None], job: MotionJob,
                 worker_id: str, log: SampleLog, period: float, limit: int,
                 model: ComponentModel | None = None) -> None:
        self.publish = publish
        self.job = job
        self.worker_id = worker_id
        self.log = log
        self.period = period
        self.limit = limit
        self.sent = 0
        self.seq = 0
        self.model = model
        #: counted streaming: the counts sent so far (the whole attempt after :meth:`finish`)
        self.total = None if model is None else np.zeros((model.n_components, N_TAGS), np.int64)
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._send_lock = threading.Lock()

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, daemon=True, name="feedback")
        self._thread.start()

    def _loop(self) -> None:
        period, limit = self.period, self.limit
        t_last = time.monotonic()
        while not self._done.wait(min(period / 4, 0.05)):
            n = len(self.log)
            due = time.monotonic() - t_last >= period
            if n > self.sent and (due or n - self.sent >= limit):
                with self._send_lock:
                    if self._done.is_set():
                        return
                    self._send(*self.log.since(self.sent, limit))
                t_last = time.monotonic()

    def _send(self, samples: np.ndarray, tags: np.ndarray) -> None:
        if self.model is None:
            batch = FeedbackBatch(self.job.job_id, self.job.attempt, self.seq,
                                  self.worker_id, samples, tags, lease=self.job.lease)
        else:
            counts = self.model.count(samples, tags)
            self.total += counts
            batch = FeedbackBatch(self.job.job_id, self.job.attempt, self.seq,
                                  self.worker_id, samples[:0], tags[:0], counts,
                                  lease=self.job.lease)
        self.publish(batch)
        self.seq += 1
        self.sent += len(tags)

    def finish(self, result: MotionResult) -> int:
        """Stop streaming, send the samples not sent yet; returns the number of batches."""
        with self._send_lock:
            self._done.set()
        if self._thread is not None:
            self._thread.join()
        limit = self.limit
        n = result.n_samples
        if self.sent > n:  # cannot happen: the result holds the log's samples
            log.error("streamed more samples than the result holds")
        while self.sent < n or self.seq == 0:
            hi = min(n, self.sent + limit)
            self._send(result.samples[self.sent:hi], result.tags[self.sent:hi])
            if n == 0:
                break
        return self.seq
