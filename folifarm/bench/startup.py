"""``folifarm bench startup``: where the wall time of a one-shot solve goes.

Each phase is a fresh subprocess, timed from outside (``time.perf_counter`` around
``subprocess.run``), ``repeat`` times; the report gives each run and the median:

* ``import``: ``python -c "import folifarm"`` (the public names load lazily);
* ``import_api``: ``from folifarm import solve, load_problem, SolveOptions`` (what a
  script that solves imports before its first call);
* ``help``: ``folifarm --help`` (no command module imported);
* ``solve_local``: ``folifarm solve PROBLEM --local --json`` (planning in the process);
* ``solve_farm``: ``folifarm solve PROBLEM --json`` (the embedded farm: a coordinator and
  one spawned worker per core, or ``workers``).

For the two solves the summary's own ``wall_seconds`` (planning) and ``total_seconds`` (the
process's wall time up to the summary) are kept beside the outer measurement, so
``start_up_seconds`` = ``total_seconds - wall_seconds`` is what is not planning. Run with
the problem's construction cache warm (one untimed ``--local`` solve first, unless
``warm`` is off).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class StartupOptions:
    problem: str = "simple"
    repeat: int = 3
    workers: int | None = None
    warm: bool = True
    phases: tuple[str, ...] = ("import", "import_api", "help", "solve_local", "solve_farm")


def _commands(options: StartupOptions) -> dict[str, list[str]]:
    py = sys.executable
    cli = [py, "-m", "folifarm.cli"]
    farm = [*cli, "solve", options.problem, "--json"]
    if options.workers is not None:
        farm += ["--workers", str(options.workers)]
    return {"import": [py, "-c", "import folifarm"],
            "import_api": [py, "-c", "from folifarm import solve, load_problem, SolveOptions"],
            "help": [*cli, "--help"],
            "solve_local": [*cli, "solve", options.problem, "--local", "--json"],
            "solve_farm": farm}


def _once(cmd: list[str]) -> dict[str, Any]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    row: dict[str, Any] = {"seconds": round(time.perf_counter() - t0, 4),
                           "exit_code": proc.returncode}
    if "solve" in cmd and proc.stdout.strip():
        try:
            s = json.loads(proc.stdout.strip().splitlines()[-1])
            row.update(success=s.get("success"), wall_seconds=s.get("wall_seconds"),
                       total_seconds=s.get("total_seconds"))
            row["start_up_seconds"] = round(s["total_seconds"] - s["wall_seconds"], 4)
        except (ValueError, KeyError, TypeError):
            pass
    return row


def run_startup_bench(options: StartupOptions = StartupOptions()) -> dict[str, Any]:
    """Time every phase of ``options``; JSON-ready."""
    commands = _commands(options)
    if options.warm:
        subprocess.run(commands["solve_local"], capture_output=True, timeout=600)
    report: dict[str, Any] = {"problem": options.problem, "repeat": options.repeat,
                              "python": sys.executable, "phases": {}}
    for name in options.phases:
        runs = [_once(commands[name]) for _ in range(options.repeat)]
        report["phases"][name] = {"median_seconds": statistics.median(r["seconds"]
                                                                      for r in runs),
                                  "runs": runs}
    return report


def format_startup(report: dict[str, Any]) -> str:
    lines = [f"start-up phases ({report['problem']}, median of {report['repeat']}):"]
    for name, phase in report["phases"].items():
        extra = ""
        ups = [r["start_up_seconds"] for r in phase["runs"] if "start_up_seconds" in r]
        if ups:
            extra = f" (not planning: {statistics.median(ups):.2f} s)"
        lines.append(f"  {name:<12} {phase['median_seconds']:6.2f} s{extra}")
    return "\n".join(lines)


def add_startup(sub: Any) -> None:
    """Register ``folifarm bench startup`` on the ``bench`` sub-parsers."""
    p = sub.add_parser("startup", help="where a one-shot solve's wall time goes (imports, "
                       "--help, --local solve, embedded-farm solve)")
    p.add_argument("--problem", default="simple", help="problem solved (default simple)")
    p.add_argument("--repeat", type=int, default=3, help="runs of each phase (default 3)")
    p.add_argument("--workers", type=int, default=None,
                   help="the embedded farm's workers (default: one per core)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_run)


def _run(args: Any) -> int:
    from folifarm.shared.errors import FolifarmError

    if args.repeat < 1:
        raise FolifarmError("--repeat must be at least 1")
    report = run_startup_bench(StartupOptions(problem=args.problem, repeat=args.repeat,
                                              workers=args.workers))
    print(json.dumps(report, indent=2) if args.json else format_startup(report))
    return 0
