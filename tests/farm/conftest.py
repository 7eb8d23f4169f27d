"""Real farms on loopback for the farm tests: a coordinator as a Zenoh router on a free
``tcp/127.0.0.1`` port (multicast scouting off), real spawned worker processes, a unique key
prefix per farm. Waits poll a condition with a deadline (never fixed sleeps)."""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from folifarm.coordinator.dispatch import DispatchOptions
from folifarm.farm import Farm, free_port
from folifarm.shared.messages import FeedbackBatch
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.problem import Problem
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session
from folifarm.workers.process import WorkerOptions


@pytest.fixture(scope="session", autouse=True)
def _farm_kernels(compiled_kernels) -> None:
    """Every farm test starts worker processes: the numba kernels compiled first (see
    ``compiled_kernels`` in ``tests/conftest.py``)."""


def wait_until(cond: Callable[[], bool], timeout: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def make_farm(workers: int = 2, worker: WorkerOptions | None = None, **dispatch) -> Farm:
    """A farm on a free loopback port; ``worker`` overrides the workers' options,
    ``dispatch`` are :class:`DispatchOptions` fields."""
    flags = ZenohFlags(listen=(f"tcp/127.0.0.1:{free_port()}",), mode=ZenohMode.ROUTER,
                       prefix=f"test-{secrets.token_hex(3)}")
    farm = Farm(flags, workers, DispatchOptions(**dispatch),
                worker or WorkerOptions(feedback_period=0.05, heartbeat_period=0.2))
    farm.wait_for_workers(workers, timeout=60)
    return farm


@pytest.fixture(scope="module")
def farm() -> Iterator[Farm]:
    f = make_farm(2)
    yield f
    f.close()


@pytest.fixture(scope="session")
def simple(built_problems) -> Problem:
    return built_problems("simple")


def quick_jobs(problem: Problem, n: int, time_limit: float = 2.0) -> list[MotionJob]:
    """Jobs from the start to the pre-grasps of the start placement (solved in ~0.05 s)."""
    m = problem.start.manifold
    its = [i for i, it in enumerate(problem.intersections) if it.placement == m][:n]
    return [MotionJob(f"q{i}", problem.cache_key, m, problem.start.q,
                      problem.intersections[i].q_placement, np.zeros((0, 7)),
                      np.zeros((0, 7, 7)), 0.0, time_limit, i) for i in its]


def long_job(problem: Problem, time_limit: float = 3.0) -> MotionJob:
    """A constrained (grasp-manifold) job that does not solve within ``time_limit``."""
    g = problem.intersections[[i for i, it in enumerate(problem.intersections)
                               if it.placement == problem.start.manifold][0]].grasp
    its = [it for it in problem.intersections if it.grasp == g]
    return MotionJob("long", problem.cache_key, g, its[0].q_grasp, its[1].q_grasp,
                     np.zeros((0, 7)), np.zeros((0, 7, 7)), 0.0, time_limit, 0)


class FeedbackObserver:
    """An independent session subscribed to the farm's feedback key: every batch any
    worker sent, as ``(job_id, attempt) -> [(seq, n_samples), ...]``."""

    def __init__(self, farm: Farm) -> None:
        self.session = open_session(ZenohFlags(connect=(farm.endpoint,),
                                               mode=ZenohMode.CLIENT))
        self.batches: dict[tuple[str, int], list[tuple[int, int]]] = {}
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(farm.coordinator.keys.feedback, self._on)

    def _on(self, sample) -> None:
        b = FeedbackBatch.decode(sample.payload.to_bytes())
        with self._lock:
            self.batches.setdefault((b.job_id, b.attempt), []).append((b.seq, b.n_samples))

    def samples(self, job_id: str, attempt: int) -> int:
        with self._lock:
            return sum(n for _, n in self.batches.get((job_id, attempt), []))

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()
