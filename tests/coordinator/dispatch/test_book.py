"""The job book's rules without Zenoh, threads or a real clock: the scenarios of the farm's
dispatch and hung-worker tests, in milliseconds (time is a number passed in)."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.coordinator.dispatch import DispatchOptions, JobBook, JobPhase
from folifarm.coordinator.dispatch.events import (
    Deliver,
    Feedback,
    Finished,
    SendCancel,
    SendOffer,
    Withdrawn,
)
from folifarm.shared.messages import (
    FeedbackBatch,
    JobResultMessage,
    WorkerHeartbeat,
    WorkerState,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.problem import ManifoldRef

DOF = 7
OPTS = DispatchOptions(hold_seconds=1.0, heartbeat_timeout=3.0, cancel_grace=5.0)


def job(name: str, seed: int = 0) -> MotionJob:
    z = np.zeros(DOF)
    return MotionJob(name, "", ManifoldRef(0, 0), z, z + 0.1, np.zeros((0, DOF)),
                     np.zeros((0, DOF, DOF)), 0.0, 2.0, seed)


def result(status: MotionStatus, n: int, offset: float = 0.0) -> MotionResult:
    samples = np.arange(n * DOF, dtype=float).reshape(n, DOF) + offset
    path = np.zeros((2, DOF)) if status is MotionStatus.SOLVED else np.zeros((0, DOF))
    return MotionResult(status, path, 0.0, 1, 0.1, samples, np.zeros(n, np.uint8))


def batch(uid: str, attempt: int, seq: int, wid: str, samples: np.ndarray) -> FeedbackBatch:
    return FeedbackBatch(uid, attempt, seq, wid, samples, np.zeros(len(samples), np.uint8))


def hb(wid: str) -> WorkerHeartbeat:
    return WorkerHeartbeat(wid, "host", 1, 0.0, 0, WorkerState.IDLE)


def offers(effects) -> list[SendOffer]:
    return [e for e in effects if isinstance(e, SendOffer)]


def events(effects) -> list:
    return [e.event for e in effects if isinstance(e, Deliver)]


class Farm:
    """A book, a fake clock and helpers: ``ask(wid)`` returns the job offered (or None).
    Every worker that asked heartbeats at each :meth:`tick`, except those in ``silent``.
    ``leases``: the book's lease tokens (``False``: every offer's token is empty, so the
    helpers' messages, which carry none, count; the lease tests use real tokens)."""

    def __init__(self, options: DispatchOptions = OPTS, leases: bool = False) -> None:
        self.book = JobBook(options, "c", new_lease=None if leases else (lambda: ""))
        self.now = 0.0
        self.delivered: list = []
        self.beating: set[str] = set()
        self.silent: set[str] = set()

    def run(self, effects) -> list:
        self.delivered += events(effects)
        return effects

    def ask(self, wid: str) -> MotionJob | None:
        self.beating.add(wid)
        eff = self.run(self.book.job_request(wid, wid, self.now))
        got = [o.job for o in offers(eff) if o.token == wid]
        return got[0] if got else None

    def tick(self, dt: float) -> list:
        self.now += dt
        for w in sorted(self.beating - self.silent):
            self.run(self.book.heartbeat(hb(w), self.now))
        return self.run(self.book.tick(self.now))

    def finish(self, j: MotionJob, wid: str, res: MotionResult) -> bool:
        taken, eff = self.book.result(JobResultMessage(j.job_id, j.attempt, wid, res, 0),
                                      self.now)
        self.run(eff)
        return taken


def test_pull_dispatch_offers_each_job_to_exactly_one_worker() -> None:
    f = Farm()
    assert f.ask("w1") is None  # held: nothing queued yet
    call, eff = f.book.open_call("pk", [job("a"), job("b")], f.now)
    (o,) = offers(eff)  # the held request gets the first job
    assert o.token == "w1" and o.job.problem_key == "pk" and o.job.attempt == 0
    b = f.ask("w2")
    assert b is not None and b.job_id != o.job.job_id
    assert f.ask("w3") is None and f.book.status(f.now).running_jobs == 2
    # the held request of w3 expires after hold_seconds with an empty offer
    assert offers(f.tick(0.5)) == []
    assert offers(f.tick(0.6)) == [SendOffer("w3", None)]


def test_owner_lost_requeues_with_attempt_plus_one_and_ignores_the_late_result() -> None:
    f = Farm()
    f.ask("w1")
    call, eff = f.book.open_call("pk", [job("long", seed=7)], f.now)
    first = offers(eff)[0].job
    uid = first.job_id
    f.run(f.book.feedback(batch(uid, 0, 0, "w1", np.ones((4, DOF))), f.now))
    f.run(f.book.token("w1", False, f.now))  # SIGKILL: the token vanishes
    assert f.book.phase_of(uid) is JobPhase.QUEUED and f.book.attempt_of(uid) == 1
    second = f.ask("w2")
    assert second.job_id == uid and second.attempt == 1 and second.seed != first.seed
    # the dead attempt's late batch and result are ignored
    f.run(f.book.feedback(batch(uid, 0, 1, "w1", np.ones((3, DOF))), f.now))
    assert not f.finish(first, "w1", result(MotionStatus.SOLVED, 9))
    assert f.book.batches_dropped == 1 and f.book.results_ignored == 1
    # attempt 1: one batch streamed, then the result with 5 samples in all
    res = result(MotionStatus.TIMEOUT, 5)
    f.run(f.book.feedback(batch(uid, 1, 0, "w2", res.samples[:2]), f.now))
    assert f.finish(second, "w2", res)
    fed = [e for e in f.delivered if isinstance(e, Feedback)]
    assert [(e.job.attempt, len(e.tags)) for e in fed] == [(0, 4), (1, 2), (1, 3)]
    np.testing.assert_array_equal(np.vstack([e.samples for e in fed[1:]]), res.samples)
    (done,) = [e for e in f.delivered if isinstance(e, Finished)]
    assert done.job.attempt == 1 and done.result is res
    ledger = {(e.job_id, e.attempt): e for e in f.book.feedback_ledger()}
    assert ledger[(uid, 0)].batch_sizes == (4,) and not ledger[(uid, 0)].result_accepted
    assert ledger[(uid, 1)].batch_sizes == (2, 3) and ledger[(uid, 1)].result_accepted
    assert sum(len(e.tags) for e in fed) == sum(e.n_samples for e in ledger.values())
    st = f.book.status(f.now)
    assert st.requeued == 1 and st.jobs_accepted == 1 and st.results_ignored == 1
    assert [w.alive for w in st.workers] == [False, True]


def test_a_hung_worker_is_requeued_by_its_heartbeats_and_its_token_does_not_revive_it() -> None:
    f = Farm()
    f.run(f.book.heartbeat(hb("w1"), f.now))
    f.ask("w1")
    f.silent.add("w1")
    _, eff = f.book.open_call("pk", [job("long")], f.now)
    uid = offers(eff)[0].job.job_id
    f.tick(2.9)
    assert f.book.attempt_of(uid) == 0
    f.tick(0.2)  # 3.1 s of silence: hung
    assert f.book.attempt_of(uid) == 1 and f.book.phase_of(uid) is JobPhase.QUEUED
    f.run(f.book.token("w1", True, f.now))  # a re-declared token alone
    assert not f.book.status(f.now).workers[0].alive
    f.run(f.book.heartbeat(hb("w1"), f.now))  # it resumes
    assert f.book.status(f.now).workers[0].alive
    assert f.book.requeued == 1


def test_a_job_request_from_its_owner_means_the_offer_was_lost() -> None:
    f = Farm()
    f.ask("w1")
    _, eff = f.book.open_call("pk", [job("a")], f.now)
    uid = offers(eff)[0].job.job_id
    again = f.ask("w1")  # it is idle, so it never got the job
    assert again.job_id == uid and again.attempt == 1 and f.book.requeued == 1


def test_cancel_expiry_runs_while_a_sibling_streams() -> None:
    """A failed job cancels its running sibling; the sibling's result never comes, and the
    withdrawal happens at the deadline although a third job streams all the time."""
    f = Farm()
    for w in ("w1", "w2", "w3"):
        f.ask(w)
    _, eff = f.book.open_call("pk", [job("bad"), job("silent"), job("chatty")], f.now)
    by_name = {o.job.job_id: o for o in offers(eff)}
    bad, silent, chatty = (by_name[f"c.{i}"].job for i in (2, 3, 4))
    # (both siblings are cancelled; the chatty one's worker streams on, as a worker does
    # until it sees the cancel, which used to postpone the deadline of the whole call)
    f.finish(bad, "w1", result(MotionStatus.INVALID_GOAL, 0))
    cancels = [e for e in f.delivered if isinstance(e, Finished)]
    assert cancels and cancels[0].result.status is MotionStatus.INVALID_GOAL
    seq = 0
    while f.now < OPTS.cancel_grace - 0.1:
        f.run(f.book.feedback(batch(chatty.job_id, 0, seq, "w3", np.ones((1, DOF))), f.now))
        seq += 1
        f.tick(0.1)
    assert not any(isinstance(e, Withdrawn) for e in f.delivered)
    f.tick(0.3)
    withdrawn = [e for e in f.delivered if isinstance(e, Withdrawn)]
    assert {e.job.job_id for e in withdrawn} == {"silent", "chatty"}
    assert f.book.owner_of(silent.job_id) is None
    # the late CANCELLED result is then ignored
    assert not f.finish(silent, "w2", result(MotionStatus.CANCELLED, 0))


def test_cancel_of_a_sequence_withdraws_queued_jobs_and_cancels_running_ones() -> None:
    f = Farm()
    f.ask("w1")
    f.ask("w2")
    _, eff = f.book.open_call("pk", [job("a"), job("b"), job("q1"), job("q2")], f.now)
    a, b = (o.job for o in offers(eff))
    taken, eff = f.book.result(JobResultMessage(a.job_id, 0, "w1",
                                                result(MotionStatus.TIMEOUT, 2), 0), f.now)
    f.run(eff)
    assert taken and [e for e in eff if isinstance(e, SendCancel)] == \
        [SendCancel((b.job_id,))]
    assert {e.job.job_id for e in f.delivered if isinstance(e, Withdrawn)} == {"q1", "q2"}
    assert f.book.status(f.now).queue_length == 0
    assert f.finish(b, "w2", result(MotionStatus.CANCELLED, 1))  # in time: accepted


def test_a_cancel_racing_the_offer() -> None:
    """The sibling is offered and cancelled before its worker runs it: the worker's
    CANCELLED result is accepted within the grace; once its owner is lost instead, the
    job is withdrawn, not requeued."""
    f = Farm()
    f.ask("w1")
    f.ask("w2")
    _, eff = f.book.open_call("pk", [job("a"), job("b")], f.now)
    a, b = (o.job for o in offers(eff))
    f.finish(a, "w1", result(MotionStatus.INVALID_START, 0))
    f.run(f.book.token("w2", False, f.now))  # its worker dies with the offer in flight
    (w,) = [e for e in f.delivered if isinstance(e, Withdrawn)]
    assert w.job.job_id == "b" and f.book.requeued == 0
    assert f.ask("w3") is None


def test_could_not_run_is_requeued_then_delivered() -> None:
    f = Farm(DispatchOptions(could_not_run_retries=1))
    f.ask("w1")
    _, eff = f.book.open_call("pk", [job("a"), job("b")], f.now)
    (a,) = (o.job for o in offers(eff))
    assert f.finish(a, "w1", result(MotionStatus.COULD_NOT_RUN, 0))
    assert f.book.attempt_of(a.job_id) == 1 and f.delivered == []  # b not withdrawn
    assert f.book.status(f.now).queue_length == 2
    again = f.ask("w1")
    assert again.job_id == a.job_id and again.attempt == 1
    assert f.finish(again, "w1", result(MotionStatus.COULD_NOT_RUN, 0))  # retries spent
    (done,) = [e for e in f.delivered if isinstance(e, Finished)]
    assert done.result.status is MotionStatus.COULD_NOT_RUN and f.book.jobs_accepted == 1


def test_a_job_that_loses_worker_after_worker_is_dead_lettered_after_max_attempts() -> None:
    """Issue 25, item 2: every requeue reason counts toward ``max_attempts`` (here a
    worker's token vanishing each time it takes the job, as when a poison job kills its
    worker); then the job is delivered as ``COULD_NOT_RUN`` and its call's other jobs are
    withdrawn, instead of going round the farm for ever."""
    f = Farm(DispatchOptions(max_attempts=3))
    f.ask("w0")
    _, eff = f.book.open_call("pk", [job("poison"), job("b")], f.now)
    uid = offers(eff)[0].job.job_id
    for i in range(3):
        if i:
            assert f.ask(f"w{i}").job_id == uid
        assert f.delivered == []
        f.run(f.book.token(f"w{i}", False, f.now))  # the worker died on it
    done = [e for e in f.delivered if isinstance(e, Finished)]
    assert [(d.job.job_id, d.job.attempt, d.result.status) for d in done] == [
        ("poison", 2, MotionStatus.COULD_NOT_RUN)]
    assert "dead letter after 3 attempts" in done[0].result.message
    assert any(isinstance(e, Withdrawn) for e in f.delivered)  # job b
    assert f.book.requeued == 2 and f.book.dead_letters == 1
    assert f.book.phase_of(uid) is JobPhase.DONE


def test_feedback_out_of_order_or_from_a_stranger_is_dropped() -> None:
    f = Farm()
    f.ask("w1")
    _, eff = f.book.open_call("pk", [job("a")], f.now)
    uid = offers(eff)[0].job.job_id
    ones = np.ones((2, DOF))
    f.run(f.book.feedback(batch(uid, 0, 1, "w1", ones), f.now))  # seq 1 before 0
    f.run(f.book.feedback(batch(uid, 0, 0, "w9", ones), f.now))  # not the owner
    f.run(f.book.feedback(batch(uid, 0, 0, "w1", np.ones((2, 3))), f.now))  # wrong dof
    f.run(f.book.feedback(batch("nope", 0, 0, "w1", ones), f.now))
    assert f.book.batches_dropped == 4 and f.delivered == []
    f.run(f.book.feedback(batch(uid, 0, 0, "w1", ones), f.now))
    assert len(f.delivered) == 1


def test_close_call_cancels_its_running_jobs_and_forgets_them() -> None:
    f = Farm()
    f.ask("w1")
    call, eff = f.book.open_call("pk", [job("a"), job("b")], f.now)
    uid = offers(eff)[0].job.job_id
    assert f.book.close_call(call) == [SendCancel((uid,))]
    st = f.book.status(f.now)
    assert st.queue_length == 0 and st.running_jobs == 0 and f.book.owner_of(uid) is None
    assert f.book.status(f.now).workers[0].current_job is None


@pytest.mark.parametrize("present", [True, False])
def test_status_of_a_worker_known_only_from_its_requests_has_no_host_or_pid(present) -> None:
    f = Farm()
    f.ask("w1")
    f.run(f.book.token("w1", present, f.now))
    (w,) = f.book.status(f.now).workers
    assert (w.host, w.pid, w.current_job, w.seconds_since_heartbeat) == (None, None, None, -1)
    assert w.alive is present


def test_an_owner_that_never_heartbeats_loses_its_job() -> None:
    f = Farm()
    f.ask("w1")
    f.silent.add("w1")  # a worker with no heartbeat (and no token) at all
    _, eff = f.book.open_call("pk", [job("a")], f.now)
    uid = offers(eff)[0].job.job_id
    f.tick(2.9)
    assert f.book.attempt_of(uid) == 0
    f.tick(0.2)
    assert f.book.phase_of(uid) is JobPhase.QUEUED and f.book.requeued == 1
    assert f.ask("w1") is None  # it gets nothing more until it heartbeats
    again = f.ask("w2")
    assert again.job_id == uid and again.attempt == 1


def refuse(f: Farm, j: MotionJob, wid: str, why: str = "bad path") -> list:
    taken, eff = f.book.reject(JobResultMessage(j.job_id, j.attempt, wid,
                                                result(MotionStatus.SOLVED, 3), 0), why, f.now)
    assert not taken
    return f.run(eff)


def test_a_refused_result_flags_its_worker_and_requeues_the_job_elsewhere() -> None:
    f = Farm(DispatchOptions(rejected_retries=1, quarantine_after=2))
    f.run(f.book.heartbeat(hb("honest"), f.now))  # known, not asking yet
    f.ask("liar")
    _, eff = f.book.open_call("pk", [job("a"), job("b")], f.now)
    (a,) = (o.job for o in offers(eff))
    refuse(f, a, "liar")
    assert f.book.attempt_of(a.job_id) == 1 and f.delivered == []
    # the liar asks again: it gets b, never a; an honest worker gets a
    b = f.ask("liar")
    assert b.job_id != a.job_id
    again = f.ask("honest")
    assert again.job_id == a.job_id and again.attempt == 1
    refuse(f, b, "liar")  # second refusal: quarantined, b requeued
    st = f.book.status(f.now)
    liar = next(w for w in st.workers if w.worker_id == "liar")
    assert liar.results_refused == 2 and liar.quarantined and liar.last_refusal == "bad path"
    assert st.results_refused == 2
    assert f.ask("liar") is None
    # the honest worker's refused result spends a's last retry: delivered, never a path
    refuse(f, again, "honest", "waypoint 3 is in collision")
    (done,) = [e for e in f.delivered if isinstance(e, Finished)]
    assert done.result.status is MotionStatus.COULD_NOT_RUN and len(done.result.path) == 0
    assert "waypoint 3" in done.result.message
    assert not [e for e in f.delivered if isinstance(e, Feedback)]  # its samples neither


def test_a_stale_refusal_is_ignored() -> None:
    f = Farm()
    f.ask("w1")
    _, eff = f.book.open_call("pk", [job("a")], f.now)
    (a,) = (o.job for o in offers(eff))
    refuse(f, replace_attempt(a, 5), "w1")
    assert f.book.results_rejected == 0 and f.book.results_ignored == 1


def replace_attempt(j: MotionJob, attempt: int) -> MotionJob:
    from dataclasses import replace

    return replace(j, attempt=attempt)


def test_gone_workers_expire_and_the_registry_is_bounded() -> None:
    f = Farm(DispatchOptions(forget_workers_after=10.0, max_workers=2))
    f.ask("w1")
    f.ask("w2")
    assert f.ask("w3") is None and len(f.book.status(f.now).workers) == 2
    f.run(f.book.token("w1", False, f.now))
    f.silent |= {"w1", "w3"}
    f.tick(5.0)
    assert len(f.book.status(f.now).workers) == 2  # gone, not yet forgotten
    f.tick(5.5)
    assert [w.worker_id for w in f.book.status(f.now).workers] == ["w2"]
    f.ask("w3")
    assert [w.worker_id for w in f.book.status(f.now).workers] == ["w2", "w3"]


def test_a_refused_job_with_no_other_worker_is_delivered_not_stuck() -> None:
    f = Farm(DispatchOptions(refused_wait=5.0))
    f.ask("only")
    _, eff = f.book.open_call("pk", [job("a")], f.now)
    (a,) = (o.job for o in offers(eff))
    refuse(f, a, "only")
    for _ in range(50):  # it waits refused_wait s for another worker
        f.tick(0.1)
    assert f.book.phase_of(a.job_id) is JobPhase.QUEUED and f.delivered == []
    for _ in range(11):
        f.tick(0.1)
    (done,) = [e for e in f.delivered if isinstance(e, Finished)]
    assert done.result.status is MotionStatus.COULD_NOT_RUN
    assert "no other worker" in done.result.message


def test_results_and_feedback_count_only_with_their_offer_s_lease() -> None:
    """Issue 26, items 1 and 3: an offer carries an unguessable lease token; a result or a
    batch under the owner's id without it (framing, forged failures, fake feedback) is
    ignored and never reaches verification, so it cannot get the owner quarantined."""
    f = Farm(leases=True)
    f.ask("w1")
    _, eff = f.book.open_call("pk", [job("a")], f.now)
    (o,) = offers(eff)
    assert len(o.job.lease) == 32
    forged = JobResultMessage(o.job.job_id, 0, "w1", result(MotionStatus.SOLVED, 0), 0)
    assert f.book.job_of_result(forged) is None  # the adapter verifies nothing
    assert not f.book.result(forged, f.now)[0]
    fake_fail = JobResultMessage(o.job.job_id, 0, "w1", result(MotionStatus.TIMEOUT, 3), 0,
                                 lease="0" * 32)
    assert not f.book.result(fake_fail, f.now)[0]
    bad = batch(o.job.job_id, 0, 0, "w1", np.ones((2, DOF)))
    assert f.run(f.book.feedback(bad, f.now)) == [] and f.book.batches_dropped == 1
    good = FeedbackBatch(o.job.job_id, 0, 0, "w1", np.ones((2, DOF)), np.zeros(2, np.uint8),
                         lease=o.job.lease)
    assert events(f.book.feedback(good, f.now))
    st = f.book.status(f.now)
    assert st.results_ignored == 2 and st.workers[0].results_refused == 0
    assert f.book.phase_of(o.job.job_id) is JobPhase.RUNNING
    taken, _ = f.book.result(JobResultMessage(o.job.job_id, 0, "w1",
                                              result(MotionStatus.TIMEOUT, 2), 1,
                                              lease=o.job.lease), f.now)
    assert taken and f.book.jobs_accepted == 1


def test_a_hoarded_offer_is_requeued_when_its_lease_runs_out() -> None:
    """Issue 26, item 2: a worker that heartbeats but never answers its job loses it at
    the job's time limit plus ``lease_grace``; the job goes to another worker, and the
    hoarder's late result (its old lease) is ignored."""
    f = Farm(DispatchOptions(lease_grace=5.0), leases=True)
    f.ask("hoarder")
    _, eff = f.book.open_call("pk", [job("a")], f.now)
    (o,) = offers(eff)
    f.beating.add("w2")
    for _ in range(6):  # 6 s of heartbeats: still within 2 s + 5 s
        f.tick(1.0)
    assert f.book.phase_of(o.job.job_id) is JobPhase.RUNNING and f.book.leases_expired == 0
    f.tick(1.5)  # 7.5 s
    assert f.book.leases_expired == 1
    again = f.ask("w2")
    assert again.job_id == o.job.job_id and again.attempt == 1 and again.lease != o.job.lease
    late = JobResultMessage(o.job.job_id, 0, "hoarder", result(MotionStatus.TIMEOUT, 1), 0,
                            lease=o.job.lease)
    assert not f.book.result(late, f.now)[0]
    assert f.book.status(f.now).workers[0].alive  # heartbeats still count it alive


def test_a_quarantine_expires() -> None:
    """Issue 26: quarantine is not for ever (a worker fixed or wrongly flagged comes back
    after ``quarantine_seconds``, its refusal count reset)."""
    f = Farm(DispatchOptions(quarantine_after=1, rejected_retries=0,
                             quarantine_seconds=60.0))
    f.ask("w1")
    _, eff = f.book.open_call("pk", [job("a"), job("b")], f.now)
    (a,) = (o.job for o in offers(eff))
    refuse(f, a, "w1")
    assert f.book.status(f.now).workers[0].quarantined and f.ask("w1") is None
    f.tick(59.0)
    assert f.book.status(f.now).workers[0].quarantined
    f.tick(2.0)
    (w,) = f.book.status(f.now).workers
    assert not w.quarantined and w.results_refused == 0


def test_a_flood_of_fake_worker_ids_cannot_lock_out_a_real_worker() -> None:
    """Issue 26, item 5: the registry is bounded, and when full the stalest entry holding
    no job makes room (a flood of ids sent once is silent after ``heartbeat_timeout``);
    a worker holding a job is never evicted."""
    f = Farm(DispatchOptions(max_workers=50))
    f.ask("busy")
    f.book.open_call("pk", [job("a")], f.now)
    for i in range(200):  # the flood: one heartbeat per fake id
        f.run(f.book.heartbeat(hb(f"ghost{i}"), f.now))
    assert len(f.book.status(f.now).workers) == 50
    assert f.ask("real") is None and "real" not in {w.worker_id for w in
                                                    f.book.status(f.now).workers}
    f.now += 3.5  # the ghosts fall silent (the busy worker keeps beating)
    f.run(f.book.heartbeat(hb("busy"), f.now))
    f.run(f.book.heartbeat(hb("real"), f.now))
    ids = {w.worker_id for w in f.book.status(f.now).workers}
    assert {"real", "busy"} <= ids and len(ids) == 50
    assert f.book.status(f.now).running_jobs == 1


def test_jobs_queued_with_no_worker_alive_fail_after_no_worker_wait() -> None:
    """Issue 25: a call on a farm whose workers all died ends with ``COULD_NOT_RUN``
    after ``no_worker_wait`` s instead of waiting for ever; a worker alive resets it."""
    f = Farm(DispatchOptions(no_worker_wait=10.0))
    f.ask("w1")
    f.book.open_call("pk", [job("a"), job("b"), job("c")], f.now)
    f.run(f.book.token("w1", False, f.now))  # its only worker dies with job a
    f.tick(9.0)
    f.tick(0.5)
    assert f.delivered == [] and f.book.status(f.now).queue_length == 3
    f.ask("w2")  # a worker joins (and takes a): the clock restarts
    f.tick(0.5)
    f.run(f.book.token("w2", False, f.now))
    f.tick(1.0)  # the clock starts again here
    f.tick(9.5)
    assert f.delivered == []  # 9.5 s since: it would have failed without the restart
    f.tick(1.0)
    done = [e for e in f.delivered if isinstance(e, Finished)]
    assert done and all(d.result.status is MotionStatus.COULD_NOT_RUN for d in done)
    assert "no worker alive" in done[0].result.message
    assert f.book.status(f.now).queue_length == 0
