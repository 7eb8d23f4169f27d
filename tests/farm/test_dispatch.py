"""Dispatch on a real farm: exactly-once, feedback streaming, cancellation, and a worker
killed (SIGKILL) while it holds a job."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from folifarm.coordinator.dispatch import DispatchOptions
from folifarm.coordinator.loop import LoopOptions, solve_problem
from folifarm.coordinator.planners import make_task_planner
from folifarm.shared.motion_result import MotionStatus
from folifarm.shared.problem import ManifoldRef

from .conftest import FeedbackObserver, long_job, make_farm, quick_jobs, wait_until

pytestmark = pytest.mark.slow  # every test here starts worker processes


def _jobs_done(farm) -> int:
    return sum(w.jobs_done for w in farm.coordinator.status().workers)


def test_exactly_once(farm, simple) -> None:
    jobs = quick_jobs(simple, 24)
    before = farm.coordinator.status()
    done0 = _jobs_done(farm)
    fed: dict[str, int] = {}

    def on_feedback(job, samples, tags) -> None:
        assert len(samples) == len(tags)
        fed[job.job_id] = fed.get(job.job_id, 0) + len(tags)

    asked0 = (farm.backend.job_requests, farm.backend.requests_with_results)
    outcomes = farm.backend.solve_jobs(simple, jobs, on_feedback)
    asked = (farm.backend.job_requests - asked0[0],
             farm.backend.requests_with_results - asked0[1])
    assert [o.job.job_id for o in outcomes] == [j.job_id for j in jobs]
    # one round trip per job: every result asked for the next job, and a worker's own job
    # requests were needed only after an offer that brought none (its idle polls, held
    # ~1 s each: a few, not one per job)
    assert asked[1] == len(jobs), asked
    assert asked[0] < len(jobs) // 2, asked
    assert all(o.result is not None and o.result.solved for o in outcomes)
    for o in outcomes:  # the streamed samples are exactly the result's samples
        assert fed[o.job.job_id] == o.result.n_samples
    after = farm.coordinator.status()
    assert after.jobs_accepted - before.jobs_accepted == len(jobs)
    assert after.requeued == before.requeued and after.results_ignored == 0
    # the workers' own counts (from their heartbeats) add up to one run per job
    wait_until(lambda: _jobs_done(farm) - done0 == len(jobs), 10, "worker job counts")
    assert _jobs_done(farm) - done0 == len(jobs)
    # both workers pulled jobs (their counts arrive with heartbeats: read them after the wait,
    # not from the snapshot taken when the last result came in)
    workers = farm.coordinator.status().workers
    assert all(w.jobs_done > 0 for w in workers), workers


def test_failure_cancels_the_sequence(farm, simple) -> None:
    """A job that cannot start fails; its long sibling is cancelled, queued ones withdrawn."""
    bad = quick_jobs(simple, 1)[0]
    bad = type(bad)(**{**bad.__dict__, "job_id": "bad", "goal": bad.goal + 10.0})
    jobs = [long_job(simple, time_limit=20.0), bad] + quick_jobs(simple, 3)
    outcomes = farm.backend.solve_jobs(simple, jobs, lambda *a: None)
    assert outcomes[1].result.status is MotionStatus.INVALID_GOAL
    assert outcomes[0].result is None or outcomes[0].result.status is MotionStatus.CANCELLED
    assert outcomes[0].result is not None  # it was running: cancelled, not abandoned
    assert outcomes[0].result.planning_seconds < 10.0


def test_a_job_that_cannot_run_is_requeued_not_failed(farm, simple) -> None:
    """A worker that cannot run a job (here: a manifold the problem lacks) reports
    ``COULD_NOT_RUN``; the coordinator requeues it ``could_not_run_retries`` times, then
    delivers it (the sequence cannot complete: its sibling is solved or cancelled)."""
    good = quick_jobs(simple, 1)[0]
    bad = type(good)(**{**good.__dict__, "job_id": "bad", "manifold": ManifoldRef(99, 0)})
    before = farm.coordinator.status()
    outcomes = farm.backend.solve_jobs(simple, [bad, good], lambda *a: None)
    assert outcomes[0].result.status is MotionStatus.COULD_NOT_RUN
    assert "not in the problem" in outcomes[0].result.message
    assert outcomes[0].job.attempt == DispatchOptions().could_not_run_retries
    assert outcomes[1].result.status in (MotionStatus.SOLVED, MotionStatus.CANCELLED)
    assert farm.coordinator.status().requeued - before.requeued == outcomes[0].job.attempt


def test_sigkill_while_holding_a_job(simple) -> None:
    farm = make_farm(2)
    observer = FeedbackObserver(farm)
    try:
        job = long_job(simple, time_limit=2.0)
        victim: dict[str, object] = {}
        fed: dict[tuple[str, int], int] = {}
        backend = farm.backend

        def on_feedback(j, samples, tags) -> None:
            fed[(j.job_id, j.attempt)] = fed.get((j.job_id, j.attempt), 0) + len(tags)
            if j.job_id == "long" and j.attempt == 0 and "pid" not in victim:
                uid = next(e.job_id for e in backend.feedback_ledger() if e.attempt == 0)
                owner = backend.owner_of(uid)
                victim.update(uid=uid, owner=owner, pid=backend.worker_pid(owner))
                os.kill(victim["pid"], signal.SIGKILL)

        outcomes = backend.solve_jobs(simple, [job] + quick_jobs(simple, 2), on_feedback)
        out = outcomes[0]
        assert out.result is not None and out.job.attempt == 1  # requeued once
        assert out.result.status is MotionStatus.TIMEOUT
        # siblings: solved, or withdrawn when the long job's timeout failed the sequence
        assert all(o.result is None or o.result.solved for o in outcomes[1:])
        st = farm.coordinator.status()
        gone = [w for w in st.workers if w.worker_id == victim["owner"]]
        assert gone and not gone[0].alive
        assert len(st.alive_workers) == 1 and st.requeued == 1
        # exact accounting: on_feedback saw the sum of the accepted attempts' feedback
        ledger = {(e.job_id, e.attempt): e for e in backend.feedback_ledger()}
        uid = victim["uid"]
        assert ledger[(uid, 1)].result_accepted and not ledger[(uid, 0)].result_accepted
        assert fed[("long", 1)] == ledger[(uid, 1)].n_samples == out.result.n_samples
        assert fed[("long", 0)] == ledger[(uid, 0)].n_samples > 0
        # everything the killed attempt sent arrived before its token vanished
        wait_until(lambda: observer.samples(uid, 1) == out.result.n_samples, 5, "observer")
        assert observer.samples(uid, 0) == ledger[(uid, 0)].n_samples
        assert sum(fed.values()) == sum(e.n_samples for e in ledger.values())
    finally:
        observer.close()
        farm.close()


@pytest.mark.slow
def test_plan_succeeds_when_a_worker_is_killed(simple) -> None:
    """The planning loop on the farm; the worker holding the first streamed job is killed."""
    farm = make_farm(2)
    try:
        backend = farm.backend
        killed = threading.Event()
        totals = {"fed": 0}

        class KillingBackend:  # the real backend; kills a worker on the first batch
            accepts_counts = False

            def solve_jobs(self, problem, jobs, on_feedback):
                def wrapped(job, samples, tags):
                    totals["fed"] += len(tags)
                    if not killed.is_set():
                        for e in backend.feedback_ledger():
                            owner = backend.owner_of(e.job_id)
                            if owner is not None:
                                os.kill(backend.worker_pid(owner), signal.SIGKILL)
                                killed.set()
                                break
                    on_feedback(job, samples, tags)
                return backend.solve_jobs(problem, jobs, wrapped)

            def close(self) -> None:
                pass

        planner = make_task_planner("mtg-repmap", simple, seed=0)
        result = solve_problem(simple, planner, KillingBackend(),
                               LoopOptions(max_loops=30, time_limit=2.0, seed=0))
        assert killed.is_set() and result.success
        wait_until(lambda: len(farm.coordinator.status().alive_workers) == 1, 10, "death")
        st = farm.coordinator.status()
        assert sum(not w.alive for w in st.workers) == 1
        assert totals["fed"] == sum(e.n_samples for e in backend.feedback_ledger())
    finally:
        farm.close()
