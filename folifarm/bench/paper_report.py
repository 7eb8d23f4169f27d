"""What ``folifarm bench paper`` writes at the end: ``summary.json`` (issue 10 item 5),
``summary.md`` (the tables a person reads) and the plots (paper Fig. 6-7 layouts, plus
success vs motion time limit)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from folifarm.bench.paper_stats import check_targets, experience_details, summarize, table_one


def _f(v: float | None, fmt: str = "{:.2f}") -> str:
    return "–" if v is None else fmt.format(v)


def format_markdown(summary: dict[str, Any], records: Sequence[dict[str, Any]],
                    options: Any) -> str:
    """``summary.md``: the run protocol, the per-row table, Table I and the experience
    block."""
    n_cap = sum(1 for r in records if r.get("status") == "time_limit")
    n_err = sum(1 for r in records if r.get("status") == "error")
    n_checked = sum(1 for r in records if r.get("plan_check"))
    n_bad = sum(1 for r in records if r.get("status") == "invalid_plan")
    cap = getattr(options, "wall_limit", None)
    lines = [
        "# folifarm bench paper", "",
        f"- profile: `{getattr(options, 'profile', '?')}`; commit `{summary['commit']}`",
        f"- machine: {summary['machine']}",
        f"- runs: {len(records)}; workers per farm: "
        f"{sorted({r.get('workers') for r in records}) if records else '–'}; "
        f"max loops {getattr(options, 'max_loops', '?')}",
        f"- whole-solve wall limit: {'none' if cap is None else f'{cap:g} s'} "
        f"({n_cap} runs hit it and count as failures); runs that raised: {n_err}",
        f"- every returned plan re-checked independently (fresh models, every waypoint: "
        f"collision, constraint, continuity): {n_checked} checked, {n_bad} rejected "
        "(counted as failures)",
        "- success: solved/runs with the 95 % Wilson interval; times (s, wall clock of the "
        "whole solve) and path length (rad) over the solved runs; loops over all runs; "
        "failed tasks = failed / attempted motion tasks pooled over the row's runs; failed "
        "grasp tasks = the same over the tasks inside grasp manifolds (the constrained "
        "slides and drags; placement transits move the arm alone). Several runs are in "
        "flight at once on one farm, so wall times include sharing the workers.",
        "", "## Per problem and planner", "",
        "| problem | planner | time limit (s) | runs | success | 95 % CI | median s | mean s "
        "| median loops | failed tasks | failed grasp tasks | median path |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary["rows"]:
        lo, hi = r["success_ci95"]
        lines.append(
            f"| {r['problem']} | {r['planner']} | {r['time_limit']:g} | {r['runs']} | "
            f"{100 * r['success_rate']:.0f} % | [{100 * lo:.0f}, {100 * hi:.0f}] | "
            f"{_f(r['median_seconds'])} | {_f(r['mean_seconds'])} | "
            f"{_f(r['median_loops'], '{:g}')} | {_f(r['failed_task_fraction'], '{:.0%}')} | "
            f"{_f(r.get('failed_grasp_task_fraction'), '{:.0%}')} | "
            f"{_f(r['median_path_length'])} |")
    t1 = table_one(summary["rows"], records)
    lines += ["", "## Table I: informed vs uniform initialisation (median s of solved runs)",
              ""]
    if t1:
        lines += ["| problem | planner | time limit (s) | informed | uniform | informed faster "
                  "| p (Mann–Whitney) | success informed / uniform |",
                  "|---|---|---|---|---|---|---|---|"]
        for t in t1:
            fast = {True: "yes", False: "**no**", None: "–"}[t["informed_faster"]]
            lines.append(
                f"| {t['problem']} | {t['planner']} | {t['time_limit']:g} | "
                f"{_f(t['informed_median_seconds'])} | {_f(t['uniform_median_seconds'])} | "
                f"{fast} | {_f(t['p_value'])} | {100 * t['informed_success_rate']:.0f} % / "
                f"{100 * t['uniform_success_rate']:.0f} % |")
        lines += ["", "p: two-sided Mann–Whitney U test of the two planners' wall times over "
                  "all runs (an unsolved run ranked slowest); a small p says the difference "
                  "is unlikely to be chance."]
    else:
        lines.append("(no `X-repmap` / `X-repmap-uniform` pair in this bench)")
    lines += ["", "## Experience: first vs second run of each seed (median s of all runs, "
              "an unsolved run at its wall time)",
              ""]
    if summary["experience"]:
        det = {(d["problem"], d["planner"]): d for d in experience_details(records)}
        lines += ["| problem | planner | first | second | speed-up | solved first / second "
                  "| median loops first / second |", "|---|---|---|---|---|---|---|"]
        for e in summary["experience"]:
            d = det[(e["problem"], e["planner"])]
            a, b = e["first_median_seconds"], e["second_median_seconds"]
            sp = f"{a / b:.2f}x" if a and b else "–"
            lines.append(
                f"| {e['problem']} | {e['planner']} | {_f(a)} | {_f(b)} | {sp} | "
                f"{d['first_solved']}/{d['first_runs']} / {d['second_solved']}/"
                f"{d['second_runs']} | {_f(d['first_median_loops'], '{:g}')} / "
                f"{_f(d['second_median_loops'], '{:g}')} |")
    else:
        lines.append("(no experience pairs in this bench)")
    targets = check_targets(summary, records=records)
    if targets:
        lines += ["", "## Targets (issue 10), at the largest motion time limit", "",
                  "| target | measured | met |", "|---|---|---|"]
        lines += [f"| {t['target']} | {t['measured']} | "
                  f"{ {True: 'yes', False: '**no**', None: '–'}[t['met']] } |" for t in targets]
        lines += ["", "Row medians are over the solved runs, experience medians over all runs; "
                  "an experience second run is the same seed again, loading the counts its "
                  "first run saved."]
    errors = [r for r in records if r.get("error")]
    if errors:
        lines += ["", "## Runs that raised", ""]
        lines += [f"- {r['problem']} / {r['planner']} seed {r['seed']} {r.get('phase') or ''}:"
                  f" {r['error'][:300]}" for r in errors[:20]]
    lines += ["", "## Plots", "", "![success](success.png)", "",
              "![times](times.png)", "", "![success vs time limit](success_vs_time_limit.png)",
              ""] + (["![experience](experience.png)", ""] if summary["experience"] else [])
    return "\n".join(lines)


def write_outputs(records: Sequence[dict[str, Any]], out: Path, options: Any, *, commit: str,
                  machine: str) -> dict[str, Any]:
    """Write ``summary.json``, ``summary.md`` and (``options.plots``) the plots into
    ``out``; returns the summary."""
    problems = list(getattr(options, "problems", ()))
    planners = list(getattr(options, "planners", ()))
    summary = summarize(records, commit=commit, machine=machine, problem_order=problems,
                        planner_order=planners)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(format_markdown(summary, records, options))
    if getattr(options, "plots", True) and records:
        from folifarm.bench.paper_plots import plot_all

        plot_all(summary, records, out)
    return summary
