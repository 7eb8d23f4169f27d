"""A plan-request flood against a running farm, as a rogue or careless client sends it.

Starts ``folifarm up --workers N`` on a loopback port (its own process, whose resident
memory is read from ``/proc``), then, from one client session:

1. **Concurrent plans.** ``plans`` plan requests at once (``simple``, ``mtg``, one seed
   each, asynchronous queries), while ``round_trips`` ``status`` queries are timed one
   after another: the status round trip's median, p99 and maximum under the flood, the
   requests answered with a plan, ``busy`` (the bounded queue) or anything else.
2. **Big requests.** ``big`` requests of ``big_mib`` MiB each (a problem of junk bytes:
   refused when planned): the coordinator's RSS before, at its peak while they are queued,
   and after every answer has come back.

Issue 26: before the bounded queue, 200 concurrent plans pushed the status round trip to
p99 300 ms (max 1.2 s; idle 1-2 ms) and twelve 15 MiB requests grew the coordinator from
938 to 2216 MB, never released. Targets: p99 <= 20 ms; RSS back within 10 %.

Run: ``python -m folifarm.bench.flood --out flood.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from folifarm.bench.soak import stop_up
from folifarm.client import FarmClient
from folifarm.farm import free_port
from folifarm.shared.messages import ErrorCode, PlanRequest
from folifarm.shared.replies import error_of
from folifarm.shared.zenoh_config import ZenohFlags


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _flood(client: FarmClient, payloads: list[bytes], timeout: float) -> dict[str, int]:
    """Send every payload on ``<p>/plan`` at once; count the answers by kind."""
    import zenoh

    counts = {"plan": 0, "busy": 0, "other_error": 0, "no_answer": 0}
    lock, left = threading.Lock(), threading.Semaphore(0)

    def on_reply(reply: Any) -> None:
        kind = "plan"
        if reply.ok is None:
            kind = "busy" if error_of(reply).code is ErrorCode.BUSY else "other_error"
        with lock:
            counts[kind] += 1

    def one(payload: bytes) -> None:
        got = []
        client.session.get(client.keys.plan, payload=payload, timeout=timeout,
                           consolidation=zenoh.ConsolidationMode.NONE,
                           handler=zenoh.handlers.Callback(
                               lambda r: (got.append(1), on_reply(r)),
                               lambda: (None if got else _none(), left.release())))

    def _none() -> None:
        with lock:
            counts["no_answer"] += 1

    for p in payloads:
        one(p)
    for _ in payloads:
        left.acquire()
    return counts


def flood(*, workers: int = 2, plans: int = 200, round_trips: int = 200, big: int = 12,
          big_mib: float = 15.0, timeout: float = 300.0) -> dict[str, Any]:
    """Run both phases (see the module docstring); the report as a JSON-able dict."""
    prefix = f"flood-{secrets.token_hex(3)}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    up = subprocess.Popen([sys.executable, "-m", "folifarm.cli", "up", "--workers",
                           str(workers), "--listen", ep, "--prefix", prefix],
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                          env=os.environ.copy())
    report: dict[str, Any] = {"workers": workers}
    try:
        up.stdout.readline()
        deadline = time.monotonic() + 180
        while True:
            try:
                client = FarmClient.connect(ep, flags=ZenohFlags(prefix=prefix))
                client.wait_for_workers(workers, timeout=180)
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        with client:
            client.solve("simple", planner="mtg", seed=0, timeout=timeout)  # warm
            idle = [_timed(client.status) for _ in range(50)]
            rss0 = _rss_mb(up.pid)
            payloads = [PlanRequest("simple", planner="mtg", seed=s).encode()
                        for s in range(1, plans + 1)]
            out: dict[str, int] = {}
            t = threading.Thread(target=lambda: out.update(_flood(client, payloads,
                                                                  timeout)))
            t.start()
            busy = [_timed(client.status) for _ in range(round_trips)]
            t.join()
            report["concurrent"] = {"plans": plans, **out, "status_idle": _stats(idle),
                                    "status_under_flood": _stats(busy)}
            junk = secrets.token_bytes(int(big_mib * 2**20))
            big_payloads = [PlanRequest(problem_bytes=junk + bytes([i])).encode()
                            for i in range(big)]
            del junk
            peak = [rss0]
            stop = threading.Event()

            def watch() -> None:
                while not stop.is_set():
                    peak.append(_rss_mb(up.pid))
                    time.sleep(0.05)

            w = threading.Thread(target=watch)
            w.start()
            before = _rss_mb(up.pid)
            answers = _flood(client, big_payloads, timeout)
            time.sleep(2.0)  # let the coordinator release what it held
            after = _rss_mb(up.pid)
            stop.set()
            w.join()
            report["big"] = {"requests": big, "mib_each": big_mib, **answers,
                             "rss_mb_before": round(before, 1),
                             "rss_mb_peak": round(max(peak), 1),
                             "rss_mb_after": round(after, 1),
                             "rss_after_over_before": round(after / before, 3),
                             "rss_mb_at_start": round(rss0, 1)}
    finally:
        stop_up(up)
    return report


def _timed(f: Any) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def _stats(xs: list[float]) -> dict[str, float]:
    s = sorted(xs)
    return {"n": len(s), "median_ms": round(statistics.median(s) * 1e3, 2),
            "p99_ms": round(s[min(len(s) - 1, int(0.99 * len(s)))] * 1e3, 2),
            "max_ms": round(s[-1] * 1e3, 2)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m folifarm.bench.flood",
                                description="Flood a local farm with plan requests; status "
                                "round trip under the flood and the coordinator's memory.")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--plans", type=int, default=200)
    p.add_argument("--round-trips", type=int, default=200)
    p.add_argument("--big", type=int, default=12)
    p.add_argument("--big-mib", type=float, default=15.0)
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    r = flood(workers=a.workers, plans=a.plans, round_trips=a.round_trips, big=a.big,
              big_mib=a.big_mib)
    print(json.dumps(r, indent=2))
    if a.out:
        Path(a.out).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
