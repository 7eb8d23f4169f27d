"""``folifarm bench farm``: what the Zenoh farm costs and what it gains, on this machine.

* **dispatch round trip**: one empty job (start = goal: the worker plans it in well under a
  millisecond) at a time through :meth:`ZenohBackend.solve_jobs` with one worker — pull,
  problem already cached, feedback, result, ack.
* **overhead**: the planning loop on the same problem, planner and seeds, with the in-process
  :class:`LocalBackend` and with a one-worker farm (the same sequential work), warm (one
  untimed run first). ``overhead = farm / local − 1`` of the summed wall times.
* **scaling**: a batch of motion jobs (start placement → each pre-grasp of the ``simple``
  problem, all solvable) on farms of 1 and 2 workers; jobs per second, ratio.
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from folifarm.bench.distinct import distinct_plans
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.problem import Problem


@dataclass(frozen=True)
class FarmBenchOptions:
    problem: str = "simple"
    planner: str = "mtg-repmap"
    seeds: tuple[int, ...] = (0, 1, 2)
    round_trips: int = 50
    batch: int = 32
    time_limit: float = 2.0


def _farm(workers: int):
    from folifarm.farm import embedded_farm

    farm = embedded_farm(workers)
    farm.wait_for_workers(workers, timeout=60)
    return farm


def _batch_jobs(problem: Problem, n: int, time_limit: float) -> list[MotionJob]:
    m = problem.start.manifold
    its = [i for i, it in enumerate(problem.intersections) if it.placement == m]
    dof = len(problem.start.q)
    return [MotionJob(f"b{k}", problem.cache_key, m, problem.start.q,
                      problem.intersections[its[k % len(its)]].q_placement,
                      np.zeros((0, dof)), np.zeros((0, dof, dof)), 0.0, time_limit, k)
            for k in range(n)]


def _solve(cache: Any, problem: Problem, backend: Any, options: FarmBenchOptions,
           seed: int) -> Any:
    """One solve of the paper's loop (the overhead is measured on the same sequential
    work) through the one recipe (``cache``: a
    :class:`~folifarm.coordinator.solving.SolveCache`, the roadmap loaded once)."""
    from folifarm.coordinator.solving import SolveOptions

    return cache.solve(problem, options.planner, backend,
                       SolveOptions(time_limit=options.time_limit, seed=seed,
                                    speculative=False))


def run_farm_bench(options: FarmBenchOptions = FarmBenchOptions()) -> dict[str, Any]:
    """Run the three measurements; returns the report (JSON-ready)."""
    from folifarm.coordinator.solving import SolveCache
    from folifarm.local_backend import LocalBackend

    cache = SolveCache()
    problem = cache.problem(options.problem)
    report: dict[str, Any] = {"problem": options.problem, "planner": options.planner,
                              "seeds": list(options.seeds)}
    noop = lambda *a: None  # noqa: E731

    # 1. dispatch round trip (1 worker), and 2. overhead vs --local (1 worker, warm)
    farm = _farm(1)
    try:
        empty = MotionJob("empty", problem.cache_key, problem.start.manifold, problem.start.q,
                          problem.start.q, np.zeros((0, 7)), np.zeros((0, 7, 7)), 0.0, 1.0, 0)
        farm.backend.solve_jobs(problem, [empty], noop)  # problem fetch, world build
        rtts, plan_s = [], []
        for _ in range(options.round_trips):
            t0 = time.perf_counter()
            out = farm.backend.solve_jobs(problem, [empty], noop)
            rtts.append(time.perf_counter() - t0)
            plan_s.append(out[0].result.planning_seconds)
        report["dispatch_round_trip"] = {
            "jobs": options.round_trips, "median_ms": 1e3 * statistics.median(rtts),
            "mean_ms": 1e3 * statistics.fmean(rtts), "p90_ms": 1e3 * float(np.quantile(rtts, .9)),
            "worker_planning_median_ms": 1e3 * statistics.median(plan_s)}

        local = LocalBackend()
        _solve(cache, problem, local, options, options.seeds[0])  # warm both
        _solve(cache, problem, farm.backend, options, options.seeds[0])
        rows = []
        results: dict[str, list[Any]] = {"local": [], "farm": []}
        for seed in options.seeds:
            rl = _solve(cache, problem, local, options, seed)
            rf = _solve(cache, problem, farm.backend, options, seed)
            results["local"].append(rl)
            results["farm"].append(rf)
            rows.append({"seed": seed, "local_wall_s": rl.wall_seconds,
                         "farm_wall_s": rf.wall_seconds, "local_loops": rl.loops,
                         "farm_loops": rf.loops, "local_success": rl.success,
                         "farm_success": rf.success,
                         "same_plan": bool(rl.loops == rf.loops and
                                           abs(rl.path_length - rf.path_length) < 1e-9)})
        tl = sum(r["local_wall_s"] for r in rows)
        tf = sum(r["farm_wall_s"] for r in rows)
        report["overhead"] = {"runs": rows, "local_wall_s": tl, "farm_wall_s": tf,
                              "overhead": tf / tl - 1.0,
                              # seeds that draw nothing give identical plans: not samples
                              "distinct_plans": {k: distinct_plans(v)
                                                 for k, v in results.items()}}
    finally:
        farm.close()

    # 3. throughput with 1 and 2 workers
    jobs = _batch_jobs(problem, options.batch, options.time_limit)
    scaling = {}
    for n in (1, 2):
        farm = _farm(n)
        try:
            farm.backend.solve_jobs(problem, jobs[: 2 * n], noop)  # warm every worker
            t0 = time.perf_counter()
            out = farm.backend.solve_jobs(problem, jobs, noop)
            dt = time.perf_counter() - t0
            scaling[str(n)] = {"workers": n, "jobs": len(jobs), "seconds": dt,
                               "jobs_per_second": len(jobs) / dt,
                               "solved": sum(1 for o in out if o.result and o.result.solved)}
        finally:
            farm.close()
    scaling["speedup_2_vs_1"] = (scaling["2"]["jobs_per_second"]
                                 / scaling["1"]["jobs_per_second"])
    report["scaling"] = scaling
    return report


def format_report(report: dict[str, Any]) -> str:
    d, o, s = report["dispatch_round_trip"], report["overhead"], report["scaling"]
    lines = [
        f"farm bench on {report['problem']} ({report['planner']}, seeds {report['seeds']})",
        f"  dispatch round trip (empty job, 1 worker, {d['jobs']} jobs): median "
        f"{d['median_ms']:.2f} ms, p90 {d['p90_ms']:.2f} ms (worker planning "
        f"{d['worker_planning_median_ms']:.2f} ms)",
        f"  farm (1 worker) vs --local, same seeds: {o['farm_wall_s']:.2f} s vs "
        f"{o['local_wall_s']:.2f} s -> overhead {100 * o['overhead']:+.1f} % "
        f"(same plans: {all(r['same_plan'] for r in o['runs'])}; distinct plans of "
        f"{len(o['runs'])} seeds: local {o['distinct_plans']['local']}, farm "
        f"{o['distinct_plans']['farm']})",
        f"  throughput, batch of {s['1']['jobs']} jobs: 1 worker {s['1']['jobs_per_second']:.1f}"
        f" jobs/s, 2 workers {s['2']['jobs_per_second']:.1f} jobs/s -> "
        f"{s['speedup_2_vs_1']:.2f}x",
    ]
    return "\n".join(lines)


def write_report(report: dict[str, Any], path: str) -> None:
    Path(path).write_text(json.dumps(report, indent=2))
