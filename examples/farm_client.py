"""Start a worker farm, submit two problems to it at once from a client, and follow them.

    python examples/farm_client.py

The farm is a coordinator (a Zenoh router on a free loopback port) and two worker
processes; the same client code works against ``folifarm up`` on another machine
(``FarmClient.connect("tcp/HOST:7447")``). While the plans run, the client polls the farm's
status: the problems in flight, the queued jobs and what each worker has done.
"""

from __future__ import annotations

import sys
from concurrent.futures import ThreadPoolExecutor, wait

from folifarm import Farm, SolveOptions, Solver


def main() -> int:
    options = SolveOptions(seed=0, time_limit=2.0, wall_limit=120.0)
    with Farm.local(workers=2) as farm, farm.client() as client:
        print(f"farm at {farm.endpoint}; waiting for its workers", flush=True)
        client.wait_for_workers(2, timeout=120)
        solver = Solver(backend=client, options=options)  # plans on the farm's coordinator
        with ThreadPoolExecutor(max_workers=2) as pool:
            futures = {pool.submit(solver.solve, name, planner): name
                       for name, planner in (("simple", "mtg-repmap"),
                                             ("simple-obstacles", "mdp-repmap"))}
            while not all(f.done() for f in futures):
                status = client.status()
                flying = ", ".join(f"{p.problem}/{p.planner} {p.seconds:.1f} s"
                                   for p in status.problems_in_flight) or "none"
                print(f"in flight: {flying}; queued jobs {status.queue_length}; jobs done "
                      f"per worker {[w.jobs_done for w in status.alive_workers]}", flush=True)
                wait(futures, timeout=0.5)
        ok = True
        for future, name in futures.items():
            result = future.result()
            ok &= result.success
            print(f"{name}: {result.status.value}, {result.loops} rounds, "
                  f"{result.wall_seconds:.2f} s on the farm")
    return 0 if ok else 1


if __name__ == "__main__":  # the workers are spawned processes: keep this guard
    sys.exit(main())
