"""Issue 26: one identity per worker on the secure farm. ``folifarm secure add-worker
NAME`` gives NAME credentials of its own; its processes take ids ``NAME-…`` and the
router's access control lets them heartbeat, hold liveliness tokens and serve execution
checks for those ids only, so the credential cannot speak for another worker."""

from __future__ import annotations

import secrets

import pytest
import zenoh

from folifarm.cli import main
from folifarm.client import FarmClient
from folifarm.farm import Farm, free_port
from folifarm.secure import make_secure_dir
from folifarm.shared.messages import WorkerHeartbeat, WorkerState
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode
from folifarm.workers.process import WorkerOptions

from .conftest import wait_until

pytestmark = pytest.mark.slow


def test_a_worker_identity_speaks_only_for_its_own_ids(tmp_path, built_problems,
                                                          capsys) -> None:
    built_problems("simple")
    d = tmp_path / "secure"
    ep, prefix = f"tls/127.0.0.1:{free_port()}", f"id-{secrets.token_hex(3)}"
    make_secure_dir(d, ep, prefix=prefix)
    assert main(["secure", "add-worker", str(d), "alice"]) == 0
    assert "worker-alice.json5" in capsys.readouterr().out
    assert main(["secure", "add-worker", str(d), "alice"]) == 2  # once
    assert main(["secure", "add-worker", str(d), "a-b"]) == 2  # '-' ends the name
    assert (d / "worker-alice.json5").stat().st_mode & 0o077 == 0
    flags = ZenohFlags(listen=(ep,), mode=ZenohMode.ROUTER, prefix=prefix,
                       config_file=str(d / "router.json5"))
    farm = Farm(flags, 1, worker=WorkerOptions(heartbeat_period=0.2),
                worker_config=str(d / "worker-alice.json5"))
    alice = None
    try:
        farm.wait_for_workers(1, timeout=90)
        (real,) = [w.worker_id for w in farm.coordinator.status().alive_workers]
        assert real.startswith("alice-")
        with FarmClient.connect(flags=ZenohFlags(config_file=str(d / "client.json5"),
                                                 prefix=prefix)) as c:
            assert c.solve("simple", planner="mtg", seed=1, timeout=300).success
        keys = farm.coordinator.keys
        alice = zenoh.open(zenoh.Config.from_file(str(d / "worker-alice.json5")))
        for wid in ("bob-1", "worker-1", "alice-x"):
            alice.put(keys.heartbeat(wid), WorkerHeartbeat(
                wid, "h", 1, 0.0, 0, WorkerState.IDLE).encode())
        toks = [alice.liveliness().declare_token(keys.worker_alive(w))
                for w in ("bob-2", "alice-y")]
        wait_until(lambda: {"alice-x", "alice-y"} <= {
            w.worker_id for w in farm.coordinator.status().workers}, 10, "alice's own ids")
        # the forbidden ones went first on the same link: had they passed, they would be
        # there before alice's own
        ids = {w.worker_id for w in farm.coordinator.status().workers}
        assert not ids & {"bob-1", "worker-1", "bob-2"}, ids
        for t in toks:
            t.undeclare()
        # the shared worker.json5 is an identity too: ids worker-… only
        shared = zenoh.open(zenoh.Config.from_file(str(d / "worker.json5")))
        try:
            for wid in ("alice-z", "worker-z"):
                shared.put(keys.heartbeat(wid), WorkerHeartbeat(
                    wid, "h", 1, 0.0, 0, WorkerState.IDLE).encode())
            wait_until(lambda: "worker-z" in {
                w.worker_id for w in farm.coordinator.status().workers}, 10, "worker-z")
            assert "alice-z" not in {w.worker_id for w in farm.coordinator.status().workers}
        finally:
            shared.close()
    finally:
        if alice is not None:
            alice.close()
        farm.close()
