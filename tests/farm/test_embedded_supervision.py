"""Issue 25: the embedded farm (``folifarm solve``, :meth:`Farm.local`) supervises its
workers as ``folifarm up`` does: a worker process killed mid-solve is restarted and the
solve's jobs still get planned; nothing is printed on stdout (a ``--json`` result)."""

from __future__ import annotations

import os
import signal

import pytest

from folifarm.farm import embedded_farm

from .conftest import quick_jobs, wait_until

pytestmark = pytest.mark.slow


def test_a_killed_worker_of_the_embedded_farm_is_restarted(simple, capfd) -> None:
    with embedded_farm(1) as farm:
        farm.wait_for_workers(1, timeout=120)
        (w,) = farm.coordinator.status().alive_workers
        os.kill(farm.processes[0].pid, signal.SIGKILL)
        wait_until(lambda: any(x.alive and x.worker_id != w.worker_id
                               for x in farm.coordinator.status().workers), 120,
                   "a restarted worker")
        assert farm.processes and farm.processes[0].pid != w.pid
        outcomes = farm.backend.solve_jobs(simple, quick_jobs(simple, 2), lambda *a: None)
        assert all(o.result is not None and o.result.solved for o in outcomes)
    assert "restarting" not in capfd.readouterr().out
