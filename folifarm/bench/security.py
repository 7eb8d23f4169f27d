"""What the farm's security costs, side by side in one run: a plain farm (TCP, no
authentication, no access control) and a secure one (:mod:`folifarm.secure`: TLS,
user/password, ACL), each a coordinator plus ``workers`` local workers on loopback.

Measured per farm, through a :class:`~folifarm.client.FarmClient` as a user's client:
the ``<p>/status`` round trip (median and p90 of ``round_trips`` queries, warm) and the
wall time of ``client solve PROBLEM`` (the query API's full round trip: planning on the
farm, results verified by the coordinator), for each seed, warm (one untimed solve first).

Run: ``python -m folifarm.bench.security --out security.json`` (JSON written, one line per
number printed). Not registered as a ``folifarm bench`` sub-command (kept out of the CLI
that other work changes at the same time).
"""

from __future__ import annotations

import argparse
import json
import secrets
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from folifarm.client import FarmClient
from folifarm.farm import Farm, free_port
from folifarm.secure import make_secure_dir
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode


def _measure(client: FarmClient, problem: str, planner: str, seeds: tuple[int, ...],
             round_trips: int) -> dict[str, Any]:
    client.status()
    rt = []
    for _ in range(round_trips):
        t0 = time.perf_counter()
        client.status()
        rt.append(time.perf_counter() - t0)
    client.solve(problem, planner=planner, seed=seeds[0])  # warm
    solves = []
    for seed in seeds:
        t0 = time.perf_counter()
        plan = client.solve(problem, planner=planner, seed=seed)
        solves.append({"seed": seed, "seconds": time.perf_counter() - t0,
                       "success": plan.success, "loops": plan.loops})
    rt.sort()
    return {"status_round_trip_ms": {"median": 1e3 * statistics.median(rt),
                                     "p90": 1e3 * rt[int(0.9 * (len(rt) - 1))]},
            "solve": solves,
            "solve_seconds_mean": statistics.fmean(s["seconds"] for s in solves)}


def run(problem: str = "simple", planner: str = "mtg-repmap", seeds: tuple[int, ...] = (0, 1, 2),
        workers: int = 2, round_trips: int = 50) -> dict[str, Any]:
    out: dict[str, Any] = {"problem": problem, "planner": planner, "workers": workers}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("plain", "secure"):
            prefix = f"bench-{kind}-{secrets.token_hex(3)}"
            if kind == "plain":
                ep = f"tcp/127.0.0.1:{free_port()}"
                flags = ZenohFlags(listen=(ep,), mode=ZenohMode.ROUTER, prefix=prefix)
                farm = Farm(flags, workers)
                cflags = ZenohFlags(connect=(ep,), prefix=prefix)
            else:
                ep = f"tls/127.0.0.1:{free_port()}"
                d = Path(tmp) / "secure"
                make_secure_dir(d, ep, prefix=prefix)
                flags = ZenohFlags(listen=(ep,), mode=ZenohMode.ROUTER, prefix=prefix,
                                   config_file=str(d / "router.json5"))
                farm = Farm(flags, workers, worker_config=str(d / "worker.json5"))
                cflags = ZenohFlags(config_file=str(d / "client.json5"), prefix=prefix)
            try:
                farm.wait_for_workers(workers, timeout=120)
                with FarmClient.connect(flags=cflags) as client:
                    out[kind] = _measure(client, problem, planner, seeds, round_trips)
                v = farm.backend.verifier
                out[kind]["verified_results"] = v.checked
                out[kind]["verify_ms_per_result"] = 1e3 * v.seconds / max(v.checked, 1)
            finally:
                farm.close()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m folifarm.bench.security",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--problem", default="simple")
    p.add_argument("--planner", default="mtg-repmap")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--round-trips", type=int, default=50)
    p.add_argument("--out", default=None, metavar="JSON")
    a = p.parse_args(argv)
    res = run(a.problem, a.planner, tuple(a.seeds), a.workers, a.round_trips)
    for kind in ("plain", "secure"):
        r = res[kind]
        print(f"{kind:>6}: status round trip {r['status_round_trip_ms']['median']:.2f} ms "
              f"(p90 {r['status_round_trip_ms']['p90']:.2f}), client solve {a.problem} "
              f"{r['solve_seconds_mean']:.3f} s mean of {len(r['solve'])}, verification "
              f"{r['verify_ms_per_result']:.2f} ms per result ({r['verified_results']})")
    if a.out:
        Path(a.out).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
