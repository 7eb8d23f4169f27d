"""Speculative dispatch's logic with in-memory scripted backends (the farm side is the
real ZenohBackend's ``cancel=``, covered with real workers by ``bench farm --speculative``
and tests/farm/test_speculative_farm.py): alternatives come from the planner's costs, the
first complete sequence wins, the others' jobs are cancelled and their CANCELLED outcomes
are not reported, a round ends at its sequence's first failure while its other jobs carry
over, running jobs of no current sequence make room for the best one, and the counts
include the feedback of every job."""

from __future__ import annotations

import itertools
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


class _Farm:
    """An in-memory backend's farm size (``status().alive_workers``) and counted-feedback
    flag, shared by the scripted backends below."""

    accepts_counts = True

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.samples_fed = 0
        self.lock = threading.Lock()

    def status(self):
        class S:
            alive_workers = tuple(range(self.workers))
        return S()

    def close(self) -> None:
        pass


class Scripted(_Farm):
    """Plans nothing: a job of the best sequence (first call of each round) times out
    slowly, every other job solves at once with a straight path; each job streams 10 raw
    samples first. Honours ``cancel``."""

    def __init__(self, workers: int) -> None:
        super().__init__(workers)
        self.calls = 0
        self.cancelled_calls = 0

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


@pytest.mark.slow  # ~6 s each: the best sequence's jobs take 1 s apiece (what gives idle
# workers the time to take alternatives, were speculation on)
@pytest.mark.parametrize(("workers", "enabled"), [(8, False), (1, True)],
                         ids=["off", "one-worker"])
def test_off_or_one_worker_is_the_paper_loop(simple, workers: int, enabled: bool) -> None:
    backend = Scripted(workers=workers)
    planner = make_task_planner("mtg-repmap", simple, seed=0)
    r = solve_speculative(simple, planner, backend, LoopOptions(max_loops=2, seed=1),
                          SpeculativeOptions(enabled=enabled))
    assert backend.calls == 2 and backend.cancelled_calls == 0  # one call a round
    assert not r.success and r.loops == 2  # the best sequence's first task times out


class Timed(_Farm):
    """Each job sleeps, then solves or times out, as ``behave(job) -> (seconds, solved)``
    says; honours ``cancel`` (then ``CANCELLED``); logs every job's (id, start, end,
    status, task) and streams 5 raw samples per job."""

    def __init__(self, workers: int, behave) -> None:
        super().__init__(workers)
        self.behave = behave
        self.log: list[tuple[str, float, float, MotionStatus, tuple]] = []

    def solve_jobs(self, problem, jobs, on_feedback, *, classifier=None, on_counts=None,
                   cancel=None):
        out = []
        for j in jobs:
            t0 = time.monotonic()
            q = np.vstack([j.start, j.goal])
            on_feedback(j, np.repeat(q[:1], 5, axis=0), np.full(5, SampleTag.VALID, np.uint8))
            with self.lock:
                self.samples_fed += 5
            seconds, solved = self.behave(j)
            while time.monotonic() < t0 + seconds and not (cancel and cancel.is_set()):
                time.sleep(0.005)
            if cancel is not None and cancel.is_set():
                status = MotionStatus.CANCELLED
            else:
                status = MotionStatus.SOLVED if solved else MotionStatus.TIMEOUT
            path = q if status is MotionStatus.SOLVED else np.zeros((0, 7))
            with self.lock:
                task = (j.manifold, j.start.tobytes(), j.goal.tobytes())
                self.log.append((j.job_id, t0, time.monotonic(), status, task))
            out.append(JobOutcome(j, MotionResult(status, path, 0.0, 1, seconds,
                                                  np.zeros((0, 7)), np.zeros(0, np.uint8))))
        return out



def _spy(planner) -> list[str]:
    """(task key, solved) of every outcome the planner is told, in order."""
    told: list = []
    orig = planner.update

    def spy(task, fb) -> None:
        told.append((task.key, fb.solved))
        orig(task, fb)

    planner.update = spy  # type: ignore[method-assign]
    return told


def test_a_round_ends_at_its_first_failure_and_running_jobs_carry_over(simple) -> None:
    """Round 1's first task fails at once while its other jobs take 0.4 s: round 2 is
    proposed before they return; their outcomes are reported in a later round; no task
    runs twice at the same time; every outcome but the cancelled ones reaches the planner
    and every job's samples reach the counts."""
    def behave(job):
        return (0.02, False) if job.job_id.endswith("-1-0") else (0.4, True)

    backend = Timed(workers=8, behave=behave)
    planner = make_task_planner("mtg-repmap", simple, seed=0)
    told = _spy(planner)
    lines: list[tuple[int, float]] = []
    before = sum(planner.repmap.total_counts().values())
    r = solve_speculative(simple, planner, backend, LoopOptions(max_loops=4, seed=1),
                          SpeculativeOptions(workers=8, max_alternatives=0),
                          lambda p: lines.append((p.loop, time.monotonic())))
    ends = {jid: (t1, st) for jid, _, t1, st, _ in backend.log}
    slow_round1 = [t1 for jid, (t1, _) in ends.items()
                   if jid.split("-")[-2] == "1" and not jid.endswith("-1-0")]
    assert slow_round1 and lines[0][0] == 1 and lines[0][1] < min(slow_round1)
    assert r.success and r.loops >= 2
    # a task is never sent while a job of it runs
    spans: dict = {}
    for _, t0, t1, _, task in backend.log:
        spans.setdefault(task, []).append((t0, t1))
    for k, ss in spans.items():
        ss.sort()
        assert all(b[0] >= a[1] - 1e-3 for a, b in itertools.pairwise(ss)), k
    cancelled = sum(st is MotionStatus.CANCELLED for _, _, _, st, _ in backend.log)
    assert len(told) == len(backend.log) - cancelled == r.tasks_attempted
    assert sum(planner.repmap.total_counts().values()) - before == backend.samples_fed


def test_a_best_sequences_jobs_carry_over_uncancelled_until_the_solve_ends(simple) -> None:
    """2 workers: round 1's first task fails at once; its other jobs (0.5 s) carry over into
    round 2, whose new jobs queue behind them: none is cancelled before the solve ends
    (only hedges may be, to make room), and every outcome but the cancelled ones reaches
    the planner."""
    def behave(job):
        return (0.02, False) if job.job_id.endswith("-1-0") else (0.5, True)

    backend = Timed(workers=2, behave=behave)
    planner = make_task_planner("mtg-repmap", simple, seed=0)
    told = _spy(planner)
    lines: list[float] = []
    r = solve_speculative(simple, planner, backend, LoopOptions(max_loops=4, seed=1),
                          SpeculativeOptions(workers=2, max_alternatives=2),
                          lambda p: lines.append(time.monotonic()))
    assert r.success and r.loops >= 2
    round1 = [(st, t1) for jid, _, t1, st, _ in backend.log  # the best's (hedges: h<k>)
              if jid.split("-")[-2] == "1" and not jid.split("-")[-1].startswith("h")]
    # the first failed; the others ran to the end, into later rounds
    assert len(round1) >= 3 and round1[0][0] is MotionStatus.TIMEOUT
    assert all(st is MotionStatus.SOLVED for st, _ in round1[1:]), round1
    for jid, _, t1, st, _ in backend.log:
        if st is MotionStatus.CANCELLED and not jid.split("-")[-1].startswith("h"):
            assert t1 >= lines[-1] - 0.05, jid  # cancelled only once the solve had ended
    cancelled = sum(st is MotionStatus.CANCELLED for _, _, _, st, _ in backend.log)
    assert len(told) == len(backend.log) - cancelled == r.tasks_attempted
