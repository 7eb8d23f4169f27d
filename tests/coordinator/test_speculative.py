"""Speculative dispatch's logic with an in-memory scripted backend (the farm side is the
real ZenohBackend's ``cancel=``, covered with real workers by ``bench farm --speculative``):
alternatives come from the planner's costs, the first complete sequence wins, the others'
calls are cancelled and their CANCELLED outcomes are not reported, and the counts include
the feedback of every call."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from folifarm.coordinator.loop import LoopOptions
from folifarm.coordinator.motion_backend import JobOutcome
from folifarm.coordinator.planners import make_task_planner
from folifarm.coordinator.speculative import SpeculativeOptions, alternatives, solve_speculative
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.tags import SampleTag


class Scripted:
    """Plans nothing: a job of the best sequence (first call of each round) times out
    slowly, every other job solves at once with a straight path; each job streams 10 raw
    samples first. Honours ``cancel``."""

    accepts_counts = True

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.calls = 0
        self.cancelled_calls = 0
        self.samples_fed = 0
        self.lock = threading.Lock()

    def status(self):
        class S:
            alive_workers = tuple(range(self.workers))
        return S()

    def solve_jobs(self, problem, jobs, on_feedback, *, classifier=None, on_counts=None,
                   cancel=None):
        with self.lock:
            self.calls += 1
        first = all(j.job_id.split("-")[-1] in {str(k) for k in range(100)} for j in jobs)
        out = []
        for j in jobs:
            q = np.vstack([j.start, j.goal])
            on_feedback(j, np.repeat(q[:1], 10, axis=0), np.full(10, SampleTag.VALID, np.uint8))
            with self.lock:
                self.samples_fed += 10
            if first:  # the best sequence: slow, then a time-out (unless cancelled)
                t_end = time.monotonic() + 1.0
                while time.monotonic() < t_end and not (cancel and cancel.is_set()):
                    time.sleep(0.01)
                status = (MotionStatus.CANCELLED if cancel and cancel.is_set()
                          else MotionStatus.TIMEOUT)
                if status is MotionStatus.CANCELLED:
                    with self.lock:
                        self.cancelled_calls += 1
                out.append(JobOutcome(j, MotionResult(status, np.zeros((0, 7)), 0.0, 1, 1.0,
                                                      np.zeros((0, 7)), np.zeros(0, np.uint8))))
                continue
            out.append(JobOutcome(j, MotionResult(MotionStatus.SOLVED, q, 0.0, 1, 0.0,
                                                  np.zeros((0, 7)), np.zeros(0, np.uint8))))
        return out

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def simple(built_problems):
    return built_problems("simple")


def test_alternatives_follow_the_planners_costs(simple) -> None:
    planner = make_task_planner("mtg-repmap", simple, seed=0)
    best = planner.plan()
    alts = alternatives(planner, best, 3)
    assert alts and all(tuple(t.key for t in a.tasks) != tuple(t.key for t in best.tasks)
                        for a in alts)
    assert len({tuple(t.key for t in a.tasks) for a in alts}) == len(alts)  # distinct
    assert alternatives(make_task_planner("mdp", simple, seed=0), best, 3) == []


def test_first_complete_sequence_wins_and_the_rest_are_cancelled(simple) -> None:
    backend = Scripted(workers=8)
    planner = make_task_planner("mtg-repmap", simple, seed=0)
    updates: list[bool] = []
    orig = planner.update

    def spy(task, fb) -> None:
        updates.append(fb.solved)
        orig(task, fb)

    planner.update = spy  # type: ignore[method-assign]
    before = sum(planner.repmap.total_counts().values())
    r = solve_speculative(simple, planner, backend, LoopOptions(max_loops=3, seed=1),
                          SpeculativeOptions(enabled=True, workers=8))
    assert r.success and r.loops == 1  # an alternative completed in the first round
    assert backend.calls >= 2 and backend.cancelled_calls >= 1  # the best one was stopped
    assert all(updates)  # the cancelled job was not reported as a failure
    # the counts hold the samples streamed by every call, the cancelled one's too
    assert sum(planner.repmap.total_counts().values()) - before == backend.samples_fed


def test_off_is_the_paper_loop(simple) -> None:
    backend = Scripted(workers=8)
    planner = make_task_planner("mtg-repmap", simple, seed=0)
    r = solve_speculative(simple, planner, backend, LoopOptions(max_loops=2, seed=1),
                          SpeculativeOptions(enabled=False))
    assert backend.calls == 2 and backend.cancelled_calls == 0  # one call a round
    assert not r.success  # the best sequence's first task always times out
