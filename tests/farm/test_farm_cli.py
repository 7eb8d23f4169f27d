"""End to end as a user runs it: ``folifarm up`` + ``folifarm client``, a raw-msgpack client
(docs/protocol.md), several problems in flight, and the embedded farm of ``folifarm solve``."""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
import threading
from pathlib import Path

import msgpack
import pytest
import zenoh

from folifarm.client import FarmClient
from folifarm.farm import free_port
from folifarm.shared.zenoh_config import ZenohFlags

from .conftest import wait_until

pytestmark = pytest.mark.slow
FOLIFARM = [sys.executable, "-m", "folifarm.cli"]


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*FOLIFARM, *args], capture_output=True, text=True, timeout=timeout,
                          env=os.environ.copy())


@pytest.fixture(scope="module")
def up(built_problems):
    built_problems("simple")  # built once into the session cache the farm reads
    ep = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"cli-{secrets.token_hex(3)}"
    proc = subprocess.Popen([*FOLIFARM, "up", "--workers", "2", "--listen", ep,
                             "--prefix", prefix], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        line = proc.stdout.readline()
        assert ep in line, line + proc.stderr.read()
        with FarmClient.connect(ep, flags=ZenohFlags(prefix=prefix)) as c:
            c.wait_for_workers(2, timeout=60)
        yield ep, prefix
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
    assert proc.returncode == 0


def test_up_client_status_and_solve(up) -> None:
    ep, prefix = up
    r = _cli("client", "status", "--connect", ep, "--prefix", prefix, "--json")
    assert r.returncode == 0, r.stderr
    status = json.loads(r.stdout)
    assert sum(w["alive"] for w in status["workers"]) == 2
    r = _cli("client", "solve", "simple", "--connect", ep, "--prefix", prefix, "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["success"] and summary["problem"] == "simple"


def test_client_solve_time_limit_reaches_the_farm(up) -> None:
    """``client solve --solve-time-limit`` travels as the request's ``wall_limit``: a limit
    already spent when the loop starts ends the solve with status ``time_limit``."""
    ep, prefix = up
    r = _cli("client", "solve", "simple", "--connect", ep, "--prefix", prefix, "--json",
             "--solve-time-limit", "1e-9")
    assert r.returncode == 1, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["status"] == "time_limit" and "whole-solve time limit" in summary["message"]
    r = _cli("client", "solve", "simple", "--connect", ep, "--prefix", prefix,
             "--solve-time-limit", "0")
    assert r.returncode == 2 and "must be a positive number" in r.stderr


def test_raw_msgpack_client(up) -> None:
    """The protocol document's example, with only zenoh + msgpack."""
    ep, prefix = up
    s = zenoh.open(zenoh.Config.from_json5(
        f'{{mode: "client", connect: {{endpoints: ["{ep}"]}}, '
        'scouting: {multicast: {enabled: false}}}'))
    try:
        req = {"schema": 1, "type": "plan_request", "body": {
            "problem_name": "simple", "problem_bytes": None, "planner": "mtg",
            "max_loops": 50, "time_limit": 2.0, "rho": 0.0, "seed": 1}}
        replies = list(s.get(f"{prefix}/plan", payload=msgpack.packb(req), timeout=120))
        assert len(replies) == 1 and replies[0].ok is not None
        msg = msgpack.unpackb(replies[0].ok.payload.to_bytes())
        assert msg["type"] == "plan_reply" and msg["body"]["summary"]["success"]
        assert msg["body"]["result"]["tasks"]
    finally:
        s.close()


def test_several_problems_in_flight(up, built_problems) -> None:
    ep, prefix = up
    problem = built_problems("simple")
    replies: list = []
    in_flight = [0]
    with FarmClient.connect(ep, flags=ZenohFlags(prefix=prefix)) as c:
        def solve(seed: int, full: bool) -> None:
            replies.append(c.solve(problem if full else "simple", seed=seed, timeout=300))

        threads = [threading.Thread(target=solve, args=(s, s == 1)) for s in (0, 1)]
        for t in threads:
            t.start()

        def done() -> bool:
            in_flight[0] = max(in_flight[0], len(c.status().problems_in_flight))
            return len(replies) == 2

        wait_until(done, 300, "both plans")
        for t in threads:
            t.join()
    assert all(r.success for r in replies)
    assert in_flight[0] == 2


def test_solve_without_local_uses_an_embedded_farm(tmp_path: Path, built_problems) -> None:
    built_problems("simple")
    out = tmp_path / "plan.json"
    r = _cli("solve", "simple", "--json", "--out", str(out), timeout=180)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["success"]
    assert json.loads(out.read_text())["tasks"]
