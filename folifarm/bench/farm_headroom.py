"""``folifarm bench farm --simulated-workers K``: the coordinator's headroom with ``K``
simulated workers (:mod:`folifarm.bench.sim_workers`: real Zenoh sessions, synthetic work)
in one separate process, the coordinator (:class:`ZenohBackend` on a loopback router) in
this one.

Phases, each on a fresh router and key prefix:

1. **dispatch**: ``K`` workers answer every job at once; ``jobs`` jobs through one
   ``solve_jobs`` call → jobs/s, and the workers' round trips that returned a job (offer
   latency p50/p99, ms: from the job request, or from the result that asked for the next
   job, to the offer). Run twice: each result asking for the next job (``wants_next``, one
   query per job, what workers do), then with a job request per job (two queries per job,
   the protocol before; ``dispatch_two_queries``).
2. **ingest, counted** (issue 14's path): each worker streams counted batches (synthetic
   ``[K_roadmap, n_tags]`` counts of ``batch_samples`` samples) as fast as its ``BLOCK``
   publisher allows for ``seconds`` s; the coordinator adds them into a real
   :class:`FoliatedRepMap` (``simple``, the shipped roadmap) → samples/s counted, peak RSS
   of this process (sampled every 20 ms), false requeues (no simulated worker ever dies:
   every requeue is false), malformed and dropped batches, seq gaps.
3. **ingest, raw** (the old path, for comparison): the same with raw samples looked up on
   the coordinator (``add_feedback``), bounded by ``max_pending_samples``.

The ledger is checked against the samples counted in each ingest phase (exact accounting).
"""

from __future__ import annotations

import secrets
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from folifarm.bench.sim_workers import SimMode, SimOptions, SimProcess
from folifarm.shared.motion_job import MotionJob


@dataclass(frozen=True)
class HeadroomOptions:
    workers: int = 16
    seconds: float = 3.0
    jobs: int = 0
    """Dispatch-phase jobs (0: ``max(2000, 60 K)``)."""
    batch_samples: int = 5000
    raw: bool = True
    """Also run the raw-sample phase (the old path)."""
    two_queries: bool = True
    """Also run the dispatch phase with a job request per job (the protocol before results
    asked for the next job, ``wants_next``), side by side."""
    heartbeat_timeout: float = 3.0


class _RssSampler:
    """Peak resident memory of this process (MB), sampled every 20 ms while running."""

    def __init__(self) -> None:
        self.peak = self.before = 0.0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    @staticmethod
    def rss_mb() -> float:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
        return 0.0

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, self.rss_mb())

    def __enter__(self) -> _RssSampler:
        self.peak = self.before = self.rss_mb()
        self._t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join()


def _backend(options: HeadroomOptions, cancel_on_failure: bool = False):
    from folifarm.coordinator.dispatch import DispatchOptions, ZenohBackend
    from folifarm.farm import free_port
    from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"headroom-{secrets.token_hex(3)}"
    session = open_session(ZenohFlags(listen=(endpoint,), mode=ZenohMode.ROUTER,
                                      prefix=prefix))
    from folifarm.shared.keys import Keys

    backend = ZenohBackend(session, Keys(prefix),
                           DispatchOptions(cancel_on_failure=cancel_on_failure,
                                           heartbeat_timeout=options.heartbeat_timeout),
                           owns_session=True)
    return backend, endpoint, prefix


def _wait_alive(backend: Any, n: int, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while len(backend.status().alive_workers) < n:
        if time.monotonic() > deadline:
            raise RuntimeError(f"only {len(backend.status().alive_workers)} of {n} simulated "
                               "workers joined")
        time.sleep(0.05)


def _jobs(problem: Any, n: int, time_limit: float = 1.0) -> list[MotionJob]:
    m = problem.start.manifold
    dof = len(problem.start.q)
    return [MotionJob(f"h{k}", problem.cache_key, m, problem.start.q, problem.start.q,
                      np.zeros((0, dof)), np.zeros((0, dof, dof)), 0.0, time_limit, k)
            for k in range(n)]


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (all its threads, Zenoh's Rust
    ones included), from ``/proc``; ``nan`` where that is not readable."""
    import os

    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def _dispatch_phase(problem: Any, options: HeadroomOptions, piggyback: bool = True
                    ) -> dict[str, Any]:
    backend, endpoint, prefix = _backend(options)
    sim = SimProcess(SimOptions(endpoint, prefix, SimMode.EMPTY, piggyback=piggyback),
                     options.workers)
    try:
        _wait_alive(backend, options.workers)
        noop = lambda *a: None  # noqa: E731
        backend.solve_jobs(problem, _jobs(problem, 2 * options.workers), noop)  # warm
        import os

        n = options.jobs or max(2000, 60 * options.workers)
        jobs = _jobs(problem, n)
        c0, s0 = _cpu_seconds(os.getpid()), _cpu_seconds(sim.process.pid)
        t0 = time.perf_counter()
        out = backend.solve_jobs(problem, jobs, noop)
        dt = time.perf_counter() - t0
        c1, s1 = _cpu_seconds(os.getpid()), _cpu_seconds(sim.process.pid)
        assert all(o.result is not None for o in out)
        requeued = backend.status().requeued
    finally:
        stats = sim.stop()
        backend.close()
    lat = np.asarray(stats.get("offer_seconds", [0.0])) * 1e3
    return {"jobs": n, "seconds": dt, "jobs_per_second": n / dt, "piggyback": piggyback,
            "offer_p50_ms": float(np.percentile(lat, 50)),
            "offer_p99_ms": float(np.percentile(lat, 99)), "requeued": requeued,
            "malformed": backend.malformed, "dropped": backend.batches_dropped,
            # who limits the rate: CPU of this (coordinator) process and of the one
            # simulated-workers process (one GIL: it saturates near 1 core) per job
            "coordinator_cpu_ms_per_job": 1e3 * (c1 - c0) / n,
            "coordinator_cpu_cores": (c1 - c0) / dt,
            "sim_workers_cpu_ms_per_job": 1e3 * (s1 - s0) / n,
            "sim_workers_cpu_cores": (s1 - s0) / dt}


def _ingest_phase(problem: Any, options: HeadroomOptions, mode: SimMode) -> dict[str, Any]:
    from folifarm.coordinator.foliated_repmap import FoliatedRepMap
    from folifarm.coordinator.roadmap import roadmap_for

    roadmap = roadmap_for(problem.robot)
    repmap = FoliatedRepMap(problem, roadmap)
    backend, endpoint, prefix = _backend(options)
    sim = SimProcess(SimOptions(endpoint, prefix, mode, batch_samples=options.batch_samples,
                                stream_seconds=options.seconds), options.workers)
    counted = [0]
    ref = problem.start.manifold

    def on_counts(job: MotionJob, counts: np.ndarray) -> None:
        repmap.add_tag_counts(ref, counts)
        counted[0] += int(counts.sum())

    def on_feedback(job: MotionJob, samples: np.ndarray, tags: np.ndarray) -> None:
        repmap.add_feedback(ref, samples, tags)
        counted[0] += len(tags)

    try:
        _wait_alive(backend, options.workers)
        jobs = _jobs(problem, options.workers, time_limit=options.seconds + 5.0)
        with _RssSampler() as rss:
            t0 = time.perf_counter()
            if mode is SimMode.COUNTS:
                out = backend.solve_jobs(problem, jobs, on_feedback,
                                         classifier=roadmap.components.model,
                                         on_counts=on_counts)
            else:
                out = backend.solve_jobs(problem, jobs, on_feedback)
            dt = time.perf_counter() - t0
        status = backend.status()
        ledger = backend.feedback_ledger()
    finally:
        stats = sim.stop()
        backend.close()
    in_ledger = sum(e.n_samples for e in ledger)
    return {"mode": mode.value, "workers": options.workers, "seconds": dt,
            "samples": counted[0], "samples_per_second": counted[0] / dt,
            "samples_sent": stats.get("samples_sent", -1),
            "batches_sent": stats.get("batches_sent", -1),
            "peak_rss_mb": rss.peak, "rss_before_mb": rss.before,
            "peak_raw_pending_samples": backend.peak_raw_pending,
            "requeued": status.requeued, "malformed": backend.malformed,
            "dropped": status.batches_dropped, "seq_gaps": status.seq_gaps,
            "late": status.batches_late,
            "samples_from_results": backend.book.samples_from_results,
            "ledger_exact": bool(in_ledger == counted[0] == sum(repmap.total_counts().values())),
            "results": sum(1 for o in out if o.result is not None)}


def run_headroom(options: HeadroomOptions) -> dict[str, Any]:
    """The three phases; returns the report (the issue's keys first, then the details)."""
    from folifarm.coordinator.construction import load_problem

    problem = load_problem("simple")
    d = _dispatch_phase(problem, options)
    d2 = _dispatch_phase(problem, options, piggyback=False) if options.two_queries else None
    c = _ingest_phase(problem, options, SimMode.COUNTS)
    r = _ingest_phase(problem, options, SimMode.RAW) if options.raw else None
    report: dict[str, Any] = {
        "dispatch_jobs_per_second": d["jobs_per_second"],
        "offer_p99_ms": d["offer_p99_ms"],
        "ingest_samples_per_second": c["samples_per_second"],
        "coordinator_peak_rss_mb": c["peak_rss_mb"],
        "false_requeues": d["requeued"] + c["requeued"],
        "malformed_batches": d["malformed"] + c["malformed"],
        # every batch that never reached the planner as a batch: dropped by the coordinator
        # (its bounded ingest) plus lost before it (the feedback ring's oldest, dropped when
        # full, and transport losses), which the book sees only as seq gaps; their samples
        # still arrive with the results, so the ledger stays exact
        "dropped_batches": d["dropped"] + c["dropped"] + c["seq_gaps"],
        "dropped_by_coordinator": d["dropped"] + c["dropped"],
        "workers": options.workers,
        "offer_p50_ms": d["offer_p50_ms"],
        "seq_gaps": c["seq_gaps"],
        "late_batches": c["late"],
        "dispatch": d, "ingest_counted": c,
    }
    if r is not None:
        report["ingest_raw"] = r
    if d2 is not None:
        report["dispatch_two_queries"] = d2
    return report


def format_headroom(report: dict[str, Any]) -> str:
    c, d = report["ingest_counted"], report.get("dispatch", {})
    lines = [
        f"farm headroom with {report['workers']} simulated workers",
        f"  dispatch: {report['dispatch_jobs_per_second']:.0f} jobs/s, offer p50 "
        f"{report['offer_p50_ms']:.2f} ms, p99 {report['offer_p99_ms']:.2f} ms; CPU per "
        f"job: coordinator {d.get('coordinator_cpu_ms_per_job', float('nan')):.3f} ms "
        f"({d.get('coordinator_cpu_cores', float('nan')):.2f} cores), simulated workers "
        f"{d.get('sim_workers_cpu_ms_per_job', float('nan')):.3f} ms "
        f"({d.get('sim_workers_cpu_cores', float('nan')):.2f} cores)",
        f"  ingest (counted by the workers): {report['ingest_samples_per_second'] / 1e6:.2f} "
        f"M samples/s, peak RSS {report['coordinator_peak_rss_mb']:.0f} MB, ledger exact "
        f"{c['ledger_exact']}",
    ]
    if "dispatch_two_queries" in report:
        d2 = report["dispatch_two_queries"]
        lines.insert(2, f"  dispatch, a job request per job (before): "
                        f"{d2['jobs_per_second']:.0f} jobs/s, offer p99 "
                        f"{d2['offer_p99_ms']:.2f} ms; CPU per job: coordinator "
                        f"{d2['coordinator_cpu_ms_per_job']:.3f} ms, simulated workers "
                        f"{d2['sim_workers_cpu_ms_per_job']:.3f} ms")
    if "ingest_raw" in report:
        r = report["ingest_raw"]
        lines.append(f"  ingest (raw samples, old path): {r['samples_per_second'] / 1e6:.2f} "
                     f"M samples/s, peak RSS {r['peak_rss_mb']:.0f} MB, peak pending "
                     f"{r['peak_raw_pending_samples']} samples, requeues {r['requeued']}, "
                     f"ledger exact {r['ledger_exact']}")
    lines.append(f"  false requeues {report['false_requeues']}, malformed "
                 f"{report['malformed_batches']}, dropped {report['dropped_batches']} (seq "
                 f"gaps {report['seq_gaps']}: lost before the coordinator, samples delivered "
                 f"with the results), late (after their result, counted with it) "
                 f"{report['late_batches']}")
    return "\n".join(lines)

