"""Plots of ``folifarm bench paper`` (Matplotlib, Agg backend):

* ``success.png`` — grouped success bars, one group per problem, one bar per planner, with
  95 % Wilson intervals (the paper's Fig. 7 layout), at the largest motion time limit;
* ``times.png`` — wall-time box plots of the solved runs per planner, one panel per problem
  (Fig. 6), at the largest motion time limit;
* ``success_vs_time_limit.png`` — success rate vs motion time limit per planner, one panel
  per problem (where experience pays; beyond the paper);
* ``experience.png`` — wall times of the first and second run of each seed (experience
  pairs), one pair of boxes per (problem, planner); unsolved runs drawn at their wall time
  as crosses.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _order(rows: Sequence[dict[str, Any]], key: str) -> list[str]:
    return list(dict.fromkeys(r[key] for r in rows))


def plot_success(summary: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    rows = summary["rows"]
    tl = max(r["time_limit"] for r in rows)
    rows = [r for r in rows if r["time_limit"] == tl]
    problems, planners = _order(rows, "problem"), _order(rows, "planner")
    index = {(r["problem"], r["planner"]): r for r in rows}
    width = 0.8 / max(1, len(planners))
    fig, ax = plt.subplots(figsize=(max(6, 1.8 * len(problems) + 2), 4.2))
    x = np.arange(len(problems))
    for j, pl in enumerate(planners):
        vals, lo, hi = [], [], []
        for pr in problems:
            r = index.get((pr, pl))
            v = 100 * r["success_rate"] if r else np.nan
            vals.append(v)
            lo.append(max(0.0, v - 100 * r["success_ci95"][0]) if r else 0)
            hi.append(max(0.0, 100 * r["success_ci95"][1] - v) if r else 0)
        ax.bar(x - 0.4 + (j + 0.5) * width, vals, width, yerr=[lo, hi], capsize=2,
               label=pl, edgecolor="0.2", linewidth=0.5)
    ax.set_xticks(x, problems)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success (%)")
    ax.set_title(f"success per problem and task planner\n(motion {tl:g} s per task; bars: "
                 "95 % Wilson interval)", fontsize=10)
    ax.legend(fontsize=7, ncol=3, loc="lower left")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_times(summary: dict[str, Any], records: Sequence[dict[str, Any]], path: Path) -> Path:
    plt = _plt()
    rows = summary["rows"]
    tl = max(r["time_limit"] for r in rows)
    problems, planners = _order(rows, "problem"), _order(rows, "planner")
    fig, axes = plt.subplots(1, len(problems), figsize=(max(5.0, 3.6 * len(problems)), 4.4),
                             squeeze=False)
    for ax, pr in zip(axes[0], problems, strict=True):
        data = [[r["wall_seconds"] for r in records if r["problem"] == pr
                 and r["planner"] == pl and float(r["time_limit"]) == tl and r["success"]
                 and r.get("phase") != "second"] for pl in planners]
        ax.boxplot([d if d else [np.nan] for d in data], showfliers=True)
        ax.set_xticks(range(1, len(planners) + 1), planners, rotation=60, ha="right",
                      fontsize=7)
        ax.set_title(pr)
        ax.set_ylabel("wall time of solved runs (s)")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"planning time per problem (motion {tl:g} s per task)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_success_vs_time_limit(summary: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    from matplotlib.ticker import NullLocator

    rows = summary["rows"]
    problems, planners = _order(rows, "problem"), _order(rows, "planner")
    fig, axes = plt.subplots(1, len(problems), figsize=(max(5.0, 3.6 * len(problems)), 3.8),
                             squeeze=False)
    for ax, pr in zip(axes[0], problems, strict=True):
        for pl in planners:
            pts = sorted((r["time_limit"], 100 * r["success_rate"]) for r in rows
                         if r["problem"] == pr and r["planner"] == pl)
            if pts:
                ax.plot(*zip(*pts, strict=True), marker="o", label=pl)
        ax.set_xscale("log")
        # ticks at the measured limits only: on a short log range matplotlib labels the
        # minor ticks too (3x10^-1, 4x10^-1, ...) and the labels overlap
        limits = sorted({float(r["time_limit"]) for r in rows if r["problem"] == pr})
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xticks(limits, [f"{t:g}" for t in limits])
        if len(limits) == 1:
            ax.set_xlim(limits[0] / 1.5, limits[0] * 1.5)
        ax.set_ylim(-3, 103)
        ax.set_xlabel("motion time limit per task (s)")
        ax.set_ylabel("success (%)")
        ax.set_title(pr)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_experience(records: Sequence[dict[str, Any]], path: Path) -> Path | None:
    keys = list(dict.fromkeys((r["problem"], r["planner"]) for r in records
                              if r.get("phase") == "second"))
    if not keys:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(keys) + 1.5), 4.2))
    for i, key in enumerate(keys):
        for j, (phase, colour) in enumerate((("first", "tab:blue"), ("second", "tab:green"))):
            rs = [r for r in records if (r["problem"], r["planner"]) == key
                  and r.get("phase") == phase]
            ok = [r["wall_seconds"] for r in rs if r["success"]]
            bad = [r["wall_seconds"] for r in rs if not r["success"]]
            pos = 3 * i + j + 1
            if ok:
                b = ax.boxplot([ok], positions=[pos], widths=0.7, patch_artist=True)
                b["boxes"][0].set_facecolor(colour)
            if bad:
                ax.plot([pos] * len(bad), bad, "x", color="tab:red")
    ax.set_xticks([3 * i + 1.5 for i in range(len(keys))],
                  [f"{p}\n{q}" for p, q in keys], fontsize=7)
    ax.set_ylabel("wall time (s)")
    ax.set_title("experience: first (blue) vs second (green) run of each seed; "
                 "x = unsolved", fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_all(summary: dict[str, Any], records: Sequence[dict[str, Any]],
             out: Path) -> list[Path]:
    if not summary["rows"]:
        return []
    paths = [plot_success(summary, out / "success.png"),
             plot_times(summary, records, out / "times.png"),
             plot_success_vs_time_limit(summary, out / "success_vs_time_limit.png"),
             plot_experience(records, out / "experience.png")]
    return [p for p in paths if p is not None]
