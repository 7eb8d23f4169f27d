"""``folifarm bench plan-time`` (logic and output; the timing target lives in its report)."""

from __future__ import annotations

import json
from pathlib import Path

from folifarm.cli import main


def test_plan_time_bench_reports_every_planner_and_case(built_problems, tmp_path: Path,
                                                        capsys) -> None:
    built_problems("simple")
    out = tmp_path / "plan-time.json"
    assert main(["bench", "plan-time", "--problem", "simple", "--samples", "20000",
                 "--rounds", "2", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    rows = report["rows"]
    assert [(r["planner"], r["counts"]) for r in rows] == [
        (p, c) for p in ("mtg-repmap", "mdp-repmap") for c in ("none", "one", "spread")]
    assert all(r["sequence"] and r["first_ms"] > 0 and r["max_ms"] >= r["median_ms"]
               for r in rows)
    assert {r["samples"] for r in rows} == {0, 20000}
    assert report["target_ms"] == 100.0 and report["commit"]
    assert "| mdp-repmap | one | 20,000 |" in capsys.readouterr().out


def test_plan_time_refuses_a_baseline_planner(capsys) -> None:
    assert main(["bench", "plan-time", "--planners", "mtg"]) == 2
    assert "--planners: mtg" in capsys.readouterr().err
