"""``folifarm bench farm --speculative``: the planning loop with and without speculative
dispatch (:mod:`folifarm.coordinator.speculative`) on the hard problems, side by side.

1. **Real workers** (``workers``, 2 here): each (problem, seed) solved with speculation off
   (the paper's loop) and on, on the same farm; every motion job's outcome and planning
   time is recorded.
2. **Replaying workers**: the recorded outcomes replayed by simulated workers
   (:class:`~folifarm.bench.sim_workers.SimMode` ``REPLAY``: a job sleeps its task's
   recorded planning time and returns its recorded outcome; a task never recorded fails
   after its time limit) with 1 and with ``replay_workers`` workers, speculation on and off,
   to see past this machine's cores. Replayed results are verified like real ones.

Rows: ``{"problem", "workers", "kind", "median_seconds_off", "median_seconds_on", "solved_off",
"solved_on", "runs"}`` (wall seconds of a whole solve, median over the seeds).
"""

from __future__ import annotations

import secrets
import statistics
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from folifarm.bench.sim_workers import Replay, SimMode, SimOptions, SimProcess, task_key

HARD = ("crossing", "sequential")


@dataclass(frozen=True)
class SpeculativeBenchOptions:
    problems: tuple[str, ...] = HARD
    seeds: tuple[int, ...] = (0, 1, 2)
    planner: str = "mtg-repmap"
    workers: int = 2
    replay_workers: int = 16
    time_limit: float = 1.0
    max_loops: int = 25
    wall_limit: float = 60.0
    replay: bool = True
    """Also the replayed rows (1 and ``replay_workers`` simulated workers)."""


class _Recording:
    """A backend wrapper recording every job's outcome by task (for the replay)."""

    accepts_counts = True

    def __init__(self, backend: Any, book: dict[str, tuple[bool, float, list, Any]]) -> None:
        self.backend = backend
        self.book = book

    def status(self) -> Any:
        return self.backend.status()

    def solve_jobs(self, problem: Any, jobs: Any, on_feedback: Any, **kw: Any) -> Any:
        counts: dict[str, Any] = {}
        inner = kw.get("on_counts")
        if inner is not None:
            def on_counts(job: Any, c: Any) -> None:
                counts[job.job_id] = counts.get(job.job_id, 0) + c
                inner(job, c)
            kw["on_counts"] = on_counts
        out = self.backend.solve_jobs(problem, jobs, on_feedback, **kw)
        for o in out:
            r = o.result
            if r is not None and r.status.value in ("solved", "timeout", "invalid_start",
                                                    "invalid_goal"):
                c = counts.get(o.job.job_id)
                self.book.setdefault(task_key(o.job), (r.solved, r.planning_seconds,
                                                       r.path.tolist(),
                                                       None if c is None else np.asarray(c)))
        return out

    def close(self) -> None:
        pass


def _solve(cache: Any, problem: Any, backend: Any, options: SpeculativeBenchOptions,
           seed: int, on: bool, workers: int) -> Any:
    """One solve through the one recipe, speculation on or off, planned for ``workers``."""
    from folifarm.coordinator.solving import SolveOptions

    return cache.solve(problem, options.planner, backend,
                       SolveOptions(max_loops=options.max_loops, time_limit=options.time_limit,
                                    seed=seed, wall_limit=options.wall_limit, speculative=on,
                                    speculative_workers=workers))


def _row(problem: str, workers: int, kind: str, runs: list[dict[str, Any]]) -> dict[str, Any]:
    from folifarm.bench.paper_stats import rank_test_p

    off = [r["seconds_off"] for r in runs]
    on = [r["seconds_on"] for r in runs]
    side = {m: [{"wall_seconds": r[f"seconds_{m}"], "success": r[f"solved_{m}"]}
                for r in runs] for m in ("off", "on")}
    return {"problem": problem, "workers": workers, "kind": kind,
            "median_seconds_off": statistics.median(off),
            "median_seconds_on": statistics.median(on),
            "solved_off": sum(r["solved_off"] for r in runs),
            "solved_on": sum(r["solved_on"] for r in runs),
            # two-sided Mann-Whitney U of the wall times, an unsolved run ranked slowest
            "p_value": rank_test_p(side["off"], side["on"]), "runs": runs}


def _real(cache: Any, problem: Any, name: str, options: SpeculativeBenchOptions,
          book: dict[str, tuple[bool, float, list, Any]]) -> dict[str, Any]:
    from folifarm.bench.farm import _farm

    farm = _farm(options.workers)
    try:
        rec = _Recording(farm.backend, book)
        runs = []
        for seed in options.seeds:
            row: dict[str, Any] = {"seed": seed}
            for on in (False, True):
                r = _solve(cache, problem, rec, options, seed, on, options.workers)
                row[f"seconds_{'on' if on else 'off'}"] = r.wall_seconds
                row[f"solved_{'on' if on else 'off'}"] = r.success
                row[f"loops_{'on' if on else 'off'}"] = r.loops
            runs.append(row)
    finally:
        farm.close()
    return _row(name, options.workers, "real", runs)


def _replayed(cache: Any, problem: Any, name: str, options: SpeculativeBenchOptions, workers: int,
              replay: Replay) -> dict[str, Any]:
    from folifarm.bench.farm_headroom import HeadroomOptions, _backend, _wait_alive

    backend, endpoint, prefix = _backend(HeadroomOptions(workers=workers),
                                         cancel_on_failure=True)
    sim = SimProcess(SimOptions(endpoint, prefix, SimMode.REPLAY, replay=replay), workers)
    try:
        _wait_alive(backend, workers)
        runs = []
        for seed in options.seeds:
            row: dict[str, Any] = {"seed": seed}
            for on in (False, True):
                r = _solve(cache, problem, backend, options, seed, on, workers)
                row[f"seconds_{'on' if on else 'off'}"] = r.wall_seconds
                row[f"solved_{'on' if on else 'off'}"] = r.success
                row[f"loops_{'on' if on else 'off'}"] = r.loops
            runs.append(row)
    finally:
        sim.stop()
        backend.close()
    return _row(name, workers, "replay", runs)


def run_speculative_bench(options: SpeculativeBenchOptions = SpeculativeBenchOptions()
                          ) -> dict[str, Any]:
    """Every row (real workers, then replaying workers); JSON-ready."""
    from folifarm.coordinator.solving import SolveCache

    cache = SolveCache()
    rows = []
    t0 = time.perf_counter()
    for name in options.problems:
        problem = cache.problem(name)
        book: dict[str, tuple[bool, float, list, Any]] = {}
        rows.append(_real(cache, problem, name, options, book))
        replay = Replay(book, default_seconds=options.time_limit)
        for w in (1, options.replay_workers) if options.replay else ():
            rows.append(_replayed(cache, problem, name, options, w, replay))
    return {"speculative": rows, "planner": options.planner, "seeds": list(options.seeds),
            "time_limit": options.time_limit, "seconds": time.perf_counter() - t0,
            "run_id": secrets.token_hex(3)}


def _p(p: float | None) -> str:
    return "-" if p is None else f"{p:.2f}"


def format_speculative(report: dict[str, Any]) -> str:
    lines = [f"speculative dispatch ({report['planner']}, seeds {report['seeds']}, "
             f"{report['time_limit']:g} s per task): median wall s, off -> on"]
    for r in report["speculative"]:
        n = len(r["runs"])
        lines.append(f"  {r['problem']:<11} {r['kind']:<6} {r['workers']:>3} workers: "
                     f"{r['median_seconds_off']:7.2f} -> {r['median_seconds_on']:7.2f} "
                     f"(solved {r['solved_off']}/{n} -> {r['solved_on']}/{n}; Mann-Whitney "
                     f"p {_p(r.get('p_value'))})")
    return "\n".join(lines)
