"""Statistics of ``folifarm bench paper`` (pure: run records in, summary out).

A run record is one line of ``runs.jsonl`` (a dict; see :mod:`folifarm.bench.paper`). Rows
group the runs of one (problem, planner, motion time limit) that start without experience
(plain runs and ``first`` runs of experience pairs, which are plain runs that also saved
their counts); the experience block pairs each seed's first and second run (issue 10 item 5
for the format):

* ``success_rate`` = solved / runs, with the 95 % Wilson score interval ``success_ci95``;
* ``median_seconds``, ``mean_seconds``, ``median_path_length``: over the *solved* runs
  (wall seconds of the whole solve; rad); ``None`` when no run solved;
* ``median_loops``: over every run (an unsolved run counts the loops it used);
* ``failed_task_fraction``: failed motion tasks / attempted motion tasks, pooled over the
  row's runs (``None`` when no task was attempted); ``failed_grasp_task_fraction``: the
  same over the tasks inside grasp manifolds (the constrained motions; placement transits
  move the arm alone and rarely fail, so the pooled fraction understates how hard the
  problem's constrained motions are; ``None`` for runs recorded before it was counted);
* experience ``first_median_seconds`` / ``second_median_seconds``: over *every* run of the
  phase, an unsolved run counted at its wall time (at least the whole-solve cap), so that a
  first run that timed out and a second that solved count as the speed-up they are;
* Table I ``p_value``: the two-sided Mann–Whitney U test of informed vs uniform wall
  times over every run, an unsolved run ranked slower than every solved one (a rank test
  needs no more than that order): how likely a difference of medians at least this large
  is when initialisation makes none (with 5 runs each, no difference is significant
  below p ≈ 0.008, all five of one side faster than all five of the other).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from scipy.stats import mannwhitneyu

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (``(0, 1)`` for ``n == 0``)."""
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= n:
        raise ValueError(f"successes {successes} not in [0, {n}]")
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    # the bounds are exactly 0 / 1 at 0 / n successes (the formula gives 1 - 1e-16 there,
    # a negative error bar in the plots)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def _median(values: Sequence[float]) -> float | None:
    return float(statistics.median(values)) if values else None


def _mean(values: Sequence[float]) -> float | None:
    return float(statistics.fmean(values)) if values else None


def run_key(record: dict[str, Any]) -> tuple[str, str, int, float, str]:
    """The identity of a run: (problem, planner, seed, time limit, experience phase)."""
    return (str(record["problem"]), str(record["planner"]), int(record["seed"]),
            float(record["time_limit"]), str(record.get("phase") or ""))


def failed_task_fraction(records: Iterable[dict[str, Any]], prefix: str = ""
                         ) -> float | None:
    """Failed motion tasks over attempted motion tasks, pooled over ``records``
    (``prefix="grasp_"``: the tasks inside grasp manifolds)."""
    attempted = failed = 0
    for r in records:
        attempted += int(r.get(f"{prefix}tasks_attempted", 0))
        failed += int(r.get(f"{prefix}tasks_failed", 0))
    return failed / attempted if attempted else None


def summarize_row(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One summary row from the runs of one (problem, planner, time limit)."""
    first = records[0]
    n = len(records)
    solved = [r for r in records if r["success"]]
    lo, hi = wilson_interval(len(solved), n)
    return {
        "problem": first["problem"], "planner": first["planner"],
        "time_limit": float(first["time_limit"]), "runs": n,
        "success_rate": len(solved) / n, "success_ci95": [lo, hi],
        "median_seconds": _median([float(r["wall_seconds"]) for r in solved]),
        "mean_seconds": _mean([float(r["wall_seconds"]) for r in solved]),
        "median_loops": _median([float(r["loops"]) for r in records]),
        "failed_task_fraction": failed_task_fraction(records),
        "failed_grasp_task_fraction": failed_task_fraction(records, "grasp_"),
        "median_path_length": _median([float(r["path_length"]) for r in solved]),
    }


def _order(values: Iterable[str], preferred: Sequence[str]) -> list[str]:
    vals = list(dict.fromkeys(values))
    return sorted(vals, key=lambda v: (preferred.index(v) if v in preferred else len(preferred),
                                       v))


def summarize(records: Sequence[dict[str, Any]], *, commit: str, machine: str,
              problem_order: Sequence[str] = (), planner_order: Sequence[str] = ()
              ) -> dict[str, Any]:
    """``summary.json``: ``{"commit", "machine", "rows", "experience"}`` (issue 10 item 5)."""
    groups: dict[tuple[str, str, float], list[dict[str, Any]]] = {}
    pairs: dict[tuple[str, str], dict[str, list[dict[str, Any]]]] = {}
    for r in records:
        phase = r.get("phase") or ""
        if phase:
            d = pairs.setdefault((r["problem"], r["planner"]), {"first": [], "second": []})
            d[phase].append(r)
        if phase != "second":
            groups.setdefault((r["problem"], r["planner"], float(r["time_limit"])), []).append(r)
    problems = _order([k[0] for k in groups] + [k[0] for k in pairs], problem_order)
    planners = _order([k[1] for k in groups] + [k[1] for k in pairs], planner_order)

    def sort_key(k: tuple) -> tuple:
        return (problems.index(k[0]), planners.index(k[1])) + tuple(k[2:])

    rows = [summarize_row(groups[k]) for k in sorted(groups, key=sort_key)]
    experience = []
    for k in sorted(pairs, key=sort_key):
        first = [float(r["wall_seconds"]) for r in pairs[k]["first"]]
        second = [float(r["wall_seconds"]) for r in pairs[k]["second"]]
        experience.append({"problem": k[0], "planner": k[1],
                           "first_median_seconds": _median(first),
                           "second_median_seconds": _median(second)})
    return {"commit": commit, "machine": machine, "rows": rows, "experience": experience}


def experience_details(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (problem, planner): runs, solved and median loops of the first and second runs
    (what ``summary.md`` shows next to the experience medians)."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for r in records:
        phase = r.get("phase") or ""
        if not phase:
            continue
        d = out.setdefault((r["problem"], r["planner"]), {"first": [], "second": []})
        d[phase].append(r)
    return [{"problem": p, "planner": q,
             **{f"{ph}_runs": len(v[ph]) for ph in ("first", "second")},
             **{f"{ph}_solved": sum(1 for r in v[ph] if r["success"])
                for ph in ("first", "second")},
             **{f"{ph}_median_loops": _median([float(r["loops"]) for r in v[ph]])
                for ph in ("first", "second")}}
            for (p, q), v in out.items()]


def rank_test_p(a: Sequence[dict[str, Any]], b: Sequence[dict[str, Any]]) -> float | None:
    """Two-sided Mann–Whitney U p-value of the wall times of runs ``a`` vs runs ``b``, an
    unsolved run ranked after every solved one (``None`` with fewer than 2 runs a side)."""
    if len(a) < 2 or len(b) < 2:
        return None

    def times(runs: Sequence[dict[str, Any]]) -> list[float]:
        return [float(r["wall_seconds"]) if r["success"] else math.inf for r in runs]

    x, y = times(a), times(b)
    if len(set(x + y)) == 1:
        return 1.0  # all equal (e.g. every run unsolved): no evidence of a difference
    # ranks only: replace inf by a value above every finite time (scipy's tie correction
    # then treats the unsolved runs as the ties they are)
    finite = [v for v in x + y if math.isfinite(v)]
    top = (max(finite) if finite else 0.0) + 1.0
    x = [v if math.isfinite(v) else top for v in x]
    y = [v if math.isfinite(v) else top for v in y]
    return float(mannwhitneyu(np.array(x), np.array(y), alternative="two-sided").pvalue)


def _plain_runs(records: Sequence[dict[str, Any]], problem: str, planner: str,
                time_limit: float) -> list[dict[str, Any]]:
    """The runs of one summary row: not experience second runs (see :func:`summarize`)."""
    return [x for x in records if x["problem"] == problem and x["planner"] == planner
            and float(x["time_limit"]) == time_limit and (x.get("phase") or "") != "second"]


def table_one(rows: Sequence[dict[str, Any]],
              records: Sequence[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Table I: each ``X-repmap`` row next to its ``X-repmap-uniform`` row (same problem and
    time limit): informed vs uniform initialisation, median seconds and success rate; with
    the run ``records``, also ``p_value`` (:func:`rank_test_p` of the two rows' runs)."""
    index = {(r["problem"], r["planner"], r["time_limit"]): r for r in rows}
    out = []
    for r in rows:
        if not r["planner"].endswith("-repmap"):
            continue
        u = index.get((r["problem"], r["planner"] + "-uniform", r["time_limit"]))
        if u is None:
            continue
        a, b = r["median_seconds"], u["median_seconds"]
        t = {"problem": r["problem"], "planner": r["planner"],
             "time_limit": r["time_limit"],
             "informed_median_seconds": a, "uniform_median_seconds": b,
             "informed_success_rate": r["success_rate"],
             "uniform_success_rate": u["success_rate"],
             "informed_faster": None if a is None or b is None else a < b}
        if records is not None:
            t["p_value"] = rank_test_p(_plain_runs(records, r["problem"], r["planner"],
                                                   r["time_limit"]),
                                       _plain_runs(records, u["problem"], u["planner"],
                                                   u["time_limit"]))
        out.append(t)
    return out


def _row(rows: Sequence[dict[str, Any]], problem: str, planner: str) -> dict[str, Any] | None:
    tl = max((r["time_limit"] for r in rows), default=None)
    return next((r for r in rows if r["problem"] == problem and r["planner"] == planner
                 and r["time_limit"] == tl), None)


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.0f} %"


def _s(v: float | None) -> str:
    return "–" if v is None else f"{v:.2f} s"


def check_targets(summary: dict[str, Any], hard: Sequence[str] = ("sequential", "crossing"),
                  records: Sequence[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """The issue-10 targets against ``summary`` (rows at the largest motion time limit):
    ``{"target", "measured", "met"}`` each (``met`` ``None`` when the rows are missing);
    with the run ``records``, Table I's measurement also gives its rank-test p-value."""
    rows, out = summary["rows"], []

    def add(target: str, measured: str, met: bool | None) -> None:
        out.append({"target": target, "measured": measured, "met": met})

    r = _row(rows, "simple", "mtg-repmap")
    if r:
        add("simple: mtg-repmap 100 % success, median wall <= 5 s",
            f"{_pct(r['success_rate'])}, median {_s(r['median_seconds'])}",
            r["success_rate"] == 1.0 and r["median_seconds"] is not None
            and r["median_seconds"] <= 5.0)
    for problem in hard:
        for base in ("mtg", "mdp"):
            b, m = _row(rows, problem, base), _row(rows, problem, base + "-repmap")
            if b:
                f, fg = b["failed_task_fraction"], b.get("failed_grasp_task_fraction")
                add(f"{problem}: {base} failed-task fraction >= 50 %",
                    _pct(f) + ("" if fg is None else f" (grasp tasks: {_pct(fg)})"),
                    None if f is None else f >= 0.5)
            if b and m:
                sb, sm = b["success_rate"], m["success_rate"]
                tb, tm = b["median_seconds"], m["median_seconds"]
                if sb >= 0.95 and sm >= 0.95:
                    met = tb is not None and tm is not None and tm <= 0.5 * tb
                    what = "median <= 0.5x baseline (both >= 95 %)"
                else:
                    # 1e-12: 1.0 - 0.8 is 0.19999999999999996 (5/5 vs 4/5 is 20 points)
                    met = sm >= 0.95 and sm - sb >= 0.2 - 1e-12
                    what = ">= 95 % success and >= 20 points above the baseline"
                add(f"{problem}: {base}-repmap {what}",
                    f"{_pct(sm)} vs {_pct(sb)}; median {_s(tm)} vs {_s(tb)}", met)
    problems = list(dict.fromkeys(r["problem"] for r in rows))
    for problem in problems:
        a, b = _row(rows, problem, "mdp-repmap"), _row(rows, problem, "mtg-repmap")
        if a and b:
            add(f"{problem}: mdp-repmap success >= mtg-repmap - 5 points",
                f"{_pct(a['success_rate'])} vs {_pct(b['success_rate'])}",
                a["success_rate"] >= b["success_rate"] - 0.05 - 1e-12)
    for t in table_one(rows, records):
        p = t.get("p_value")
        add(f"Table I, {t['problem']} / {t['planner']}: informed init lowers the median time",
            f"{_s(t['informed_median_seconds'])} vs uniform {_s(t['uniform_median_seconds'])}"
            + ("" if p is None else f" (Mann–Whitney p = {p:.2f})"),
            t["informed_faster"])
    for e in summary["experience"]:
        if e["problem"] not in hard:
            continue
        a, b = e["first_median_seconds"], e["second_median_seconds"]
        add(f"experience, {e['problem']} / {e['planner']}: second run >= 2x faster (median)",
            f"first {_s(a)}, second {_s(b)}",
            None if a is None or b is None else b <= 0.5 * a)
    return out
