"""Counted feedback in the job book (issue 14), without Zenoh: counted batches across seq
gaps and late arrivals, the result's counts making an attempt's total exact, raw gaps
counted and recovered from the result, feedback as a sign of life."""

from __future__ import annotations

import numpy as np

from folifarm.coordinator.dispatch import DispatchOptions
from folifarm.coordinator.dispatch.events import Counts, Feedback, Finished
from folifarm.shared.components import N_TAGS
from folifarm.shared.messages import FeedbackBatch, JobResultMessage
from folifarm.shared.motion_result import MotionStatus

from .test_book import DOF, Farm, batch, job, result

K = 6


def counted(uid: str, attempt: int, seq: int, wid: str, counts: np.ndarray) -> FeedbackBatch:
    return FeedbackBatch(uid, attempt, seq, wid, np.zeros((0, DOF)), np.zeros(0, np.uint8),
                         counts)


def open_counted(f: Farm, wid: str = "w1"):
    f.ask(wid)
    call, eff = f.book.open_call("pk", [job("a")], f.now, classifier="ck", n_components=K)
    (o,) = [e for e in eff if getattr(e, "job", None) is not None]
    assert o.job.classifier == "ck"
    return o.job


def test_counted_batches_survive_gaps_and_the_result_makes_the_total_exact() -> None:
    f = Farm()
    j = open_counted(f)
    rng = np.random.default_rng(0)
    parts = [rng.integers(0, 50, (K, N_TAGS)) for _ in range(4)]
    f.run(f.book.feedback(counted(j.job_id, 0, 0, "w1", parts[0]), f.now))
    # batch 1 is lost; batch 2 arrives: accepted, one gap counted
    f.run(f.book.feedback(counted(j.job_id, 0, 2, "w1", parts[2]), f.now))
    assert f.book.seq_gaps == 1
    # batch 1 arrives late (after 2): dropped, never double counted
    f.run(f.book.feedback(counted(j.job_id, 0, 1, "w1", parts[1]), f.now))
    f.run(f.book.feedback(counted(j.job_id, 0, 3, "w1", np.ones((K + 1, N_TAGS), int)),
                          f.now))  # another K: dropped
    assert f.book.batches_dropped == 2
    f.run(f.book.feedback(counted(j.job_id, 0, 3, "w1", parts[3]), f.now))
    total = sum(parts)
    res = result(MotionStatus.TIMEOUT, 0)
    taken, eff = f.book.result(JobResultMessage(j.job_id, 0, "w1", res, 4, total), f.now)
    f.run(eff)
    assert taken
    got = [e for e in f.delivered if isinstance(e, Counts)]
    np.testing.assert_array_equal(sum(e.counts for e in got), total)
    assert isinstance(f.delivered[-1], Finished)
    (entry,) = f.book.feedback_ledger()
    assert entry.result_accepted and entry.n_samples == int(total.sum())
    st = f.book.status(f.now)
    assert st.seq_gaps == 1 and st.batches_dropped == 2
    assert st.samples_ingested == int(total.sum())


def test_a_counted_result_of_another_component_count_is_ignored() -> None:
    f = Farm()
    j = open_counted(f)
    res = result(MotionStatus.TIMEOUT, 0)
    bad = np.ones((K + 2, N_TAGS), np.int64)
    taken, _ = f.book.result(JobResultMessage(j.job_id, 0, "w1", res, 0, bad), f.now)
    assert not taken and f.book.results_ignored == 1


def test_requeued_attempt_restarts_the_counts() -> None:
    f = Farm()
    j = open_counted(f)
    f.run(f.book.feedback(counted(j.job_id, 0, 0, "w1", np.full((K, N_TAGS), 3)), f.now))
    f.run(f.book.token("w1", False, f.now))  # the worker died
    j2 = f.ask("w2")
    assert j2.attempt == 1
    total = np.full((K, N_TAGS), 2)
    res = result(MotionStatus.SOLVED, 0)
    taken, eff = f.book.result(JobResultMessage(j.job_id, 1, "w2", res, 0, total), f.now)
    f.run(eff)
    got = [e for e in f.delivered if isinstance(e, Counts)]
    assert [int(e.counts.sum()) for e in got] == [3 * K * N_TAGS, 2 * K * N_TAGS]
    ledger = {(e.attempt, e.result_accepted): e.n_samples for e in f.book.feedback_ledger()}
    assert ledger == {(0, False): 3 * K * N_TAGS, (1, True): 2 * K * N_TAGS}


def test_a_raw_gap_is_counted_and_its_samples_come_with_the_result() -> None:
    f = Farm()
    f.ask("w1")
    _, eff = f.book.open_call("pk", [job("a")], f.now)
    j = [e.job for e in eff if getattr(e, "job", None) is not None][0]
    res = result(MotionStatus.TIMEOUT, 9)
    f.run(f.book.feedback(batch(j.job_id, 0, 0, "w1", res.samples[:3]), f.now))
    f.run(f.book.feedback(batch(j.job_id, 0, 2, "w1", res.samples[6:]), f.now))  # 1 lost
    assert f.book.seq_gaps == 1 and f.book.batches_dropped == 1
    f.finish(j, "w1", res)
    fed = [e for e in f.delivered if isinstance(e, Feedback)]
    np.testing.assert_array_equal(np.vstack([e.samples for e in fed]), res.samples)
    assert f.book.feedback_ledger()[0].n_samples == 9


def test_accepted_feedback_keeps_a_silent_worker_alive() -> None:
    f = Farm(DispatchOptions(heartbeat_timeout=1.0))
    j = open_counted(f)
    f.silent.add("w1")  # its heartbeats are stuck behind a flood
    for k in range(5):
        f.run(f.book.feedback(counted(j.job_id, 0, k, "w1", np.ones((K, N_TAGS), int)),
                              f.now))
        f.tick(0.6)  # 3 s in all without a heartbeat
    assert f.book.requeued == 0 and f.book.owner_of(j.job_id) == "w1"
    f.tick(1.2)  # silent and no feedback either: hung
    assert f.book.requeued == 1


def test_dispatch_options_are_validated() -> None:
    import pytest

    with pytest.raises(ValueError, match="heartbeat_timeout"):
        DispatchOptions(heartbeat_timeout=0)
    with pytest.raises(ValueError, match="max_pending_samples"):
        DispatchOptions(max_pending_samples=0)


def test_a_heartbeat_read_after_the_token_vanished_revives_nobody() -> None:
    from .test_book import hb

    f = Farm()
    j = open_counted(f)
    f.run(f.book.token("w1", False, f.now))  # SIGKILL: the token vanishes, job requeued
    f.run(f.book.heartbeat(hb("w1"), f.now))  # a beat sent before, drained after
    assert not f.book.registry.find("w1").alive
    f.run(f.book.token("w1", True, f.now))  # the same process reconnected
    f.run(f.book.heartbeat(hb("w1"), f.now))
    assert f.book.registry.find("w1").alive and f.book.attempt_of(j.job_id) == 1
