"""A long-lived farm, as an operator runs it: does it still solve after minutes?

Starts ``folifarm up --workers N`` as its own process (plain: ``tcp/127.0.0.1:PORT``;
``--secure``: the walk-through of ``deploy/README.md``, ``folifarm up --secure DIR`` with
``DIR`` made on first use, clients through ``DIR/client.json5``), then every ``every``
seconds for ``minutes`` minutes submits ``client solve PROBLEM`` (a fresh client session
each time, as a user's shell would) and records whether a plan came back, its wall time
and the alive workers. Issue 26: a secure farm answered its first solve and none after
8 s (its workers' heartbeats were dropped by the access-control list).

Run: ``python -m folifarm.bench.soak --secure --minutes 10 --every 30 --out soak.json``
(one line per solve printed; the JSON holds every row and the failures). Not registered as
a ``folifarm bench`` sub-command yet (the CLI was being reworked in the same session).
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from folifarm.client import FarmClient
from folifarm.farm import free_port
from folifarm.shared.zenoh_config import ZenohFlags


def _client(secure_dir: Path | None, endpoint: str, prefix: str) -> FarmClient:
    if secure_dir is not None:
        return FarmClient.connect(flags=ZenohFlags(config_file=str(secure_dir / "client.json5"),
                                                   prefix=prefix))
    return FarmClient.connect(endpoint, flags=ZenohFlags(prefix=prefix))


def stop_up(up: subprocess.Popen) -> None:
    """SIGTERM a ``folifarm up`` process and wait for it (SIGKILL after 30 s)."""
    up.send_signal(signal.SIGTERM)
    try:
        up.wait(timeout=30)
    except subprocess.TimeoutExpired:
        up.kill()


def soak(*, secure: bool, minutes: float, every: float, workers: int = 2,
         problem: str = "simple", planner: str = "mtg", solve_timeout: float = 120.0,
         progress: bool = True) -> dict[str, Any]:
    """Run the soak (see the module docstring); the report as a JSON-able dict."""
    tmp = Path(tempfile.mkdtemp(prefix="folifarm-soak-"))
    prefix = f"soak-{secrets.token_hex(3)}"
    endpoint = f"{'tls' if secure else 'tcp'}/127.0.0.1:{free_port()}"
    cmd = [sys.executable, "-m", "folifarm.cli", "up", "--workers", str(workers),
           "--listen", endpoint, "--prefix", prefix]
    secure_dir = tmp / "secure" if secure else None
    if secure_dir is not None:
        cmd += ["--secure", str(secure_dir)]
    log = open(tmp / "up.log", "w")  # noqa: SIM115 - closed in the finally below
    up = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True,
                          env=os.environ.copy())
    rows: list[dict[str, Any]] = []
    t_start = time.monotonic()
    try:
        up.stdout.readline()  # the endpoint line: the farm (and DIR) is there
        deadline = time.monotonic() + 180
        while True:  # the router may take a moment to listen
            try:
                with _client(secure_dir, endpoint, prefix) as c:
                    c.wait_for_workers(workers, timeout=180)
                break
            except Exception:
                if time.monotonic() > deadline or up.poll() is not None:
                    raise
                time.sleep(0.5)
        t_start = time.monotonic()
        i = 0
        while True:
            due = t_start + i * every
            if due - t_start > minutes * 60:
                break
            time.sleep(max(0.0, due - time.monotonic()))
            row: dict[str, Any] = {"i": i, "t": round(time.monotonic() - t_start, 1)}
            t0 = time.perf_counter()
            try:
                with _client(secure_dir, endpoint, prefix) as c:
                    plan = c.solve(problem, planner=planner, seed=i, timeout=solve_timeout)
                    row["alive_workers"] = len(c.status().alive_workers)
                row["success"] = bool(plan.success)
            except Exception as exc:  # noqa: BLE001 - a failed solve is a row, not the end
                row["success"] = False
                row["error"] = f"{type(exc).__name__}: {exc}"[:300]
            row["seconds"] = round(time.perf_counter() - t0, 3)
            rows.append(row)
            if progress:
                print(json.dumps(row), flush=True)
            i += 1
    finally:
        stop_up(up)
        log.close()
    failures = [r for r in rows if not r["success"]]
    secs = sorted(r["seconds"] for r in rows if r["success"])
    return {"secure": secure, "workers": workers, "problem": problem, "planner": planner,
            "minutes": minutes, "every_s": every, "solves": len(rows),
            "failures": len(failures), "failed_rows": failures,
            "median_solve_s": secs[len(secs) // 2] if secs else None,
            "max_solve_s": secs[-1] if secs else None, "rows": rows,
            "up_log": str(tmp / "up.log")}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m folifarm.bench.soak",
        description="Run 'folifarm up' (plain, or --secure as deploy/README.md walks "
        "through) and submit 'client solve' every EVERY s for MINUTES minutes; report the "
        "failures. Exit 1 if any solve failed.")
    p.add_argument("--secure", action="store_true", help="the secure farm (TLS, ACL)")
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--every", type=float, default=30.0, help="seconds between solves")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--problem", default="simple")
    p.add_argument("--planner", default="mtg")
    p.add_argument("--out", default=None, help="JSON report")
    a = p.parse_args(argv)
    report = soak(secure=a.secure, minutes=a.minutes, every=a.every, workers=a.workers,
                  problem=a.problem, planner=a.planner)
    print(f"{'secure' if a.secure else 'plain'} farm: {report['solves']} solves over "
          f"{a.minutes:g} min, {report['failures']} failed, median "
          f"{report['median_solve_s']} s")
    if a.out:
        Path(a.out).write_text(json.dumps(report, indent=2))
    return 1 if report["failures"] else 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
