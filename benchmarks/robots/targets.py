"""Issue 24's targets, measured as a user runs them: for each problem, ``folifarm solve NAME
--local --seed S`` (mtg-repmap) for S in 0..4, then the independent plan check
(``folifarm.bench.plan_check``) and ``folifarm validate`` (SAPIEN, CPU) on every plan.
Writes ``results.json`` and ``summary.md`` beside this file.

    python benchmarks/robots/targets.py [--problems simple-ur5 simple-box simple-mesh]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _run(*args: str, timeout: float = 900) -> tuple[int, str, float]:
    """Exit code, stdout (the JSON line last) and wall seconds of a ``folifarm`` command."""
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "folifarm.cli", *args], capture_output=True,
                       text=True, timeout=timeout)
    if r.returncode not in (0, 1):
        print(r.stderr[-2000:], file=sys.stderr)
    return r.returncode, r.stdout or "{}", time.perf_counter() - t0


def _r(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problems", nargs="+", default=["simple-ur5", "simple-box", "simple-mesh"])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--planner", default="mtg-repmap")
    args = ap.parse_args()
    from folifarm.bench.plan_check import check_plan
    from folifarm.coordinator.construction import load_problem

    rows = []
    tmp = Path(tempfile.mkdtemp())
    for name in args.problems:
        problem = load_problem(name)
        for seed in range(args.seeds):
            out = tmp / f"{name}-{seed}.json"
            rc, text, wall = _run("solve", name, "--local", "--seed", str(seed), "--planner",
                                  args.planner, "--json", "--out", str(out))
            summary = json.loads(text.strip().splitlines()[-1]) if rc in (0, 1) else {}
            row = {"problem": name, "seed": seed, "success": bool(summary.get("success")),
                   "loops": summary.get("loops"), "wall_seconds": summary.get("wall_seconds"),
                   "process_seconds": round(wall, 2), "plan_check": None, "validate": None}
            if row["success"]:
                row["plan_check"] = check_plan(json.loads(out.read_text()), problem) or "ok"
                rc_v, text_v, _ = _run("validate", str(out), "--json")
                rep = json.loads(text_v.strip().splitlines()[-1])
                row["validate"] = {"ok": rc_v == 0, **{k: rep.get(k) for k in (
                    "max_tracking_error_rad", "max_object_tilt_deg",
                    "object_final_position_error_m", "failures")}}
            rows.append(row)
            print(json.dumps(row), flush=True)
    load = os.getloadavg()
    (HERE / "results.json").write_text(json.dumps({"planner": args.planner, "rows": rows,
                                                   "load_after": load}, indent=2))
    lines = ["# Issue 24 targets: other robots and objects", "",
             f"`folifarm solve NAME --local --seed S` ({args.planner}), then the plan check and "
             f"`folifarm validate` on each plan. 2-core VM, load average after the run "
             f"{load[0]:.1f}.", "",
             "| problem | seed | solved | loops | planning s | process s | plan check | "
             "validate | tracking rad | tilt deg | final error m |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        v = r["validate"] or {}
        lines.append(f"| {r['problem']} | {r['seed']} | {'yes' if r['success'] else 'no'} | "
                     f"{r['loops']} | {r['wall_seconds']} | {r['process_seconds']} | "
                     f"{r['plan_check']} | {'pass' if v.get('ok') else ('fail' if v else '-')} | "
                     f"{_r(v.get('max_tracking_error_rad'))} | {_r(v.get('max_object_tilt_deg'))}"
                     f" | {_r(v.get('object_final_position_error_m'))} |")
    (HERE / "summary.md").write_text("\n".join(lines) + "\n")
    return 0 if all(r["success"] and r["plan_check"] == "ok" and (r["validate"] or {}).get("ok")
                    for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
