"""Item 1 of issue 12: a farm behind Zenoh's TLS, user/password authentication and the
access-control list of :mod:`folifarm.secure`, with real sessions on loopback. Each rule is
tried by a session of the wrong role (or none) and shown enforced, next to the same action
succeeding for the role it is meant for."""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zenoh

from folifarm.client import FarmClient, FarmUnreachableError
from folifarm.farm import Farm, free_port
from folifarm.secure import make_secure_dir
from folifarm.shared.messages import (
    CancelMessage,
    FarmStatus,
    JobRequest,
    JobResultMessage,
)
from folifarm.shared.motion_result import MotionResult, MotionStatus
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode
from folifarm.workers.process import WorkerOptions

from .conftest import wait_until

pytestmark = pytest.mark.slow


def _start_secure_farm(tmp_path_factory, built_problems):
    built_problems("simple")
    d = tmp_path_factory.mktemp("secure")
    ep, prefix = f"tls/127.0.0.1:{free_port()}", f"sec-{secrets.token_hex(3)}"
    make_secure_dir(d, ep, prefix=prefix)
    flags = ZenohFlags(listen=(ep,), mode=ZenohMode.ROUTER, prefix=prefix,
                       config_file=str(d / "router.json5"))
    farm = Farm(flags, 1, worker=WorkerOptions(heartbeat_period=0.2),
                worker_config=str(d / "worker.json5"))
    farm.wait_for_workers(1, timeout=90)
    try:
        yield farm, d, ep, prefix
    finally:
        farm.close()


@pytest.fixture(scope="module")
def secure_farm(tmp_path_factory, built_problems):
    yield from _start_secure_farm(tmp_path_factory, built_problems)


def _open(d, role: str, **edits) -> zenoh.Session:
    config = zenoh.Config.from_file(str(d / f"{role}.json5"))
    for k, v in edits.items():
        config.insert_json5(k, v)
    return zenoh.open(config)


def _fence(session: zenoh.Session, key: str) -> None:
    """A query of the session's role through the router, answered by the coordinator: when
    it returns, the router has handled everything the session sent before it (Zenoh keeps
    a link's messages in order; declarations travel at a priority above data), and has
    queued what it forwarded to a session before its reply to that session's query (so
    the same fence on a receiving session flushes what was forwarded to it at the default
    priority). Where a test proves that something did not arrive, this replaces a sleep.
    ``key``: one the session's role may query (a client ``<p>/status``, a worker
    ``<p>/problem/*``)."""
    list(session.get(key, timeout=10))


def test_unauthenticated_sessions_cannot_open(secure_farm) -> None:
    farm, d, ep, prefix = secure_farm
    plain = zenoh.Config()
    plain.insert_json5("mode", '"client"')
    plain.insert_json5("connect/endpoints", json.dumps([ep.replace("tls/", "tcp/")]))
    plain.insert_json5("scouting/multicast/enabled", "false")
    for config_edit in ({"transport/auth/usrpwd/password": '"wrong"'},
                        {"transport/auth/usrpwd": "{}"},
                        {"transport/auth/usrpwd/user": '"admin"'}):
        with pytest.raises(zenoh.ZError):
            _open(d, "client", **config_edit)
    with pytest.raises(zenoh.ZError):
        zenoh.open(plain)  # plain TCP to the TLS port
    with pytest.raises(FarmUnreachableError):  # the CLI's client: exit code 3
        FarmClient.connect(ep.replace("tls/", "tcp/"), flags=ZenohFlags(prefix=prefix))


def test_a_client_solves_and_reads_status(secure_farm) -> None:
    farm, d, ep, prefix = secure_farm
    with FarmClient.connect(flags=ZenohFlags(config_file=str(d / "client.json5"),
                                             prefix=prefix)) as c:
        assert len(c.status().alive_workers) == 1
        plan = c.solve("simple", planner="mtg", seed=1, timeout=300)
        assert plan.success


def test_a_client_cannot_take_a_job_forge_a_result_cancel_or_serve(secure_farm) -> None:
    farm, d, ep, prefix = secure_farm
    keys = farm.coordinator.keys
    client = _open(d, "client")
    worker = _open(d, "worker")
    other = _open(d, "client")
    worker2 = _open(d, "worker")
    try:
        before = farm.coordinator.status()
        # take a job: the query never reaches the coordinator (no reply at all)
        assert list(client.get(keys.job_next, payload=JobRequest("thief").encode(),
                               timeout=2)) == []
        # forge a result
        path = np.array([np.zeros(7), [1.2345] * 7, np.zeros(7)])
        res = MotionResult(MotionStatus.SOLVED, path, 0.0, 1, 0.0, np.zeros((0, 7)),
                           np.zeros(0, np.uint8))
        forged = JobResultMessage("coord-x.1", 0, "thief", res, 0).encode()
        assert list(client.get(keys.job_result, payload=forged, timeout=2)) == []
        # fetch a problem
        assert list(client.get(keys.problem("abc"), timeout=2)) == []
        # heartbeats and liveliness as a worker
        client.put(keys.heartbeat("ghost"), b"x")
        tok = client.liveliness().declare_token(keys.worker_alive("ghost"))
        # cancels: a worker-role subscriber sees the coordinator's, not the client's
        seen: list[bytes] = []
        sub = worker.declare_subscriber(keys.cancel, lambda s: seen.append(
            s.payload.to_bytes()))
        # rogue queryables on <p>/plan and <p>/status
        rogue = [client.declare_queryable(k, lambda q: q.reply(str(q.key_expr), b"ROGUE"))
                 for k in (keys.plan, keys.status)]
        w_rogue = worker2.declare_queryable(keys.plan, lambda q: q.reply(keys.plan, b"ROGUE"))
        # the router has taken in every declaration above (each session's own round trip)
        as_client, as_worker = keys.status, keys.problem("fence")
        _fence(client, as_client)
        _fence(worker, as_worker)
        _fence(worker2, as_worker)
        client.put(keys.cancel, CancelMessage(("coord-x.1",)).encode())
        worker2.put(keys.cancel, CancelMessage(("coord-x.2",)).encode())  # workers neither
        _fence(client, as_client)  # the router has handled both puts (dropped or forwarded)
        _fence(worker2, as_worker)
        farm.backend._cancel_pub.put(CancelMessage(("from-coordinator",)).encode())
        wait_until(lambda: seen, 5, "the coordinator's cancel")
        _fence(worker, as_worker)  # a forwarded put would have reached `worker` by now
        assert [CancelMessage.decode(b).job_ids for b in seen] == [("from-coordinator",)]
        replies = list(other.get(keys.status, timeout=5))
        assert len(replies) == 1 and FarmStatus.decode(replies[0].ok.payload.to_bytes())
        after = farm.coordinator.status()
        assert [w.worker_id for w in after.workers] == [w.worker_id for w in before.workers]
        assert after.results_ignored == before.results_ignored
        assert farm.backend.malformed == 0
        # a worker may not query the client API either
        assert list(worker.get(keys.status, timeout=2)) == []
        for q in rogue:
            q.undeclare()
        w_rogue.undeclare()
        sub.undeclare()
        tok.undeclare()
    finally:
        for s in (client, worker, other, worker2):
            s.close()


def test_folifarm_up_secure_end_to_end(tmp_path, built_problems) -> None:
    built_problems("simple")
    ep, prefix = f"tls/127.0.0.1:{free_port()}", f"upsec-{secrets.token_hex(3)}"
    d = tmp_path / "farm"
    cli = [sys.executable, "-m", "folifarm.cli"]
    up = subprocess.Popen([*cli, "up", "--workers", "1", "--secure", str(d), "--listen", ep,
                           "--prefix", prefix], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        out = up.stdout.readline() + up.stdout.readline()
        assert ep in out and "secure" in out, out + up.stderr.read()
        with FarmClient.connect(flags=ZenohFlags(config_file=str(d / "client.json5"),
                                                 prefix=prefix)) as c:
            c.wait_for_workers(1, timeout=90)
        r = subprocess.run([*cli, "client", "status", "--config", str(d / "client.json5"),
                            "--prefix", prefix, "--json"], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stderr
        assert sum(w["alive"] for w in json.loads(r.stdout)["workers"]) == 1
        r = subprocess.run([*cli, "client", "status", "--connect", ep.replace("tls/", "tcp/"),
                            "--prefix", prefix], capture_output=True, text=True, timeout=60)
        assert r.returncode == 3, r.stderr  # plain TCP: no farm there
        assert (d / "users.txt").stat().st_mode & 0o077 == 0
    finally:
        up.send_signal(signal.SIGTERM)
        up.wait(timeout=30)


def test_execution_checks_pass_the_access_control(secure_farm, tmp_path) -> None:
    """A client checks a plan on the secure farm's worker (``<p>/validate/<id>``); a
    client-role session cannot serve checks."""
    from folifarm.validation_client import FarmValidator, PlanCheck, ValidationError

    farm, d, ep, prefix = secure_farm
    with FarmClient.connect(flags=ZenohFlags(config_file=str(d / "client.json5"),
                                             prefix=prefix)) as c:
        plan = c.solve("simple", planner="mtg", seed=1, timeout=300)
        assert plan.success
        from folifarm.coordinator.construction import load_problem

        def workers() -> list[str]:
            return [w.worker_id for w in c.status().alive_workers]

        v = FarmValidator(c.session, c.keys, workers, timeout=120)
        raw = json.dumps(plan.to_json_dict()).encode()
        before = workers()
        reply = v.check(PlanCheck(raw, load_problem("simple")))
        # the worker that was alive before the check answered it (asked after the check,
        # the status may briefly miss it: in one CI run on 2 busy cores the worker was
        # counted as gone for missed heartbeats while its simulation process started)
        assert reply.report.executed and reply.worker_id in before
        rogue = _open(d, "client")
        try:
            q = rogue.declare_queryable(c.keys.validate("rogue"),
                                        lambda q: q.reply(str(q.key_expr), b"ROGUE"))
            _fence(rogue, c.keys.status)  # the router has taken in (or refused) the declaration
            v2 = FarmValidator(c.session, c.keys, lambda: ["rogue"], timeout=3, tries=1)
            with pytest.raises(ValidationError, match="did not answer"):
                v2.check(PlanCheck(raw, load_problem("simple")))
            q.undeclare()
        finally:
            rogue.close()


def test_workers_stay_in_service_past_the_heartbeat_timeout(secure_farm) -> None:
    """Issue 26: the ACL let a worker session publish heartbeats and feedback but never told
    it that the coordinator subscribes to them, and Zenoh's declared publishers drop puts
    no known subscriber matches; the workers were counted gone 3–6 s after start. Watched
    for four heartbeat timeouts (each status read shows a fresh beat), then a solve."""
    farm, d, ep, prefix = secure_farm
    timeout = farm.backend.options.heartbeat_timeout
    with FarmClient.connect(flags=ZenohFlags(config_file=str(d / "client.json5"),
                                             prefix=prefix)) as c:
        deadline = time.monotonic() + 4 * timeout
        beats: list[float] = []
        while time.monotonic() < deadline:
            w, = c.status().workers
            assert w.alive, f"worker counted gone: {w}"
            beats.append(w.seconds_since_heartbeat)
            time.sleep(0.25)
        assert 0 <= max(beats) < timeout, beats
        assert c.solve("simple", planner="mtg", seed=2, timeout=300).success
