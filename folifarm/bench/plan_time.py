"""``folifarm bench plan-time``: how long the RepMap task planners' ``plan()`` takes on a
problem with no counts and after many counted samples (issue 10 target: ``mdp-repmap``
``plan()`` ≤ 100 ms on the hard ``crossing`` after 1 M counted samples).

Synthetic counts, as the issue measured them: ``samples`` samples with random roadmap
components, 90 % valid and 10 % object collisions, counted either in one grasp manifold
(``one``, where the SPEC values used to loop) or spread over every manifold of every
foliation (``spread``). For each planner and case: the first ``plan()`` after the counts
(unbounded search) and the median of ``rounds`` more (each bounded by the last path, as in
the planning loop), in ms of wall time on this machine, and whether a sequence came back.
Informed initialisation is off (its seeds are a few hundred samples: noise next to 1 M).
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from folifarm.shared.problem import FoliationKind, ManifoldRef
from folifarm.shared.tags import SampleTag

TARGET_MS = 100.0


@dataclass(frozen=True)
class PlanTimeOptions:
    problem: str = "crossing"
    planners: tuple[str, ...] = ("mtg-repmap", "mdp-repmap")
    samples: int = 1_000_000
    rounds: int = 5
    seed: int = 0


def _counted(planner: Any, case: str, n: int, rng: np.random.Generator) -> None:
    r = planner.repmap
    K = r.roadmap.components.n_components
    labels = rng.integers(0, K, n)
    tags = rng.choice(np.array([SampleTag.VALID, SampleTag.OBJECT_COLLISION], np.uint8), n,
                      p=[0.9, 0.1])
    if case == "one":
        g = next(i for i, f in enumerate(r.problem.foliations) if f.kind is FoliationKind.GRASP)
        r.add_counts(ManifoldRef(g, 0), labels, tags)
        return
    refs = [ManifoldRef(i, k) for i, f in enumerate(r.problem.foliations)
            for k in range(f.n_manifolds)]
    which = rng.integers(0, len(refs), n)
    for j, ref in enumerate(refs):
        sel = which == j
        if sel.any():
            r.add_counts(ref, labels[sel], tags[sel])


def _timed(planner: Any) -> tuple[float, bool]:
    from folifarm.coordinator.tasks import NoTaskSequenceError

    t0 = time.perf_counter()
    try:
        planner.plan()
        ok = True
    except NoTaskSequenceError:
        ok = False
    return 1e3 * (time.perf_counter() - t0), ok


def run_plan_time_bench(options: PlanTimeOptions) -> dict[str, Any]:
    """Measure (see the module docstring); returns the JSON-ready report."""
    from folifarm.coordinator.construction import load_problem
    from folifarm.coordinator.planners import make_task_planner
    from folifarm.coordinator.roadmap import roadmap_for

    problem = load_problem(options.problem)
    roadmap = roadmap_for(problem.robot)
    rows = []
    for name in options.planners:
        for case in ("none", "one", "spread"):
            planner = make_task_planner(name, problem, roadmap, informed_init=False,
                                        seed=options.seed)
            if case != "none":
                _counted(planner, case, options.samples, np.random.default_rng(options.seed))
            first, ok = _timed(planner)
            more = [_timed(planner) for _ in range(options.rounds)]
            rows.append({
                "planner": name, "counts": case,
                "samples": 0 if case == "none" else options.samples,
                "nodes": int(planner.repmap.n_nodes), "edges": int(len(planner.graph.edges)),
                "first_ms": first, "median_ms": statistics.median(m for m, _ in more),
                "max_ms": max([first] + [m for m, _ in more]),
                "sequence": ok and all(o for _, o in more)})
    from folifarm.bench.paper import git_commit, machine_description

    return {"options": asdict(options), "target_ms": TARGET_MS, "rows": rows,
            "commit": git_commit(), "machine": machine_description()}


def format_table(report: dict[str, Any]) -> str:
    o = report["options"]
    lines = [f"plan() on {o['problem']} (ms; target <= {report['target_ms']:g} ms after "
             f"{o['samples']:,} counted samples)",
             "| planner | counts | samples | nodes | edges | first ms | median ms | max ms "
             "| sequence |", "|---|---|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        lines.append(f"| {r['planner']} | {r['counts']} | {r['samples']:,} | {r['nodes']:,} "
                     f"| {r['edges']:,} | {r['first_ms']:.1f} | {r['median_ms']:.1f} | "
                     f"{r['max_ms']:.1f} | {'yes' if r['sequence'] else '**no**'} |")
    return "\n".join(lines)


def write_report(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2))
