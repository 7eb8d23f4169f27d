"""The worker supervisor's restarts and back-off, with fake processes and a fake clock."""

from __future__ import annotations

from folifarm.supervise import Supervisor


class FakeProcess:
    n = 0

    def __init__(self) -> None:
        FakeProcess.n += 1
        self.pid = FakeProcess.n
        self.alive = True
        self.exitcode: int | None = None
        self.joined = False

    def is_alive(self) -> bool:
        return self.alive

    def join(self, timeout: float | None = None) -> None:
        self.joined = True

    def die(self) -> None:
        self.alive, self.exitcode = False, -9


def test_a_dead_worker_is_reaped_and_restarted_with_doubling_backoff() -> None:
    now = [0.0]
    started: list[FakeProcess] = []

    def start() -> FakeProcess:
        started.append(FakeProcess())
        return started[-1]

    first = [FakeProcess(), FakeProcess()]
    sup = Supervisor(start, first, initial=1.0, maximum=4.0, stable_after=60.0,
                     clock=lambda: now[0])
    first[0].die()
    sup.poll()
    assert first[0].joined and sup.processes == [first[1]] and not started
    now[0] = 0.9
    sup.poll()
    assert not started
    now[0] = 1.0
    sup.poll()
    assert len(started) == 1 and sup.processes == [started[0], first[1]]
    # dies quickly again: 2 s, then 4 s, then capped at 4 s
    for wait in (2.0, 4.0, 4.0):
        sup.processes[0].die()
        sup.poll()
        now[0] += wait - 0.1
        sup.poll()
        assert sup.processes == [first[1]]
        now[0] += 0.1
        sup.poll()
        assert len(sup.processes) == 2
    # a worker that lived long enough resets the back-off
    now[0] += 100.0
    sup.processes[0].die()
    sup.poll()
    now[0] += 1.0
    sup.poll()
    assert len(sup.processes) == 2 and sup.restarts == 5
