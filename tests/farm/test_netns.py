"""Workers in separate network namespaces, as on other machines: the test makes a namespace
and a veth pair, runs ``folifarm worker`` inside the namespace connecting to the
coordinator over the veth address, and solves a problem. Skipped (with the reason) where
namespaces cannot be created (not root, no ``ip``, no CAP_NET_ADMIN)."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
import sys

import pytest

from folifarm.coordinator.loop import LoopOptions, solve_problem
from folifarm.coordinator.planners import make_task_planner
from folifarm.farm import Farm
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode

from .conftest import wait_until

pytestmark = pytest.mark.slow


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


@pytest.fixture
def netns():
    if shutil.which("ip") is None:
        pytest.skip("the 'ip' tool (iproute2) is not installed")
    if os.geteuid() != 0:
        pytest.skip("creating network namespaces needs root (CAP_NET_ADMIN)")
    tag = secrets.token_hex(2)
    ns, host_if, ns_if = f"ffns{tag}", f"ffh{tag}", f"ffn{tag}"
    octet = int(tag, 16) % 250 + 1
    host_ip, ns_ip = f"10.213.{octet}.1", f"10.213.{octet}.2"
    r = _ip("netns", "add", ns)
    if r.returncode != 0:
        pytest.skip(f"cannot create a network namespace: {r.stderr.strip()}")
    try:
        for cmd in (["link", "add", host_if, "type", "veth", "peer", "name", ns_if],
                    ["link", "set", ns_if, "netns", ns],
                    ["addr", "add", f"{host_ip}/30", "dev", host_if],
                    ["link", "set", host_if, "up"],
                    ["netns", "exec", ns, "ip", "addr", "add", f"{ns_ip}/30", "dev", ns_if],
                    ["netns", "exec", ns, "ip", "link", "set", ns_if, "up"],
                    ["netns", "exec", ns, "ip", "link", "set", "lo", "up"]):
            r = _ip(*cmd)
            if r.returncode != 0:
                pytest.skip(f"cannot set up the veth pair (ip {' '.join(cmd)}): "
                            f"{r.stderr.strip()}")
        yield ns, host_ip
    finally:
        _ip("link", "del", host_if)
        _ip("netns", "del", ns)


def test_workers_in_other_namespaces_solve_a_problem(netns, built_problems) -> None:
    ns, host_ip = netns
    problem = built_problems("simple")
    flags = ZenohFlags(listen=(f"tcp/{host_ip}:7447",), mode=ZenohMode.ROUTER,
                       prefix=f"netns-{secrets.token_hex(3)}")
    with Farm(flags, 0) as farm:  # coordinator only; no local workers
        worker = subprocess.Popen(
            ["ip", "netns", "exec", ns, sys.executable, "-m", "folifarm.cli", "worker",
             "--count", "2", "--connect", f"tcp/{host_ip}:7447", "--prefix", flags.prefix],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            env=os.environ.copy())
        try:
            wait_until(lambda: len(farm.coordinator.status().alive_workers) == 2, 60,
                       "the namespaced workers")
            planner = make_task_planner("mtg-repmap", problem, seed=0)
            result = solve_problem(problem, planner, farm.backend,
                                   LoopOptions(max_loops=30, time_limit=2.0, seed=0))
            assert result.success
            st = farm.coordinator.status()
            assert st.jobs_accepted > 0
            # the namespaced workers' own counts (heartbeats) cover every accepted job
            wait_until(lambda: sum(w.jobs_done for w in farm.coordinator.status()
                                   .alive_workers) >= st.jobs_accepted, 10, "job counts")
        finally:
            worker.send_signal(signal.SIGTERM)
            worker.wait(timeout=30)
