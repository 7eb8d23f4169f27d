"""Item 4 of issue 12, as a user runs it: ``folifarm up`` restarts a killed worker and
leaves no orphan when it is killed itself; a client whose coordinator dies gets a clear
error (exit code 3 from the CLI); ``folifarm coordinator --state DIR`` reports a plan that
was in flight at a crash as ``interrupted`` to a client that sends it again."""

from __future__ import annotations

import os
import secrets
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from folifarm.client import FarmClient, FarmError, FarmUnreachableError
from folifarm.farm import free_port
from folifarm.shared.messages import ErrorCode
from folifarm.shared.zenoh_config import ZenohFlags

from .conftest import wait_until

pytestmark = pytest.mark.slow
FOLIFARM = [sys.executable, "-m", "folifarm.cli"]


def _gone(pid: int) -> bool:
    """Whether ``pid`` has exited (no process, or a zombie waiting for its reaper)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return True
    return state in ("Z", "X")


def _start(*args: str) -> subprocess.Popen:
    proc = subprocess.Popen([*FOLIFARM, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    line = proc.stdout.readline()
    assert "endpoint" in line, line + proc.stderr.read()
    return proc


def _solve_in_thread(ep: str, prefix: str, out: list) -> threading.Thread:
    """A plan that stays in flight (every motion job times out at once, many loops)."""
    def run() -> None:
        try:
            with FarmClient.connect(ep, flags=ZenohFlags(prefix=prefix)) as c:
                out.append(c.request("simple", max_loops=100_000, time_limit=1e-3,
                                     timeout=120))
        except Exception as exc:
            out.append(exc)
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_up_restarts_a_dead_worker_and_leaves_no_orphans(built_problems) -> None:
    built_problems("simple")
    ep, prefix = f"tcp/127.0.0.1:{free_port()}", f"sup-{secrets.token_hex(3)}"
    up = _start("up", "--workers", "2", "--listen", ep, "--prefix", prefix)
    try:
        with FarmClient.connect(ep, flags=ZenohFlags(prefix=prefix)) as c:

            def alive_pids() -> set[int]:
                """Pids of the alive workers that have sent a heartbeat (a worker counts
                alive from its liveliness token, its pid comes with its first beat)."""
                return {w.pid for w in c.status().alive_workers if w.pid is not None}

            c.wait_for_workers(2, timeout=90)
            wait_until(lambda: len(alive_pids()) == 2, 90, "both workers' first heartbeats")
            pids = alive_pids()
            victim = min(pids)
            os.kill(victim, signal.SIGKILL)
            wait_until(lambda: len(alive_pids() - pids) == 1, 90, "a restarted worker")
            assert _gone(victim)  # reaped by `up`, not left <defunct>
            wait_until(lambda: len(alive_pids()) == 2, 30, "two workers again")
            pids = alive_pids()
            assert victim not in pids
        out: list = []
        t = _solve_in_thread(ep, prefix, out)
        with FarmClient.connect(ep, flags=ZenohFlags(prefix=prefix)) as c:
            wait_until(lambda: c.status().problems_in_flight, 30, "the plan in flight")
        t0 = time.monotonic()
        up.kill()  # kill -9 of `folifarm up` mid-solve
        up.wait(timeout=10)
        t.join(timeout=30)
        (err,) = out
        assert isinstance(err, FarmUnreachableError) and err.code == "coordinator_gone"
        assert "went away" in str(err) and time.monotonic() - t0 < 30
        wait_until(lambda: all(_gone(p) for p in pids), 30, "the workers to exit")
    finally:
        if up.poll() is None:
            up.kill()
            up.wait(timeout=10)


def test_a_plan_in_flight_at_a_crash_is_reported_interrupted(built_problems, tmp_path) -> None:
    built_problems("simple")
    ep, prefix = f"tcp/127.0.0.1:{free_port()}", f"st-{secrets.token_hex(3)}"
    state = str(tmp_path / "state")
    args = ("coordinator", "--listen", ep, "--prefix", prefix, "--state", state)
    coord = _start(*args)  # no workers: the plan stays in flight
    try:
        out: list = []
        t = _solve_in_thread(ep, prefix, out)
        wait_until(lambda: list((tmp_path / "state" / "inflight").glob("*.json")), 30,
                   "the plan recorded in flight")
        coord.kill()
        coord.wait(timeout=10)
        t.join(timeout=30)
        assert isinstance(out[0], FarmUnreachableError)
        coord = _start(*args)  # restarted on the same state
        assert list((tmp_path / "state" / "interrupted").glob("*.json"))
        out.clear()
        t = _solve_in_thread(ep, prefix, out)  # the client asks again
        t.join(timeout=30)
        (err,) = out
        assert isinstance(err, FarmError) and err.code is ErrorCode.INTERRUPTED
        assert "not resumed" in str(err)
        # asked once more, it is planned anew (in flight again)
        t = _solve_in_thread(ep, prefix, out)
        with FarmClient.connect(ep, flags=ZenohFlags(prefix=prefix)) as c:
            wait_until(lambda: c.status().problems_in_flight, 30, "the plan in flight again")
    finally:
        coord.send_signal(signal.SIGTERM)
        coord.wait(timeout=30)


def test_the_cli_exits_3_when_no_coordinator_answers() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    r = subprocess.run([*FOLIFARM, "client", "status", "--connect", ep, "--timeout", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 3, r.stderr
    assert "Unable to connect" in r.stderr
