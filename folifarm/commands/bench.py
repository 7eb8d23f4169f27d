"""``folifarm bench``: benchmarks. Each benchmark is a sub-command (``motion`` now; a farm
benchmark is added the same way, with its own ``_add_*`` function)."""

from __future__ import annotations

import argparse
import math

from folifarm.shared.errors import FolifarmError


def _positive_int(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError("must be at least 1")
    return v


def _positive_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError("must be a positive number")
    return v


def _run_motion(args: argparse.Namespace) -> int:
    from folifarm.bench.motion import BenchOptions, format_table, run_motion_bench, write_report

    try:
        report = run_motion_bench(BenchOptions(tasks=args.tasks, seed=args.seed,
                                               time_limit=args.time_limit,
                                               progress=not args.no_progress,
                                               broadphase=not args.no_broadphase,
                                               rate_configurations=args.rate_configurations))
    except ValueError as exc:
        raise FolifarmError(str(exc)) from exc
    print(format_table(report))
    if args.json:
        write_report(report, args.json)
    return 0


def _add_motion(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("motion", help="worker motion planner vs OMPL on shipped-problem tasks")
    p.add_argument("--tasks", type=_positive_int, default=30,
                   help="number of planning tasks (default 30, ~3 min on 2 cores)")
    p.add_argument("--seed", type=int, default=0, help="seed of the task draw and planners")
    p.add_argument("--time-limit", type=_positive_float, default=2.0,
                   help="seconds per planning call (default 2.0)")
    p.add_argument("--json", metavar="OUT", help="write the full report as JSON here")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-broadphase", action="store_true",
                   help="Coal alone as collision checker for every planner (default: the "
                   "two-tier sphere broadphase + Coal, with a Coal-only 'folifarm-coal' run "
                   "side by side)")
    p.add_argument("--rate-configurations", type=_positive_int, default=3000, metavar="N",
                   help="uniform configurations per scene for the two-tier vs Coal-only "
                   "rates and agreement count (default 3000)")
    p.set_defaults(func=_run_motion)


def _run_farm(args: argparse.Namespace) -> int:
    from folifarm.bench.farm import FarmBenchOptions, format_report, run_farm_bench, write_report

    report = run_farm_bench(FarmBenchOptions(problem=args.problem, seeds=tuple(args.seeds),
                                             round_trips=args.round_trips, batch=args.batch))
    print(format_report(report))
    if args.json:
        write_report(report, args.json)
    return 0


def _add_farm(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("farm", help="Zenoh farm: dispatch round trip, overhead vs --local, "
                       "throughput with 1 and 2 workers")
    p.add_argument("--problem", default="simple", help="shipped problem (default simple)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                   help="planner seeds of the overhead runs (default 0 1 2)")
    p.add_argument("--round-trips", type=_positive_int, default=50,
                   help="empty jobs timed one by one (default 50)")
    p.add_argument("--batch", type=_positive_int, default=32,
                   help="jobs of the throughput batch (default 32)")
    p.add_argument("--json", metavar="OUT", help="write the full report as JSON here")
    p.set_defaults(func=_run_farm)


def _run_mbm(args: argparse.Namespace) -> int:
    from pathlib import Path

    from folifarm.bench.mbm import (
        SCENARIOS,
        MbmOptions,
        format_table,
        parse_range,
        run_mbm_bench,
        write_report,
    )

    root = Path(args.dir)
    if not root.is_dir():
        raise FolifarmError(f"{root}: not a folder (unpack MotionBenchMaker's problems there)")
    bad = [s for s in args.scenarios if s not in SCENARIOS]
    if bad:
        raise FolifarmError(f"unknown scenario(s) {', '.join(bad)}; known: {', '.join(SCENARIOS)}")
    try:
        requests = parse_range(args.requests)
    except ValueError as exc:
        raise FolifarmError(str(exc)) from exc
    report = run_mbm_bench(MbmOptions(root=root, scenarios=tuple(args.scenarios),
                                      requests=requests, time_limit=args.time_limit,
                                      clearance=args.clearance, seed=args.seed,
                                      progress=not args.no_progress,
                                      broadphase=not args.no_broadphase))
    print(format_table(report))
    if args.json:
        write_report(report, args.json)
    return 0


def _non_negative_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError("must be a non-negative number")
    return v


def _add_mbm(sub: argparse._SubParsersAction) -> None:
    from folifarm.bench.mbm import SCENARIOS

    p = sub.add_parser(
        "mbm", help="MotionBenchMaker Panda requests: folifarm vs OMPL RRTConnect (0.005 rad)",
        description="Plan MotionBenchMaker requests (MoveIt scene + joint goal, the request's "
        "finger opening) with folifarm's free-arm planner and OMPL RRTConnect checking every "
        "0.005 rad with the same checker; every path is re-checked at 0.005 rad in a fresh "
        "zero-clearance Coal world. Requests outside the joint limits are refused and listed.")
    p.add_argument("dir", help="folder with <scenario>_panda/ sub-folders (unpacked "
                   "panda-problems tarball, e.g. shared/mbm/ unpacked)")
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), metavar="NAME",
                   help=f"scenarios (default all: {', '.join(SCENARIOS)})")
    p.add_argument("--requests", default="1-20", help="request numbers, e.g. 1-50 or 1,4,7-9 "
                   "(default 1-20)")
    p.add_argument("--time-limit", type=_positive_float, default=10.0,
                   help="seconds per planning call (default 10)")
    p.add_argument("--clearance", type=_non_negative_float, default=0.0,
                   help="collision margin of the planners' checker, m (default 0)")
    p.add_argument("--seed", type=int, default=0, help="planner seed (default 0)")
    p.add_argument("--json", metavar="OUT", help="write the full report as JSON here")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-broadphase", action="store_true",
                   help="Coal alone as the planners' collision checker (default: two-tier)")
    p.set_defaults(func=_run_mbm)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``bench`` and its benchmark sub-commands to the ``folifarm`` parser."""
    p = subparsers.add_parser("bench", help="benchmarks (motion planner, ...)")
    sub = p.add_subparsers(dest="benchmark", metavar="BENCHMARK")
    sub.required = True
    _add_motion(sub)
    _add_farm(sub)
    _add_mbm(sub)
