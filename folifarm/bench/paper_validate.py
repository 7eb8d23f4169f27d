"""``folifarm bench paper --validate``: every returned plan checked under physics (SAPIEN) on
the farm's workers, in parallel, after the planning runs (issue 13 item 4).

* While the bench runs, :class:`PlanSaver` (around the bench's executor) writes each solved
  run's plan to ``DIR/plans/<run id>.json`` (a plan file as ``folifarm solve --out`` writes
  it; ``folifarm validate``/``view`` open it).
* When every run is done, :func:`validate_runs` sends the plans not checked yet to the farm's
  workers (:class:`folifarm.validation_client.FarmValidator`, one check per worker at once):
  the checks run after the planning, never beside it, so they cannot slow the runs being
  timed. Each answer is one line of ``DIR/validation.jsonl`` (appended at once: a stopped
  bench resumes the checks too).
* :func:`merge_validation` adds each run's ``validation`` object to its ``runs.jsonl`` record
  (``status``: ``executed``, ``failed`` — ``failed`` names the checks —, ``error`` — no report:
  ``message`` says why —, ``no_plan`` — the run returned none —, ``not_checked`` — solved
  before ``--validate`` was used, so no plan was kept); :func:`add_to_summary` adds the
  counts per (problem, planner) to ``summary.json`` (``validation``) and a table to
  ``summary.md``. A failed physics check does not change the run's planning ``success``: it
  is reported beside it.
"""

from __future__ import annotations

import json
import os
import threading
from collections import Counter
from collections.abc import Collection, Sequence
from enum import StrEnum
from pathlib import Path
from typing import Any

from folifarm.bench.paper_stats import run_key

PLANS_DIR = "plans"
VALIDATION_FILE = "validation.jsonl"


class ValidationStatus(StrEnum):
    EXECUTED = "executed"
    FAILED = "failed"
    ERROR = "error"
    NO_PLAN = "no_plan"
    NOT_CHECKED = "not_checked"


def run_id(key: tuple[str, str, int, float, str]) -> str:
    """File-name identity of a run key (problem, planner, seed, time limit, phase)."""
    problem, planner, seed, tl, phase = key
    return f"{Path(problem).stem}--{planner}--s{seed}--t{tl:g}--{phase or 'plain'}"


def _plan_path(out: Path, key: tuple) -> Path:
    return out / PLANS_DIR / f"{run_id(key)}.json"


class PlanSaver:
    """The bench's executor, keeping each solved run's plan (``summary["plan"]``) on disk;
    everything else is the wrapped executor's."""

    def __init__(self, inner: Any, out: Path) -> None:
        self.inner, self.out = inner, out
        (out / PLANS_DIR).mkdir(parents=True, exist_ok=True)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def run(self, spec: Any, options: Any) -> dict[str, Any]:
        summary = self.inner.run(spec, options)
        plan = summary.pop("plan", None)
        if plan is not None:
            path = _plan_path(self.out, spec.key)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps({**plan, "problem_seed": 0}))
            os.replace(tmp, path)
        return summary

    def close(self) -> None:
        self.inner.close()


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # a torn last line of a stopped bench
            continue
    return out


def pending(out: Path, wanted: Collection[tuple]) -> list[tuple]:
    """Run keys of ``wanted`` with a kept plan and no validation line yet."""
    done = {run_key(r) for r in _read_jsonl(out / VALIDATION_FILE)}
    return [k for k in sorted(wanted) if k not in done and _plan_path(out, k).is_file()]


def _validator_of(executor: Any) -> tuple[Any, Any]:
    """(FarmValidator, problem_of(name) -> (Problem, key or None)) for the bench's farm."""
    from folifarm.validation_client import FarmValidator

    inner = getattr(executor, "inner", executor)
    farm = getattr(inner, "farm", None)
    if farm is not None:  # the embedded farm: its workers hold the problems already
        backend = farm.backend

        def workers() -> list[str]:
            return [w.worker_id for w in backend.status().alive_workers]

        def problem_of(name: str) -> tuple[Any, str | None]:
            problem = inner.solver.problem(name)
            return problem, backend.register_problem(problem)

        return FarmValidator(farm.coordinator.session, farm.coordinator.keys, workers), \
            problem_of
    client = inner.client  # a farm at --connect: the problem is sent in full
    lock, built = threading.Lock(), {}

    def remote_workers() -> list[str]:
        return [w.worker_id for w in client.status().alive_workers]

    def remote_problem(name: str) -> tuple[Any, str | None]:
        from folifarm.coordinator.construction import load_problem

        with lock:
            if name not in built:
                built[name] = load_problem(name)
            return built[name], None

    return FarmValidator(client.session, client.keys, remote_workers), remote_problem


def validate_runs(out: Path, wanted: Collection[tuple], executor: Any, *,
                  progress: bool = True) -> int:
    """Check every pending plan on the farm behind ``executor``; returns how many."""
    from tqdm import tqdm

    from folifarm.validation_client import CheckOutcome, PlanCheck

    keys = pending(out, wanted)
    if not keys:
        return 0
    validator, problem_of = _validator_of(executor)
    checks = []
    for k in keys:
        problem, pkey = problem_of(k[0])
        checks.append(PlanCheck(_plan_path(out, k).read_bytes(), problem, pkey,
                                label=json.dumps(list(k))))
    lock = threading.Lock()
    bar = tqdm(total=len(checks), desc="validate (SAPIEN)", unit="plan", disable=not progress)

    def write(o: CheckOutcome) -> None:
        problem, planner, seed, tl, phase = json.loads(o.check.label)
        line = {"problem": problem, "planner": planner, "seed": seed, "time_limit": tl,
                "phase": phase, **_outcome(o)}
        with lock, (out / VALIDATION_FILE).open("a") as f:
            f.write(json.dumps(line, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())
            bar.update()

    try:
        validator.check_all(checks, on_done=write)
    finally:
        bar.close()
    return len(checks)


def _outcome(o: Any) -> dict[str, Any]:
    if o.reply is None:
        return {"status": ValidationStatus.ERROR.value, "message": str(o.error),
                "error": None if o.error.code is None else o.error.code.value,
                "failed": [], "check_seconds": round(o.seconds, 3)}
    r = o.reply.report
    return {"status": (ValidationStatus.EXECUTED if r.executed else ValidationStatus.FAILED
                       ).value,
            "failed": [f.check.value for f in r.failures],
            "message": r.failures[0].message if r.failures else "",
            "worker": o.reply.worker_id, "wall_seconds": round(r.wall_seconds, 3),
            "check_seconds": round(o.seconds, 3),
            "trajectory_seconds": round(r.trajectory_seconds, 3),
            "max_tracking_error_rad": r.max_tracking_error_rad,
            "max_object_tilt_deg": r.max_object_tilt_deg,
            "object_final_position_error_m": r.object_final_position_error_m,
            "unexpected_contacts": len(r.unexpected_contacts)}


def merge_validation(out: Path, records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """``records`` with their ``validation`` objects; ``runs.jsonl`` rewritten with them
    (atomically)."""
    found = {run_key(v): {k: x for k, x in v.items() if k not in (
        "problem", "planner", "seed", "time_limit", "phase")}
        for v in _read_jsonl(out / VALIDATION_FILE)}
    merged = []
    for r in records:
        k = run_key(r)
        if k in found:
            v = found[k]
        elif not r.get("success"):
            v = {"status": ValidationStatus.NO_PLAN.value}
        else:
            v = {"status": ValidationStatus.NOT_CHECKED.value}
        merged.append({**r, "validation": v})
    by_key = {run_key(r): r for r in merged}
    runs = out / "runs.jsonl"
    every = [by_key.get(run_key(r), r) for r in _read_jsonl(runs)]
    tmp = runs.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in every))
    os.replace(tmp, runs)
    return merged


def add_to_summary(out: Path, summary: dict[str, Any],
                   records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """``summary`` with ``validation`` (counts overall and per problem and planner);
    ``summary.json`` rewritten and a table appended to ``summary.md``."""
    rows = []
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["problem"], r["planner"]), []).append(r)

    def counts(rs: Sequence[dict[str, Any]]) -> dict[str, Any]:
        st = Counter(r.get("validation", {}).get("status") for r in rs)
        failed = Counter(c for r in rs for c in r.get("validation", {}).get("failed", []))
        return {"plans": sum(1 for r in rs if r.get("success")),
                "checked": st["executed"] + st["failed"], "executed": st["executed"],
                "failed": st["failed"], "errors": st["error"],
                "not_checked": st["not_checked"], "failed_checks": dict(failed)}

    for (problem, planner), rs in sorted(groups.items()):
        rows.append({"problem": problem, "planner": planner, **counts(rs)})
    summary = {**summary, "validation": {**counts(records), "rows": rows}}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    t = summary["validation"]
    md = ["", "## Execution check under physics (`--validate`, SAPIEN on the workers)", "",
          f"Every solved run's plan executed in SAPIEN (TOPP-RA timing, joint drives, the cup "
          f"held during grasps; `folifarm validate` tolerances): {t['checked']} checked, "
          f"{t['executed']} executed, {t['failed']} failed, {t['errors']} could not be "
          f"checked, {t['not_checked']} solved without a kept plan. A physics failure does "
          "not change the planning success above.", "",
          "| problem | planner | plans | checked | executed | failed | errors | failed checks |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        fc = ", ".join(f"{k} ×{v}" for k, v in sorted(r["failed_checks"].items())) or "–"
        md.append(f"| {r['problem']} | {r['planner']} | {r['plans']} | {r['checked']} | "
                  f"{r['executed']} | {r['failed']} | {r['errors']} | {fc} |")
    with (out / "summary.md").open("a") as f:
        f.write("\n".join(md) + "\n")
    return summary
