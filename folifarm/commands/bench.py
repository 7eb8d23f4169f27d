"""``folifarm bench``: benchmarks. Each benchmark is a sub-command (``motion``, ``farm``,
``paper``, ``mbm``, ``plan-time``, ``startup``), each with its own ``_add_*`` function."""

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

    if args.speculative:
        from folifarm.bench.farm_speculative import (
            SpeculativeBenchOptions,
            format_speculative,
            run_speculative_bench,
        )

        spec = run_speculative_bench(SpeculativeBenchOptions(
            problems=tuple(args.problems), seeds=tuple(args.seeds), workers=args.workers,
            replay_workers=args.simulated_workers or 16, time_limit=args.time_limit,
            replay=not args.no_replay))
        print(format_speculative(spec))
        if args.json:
            write_report(spec, args.json)
        return 0
    if args.simulated_workers:
        from folifarm.bench.farm_headroom import HeadroomOptions, format_headroom, run_headroom

        report = run_headroom(HeadroomOptions(workers=args.simulated_workers,
                                              seconds=args.seconds, raw=not args.no_raw))
        print(format_headroom(report))
        if args.json:
            write_report(report, args.json)
        return 0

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
    p.add_argument("--simulated-workers", type=_positive_int, metavar="K", default=None,
                   help="instead: the coordinator's headroom with K simulated workers (real "
                   "Zenoh sessions, synthetic work, one process): dispatch jobs/s and offer "
                   "latency, feedback ingest samples/s (counted by the workers, and raw "
                   "samples for comparison), peak RSS, false requeues, malformed/dropped "
                   "batches")
    p.add_argument("--seconds", type=float, default=3.0,
                   help="with --simulated-workers: seconds each worker streams (default 3)")
    p.add_argument("--speculative", action="store_true",
                   help="instead: the planning loop with and without speculative dispatch "
                   "on --problems, with --workers real workers, then replayed by 1 and "
                   "--simulated-workers (default 16) simulated workers")
    p.add_argument("--problems", nargs="+", default=["crossing", "sequential"],
                   help="with --speculative: problems (default crossing sequential)")
    p.add_argument("--workers", type=_positive_int, default=2,
                   help="with --speculative: real workers (default 2)")
    p.add_argument("--time-limit", type=float, default=1.0,
                   help="with --speculative: motion-planning seconds per task (default 1)")
    p.add_argument("--no-raw", action="store_true",
                   help="with --simulated-workers: skip the raw-sample (old path) phase")
    p.add_argument("--no-replay", action="store_true",
                   help="with --speculative: real workers only, no replayed rows")
    p.add_argument("--json", metavar="OUT", help="write the full report as JSON here")
    p.set_defaults(func=_run_farm)


def _csv(kind, what: str):
    def parse(text: str):
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"give at least one {what}")
        try:
            return tuple(kind(t) for t in items)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a comma-separated list of {what}s: "
                                             f"{text!r}") from None
    return parse


def _run_paper(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path

    from folifarm.bench.paper import PROFILES, run_paper_bench, stored_options
    from folifarm.coordinator.construction import shipped_problems
    from folifarm.coordinator.planners import PLANNER_NAMES

    # an existing folder resumes (or, --summary-only, summarises) what it was run with,
    # unless --profile says otherwise
    stored = None if args.profile is not None else stored_options(Path(args.out))
    options = stored if stored is not None else PROFILES[args.profile or "quick"]
    changes: dict = {"progress": not args.no_progress, "plots": not args.no_plots}
    if args.problems is not None:
        known = set(shipped_problems())
        bad = [p for p in args.problems if p not in known and not Path(p).is_file()]
        if bad:
            raise FolifarmError(f"--problems: unknown problem {bad[0]!r} (shipped: "
                                f"{', '.join(sorted(known))})")
        changes["problems"] = args.problems
    if args.planners is not None:
        bad = [p for p in args.planners if p not in PLANNER_NAMES]
        if bad:
            raise FolifarmError(f"--planners: unknown planner {bad[0]!r} (known: "
                                f"{', '.join(PLANNER_NAMES)})")
        changes["planners"] = args.planners
    if args.time_limits is not None:
        if any(not (math.isfinite(t) and t > 0) for t in args.time_limits):
            raise FolifarmError("--time-limits: every limit must be a positive number of "
                                "seconds")
        changes["time_limits"] = args.time_limits
    if args.validate:
        changes["validate"] = True
    if args.speculative:
        changes["speculative"] = True
    for name in ("runs", "workers", "in_flight", "max_loops", "connect", "prefix"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    if args.wall_limit is not None:
        changes["wall_limit"] = None if args.wall_limit <= 0 else args.wall_limit
    if args.experience:
        changes["experience_problems"] = changes.get("problems", options.problems)
    if args.no_experience:
        changes["experience_problems"] = ()
    options = replace(options, **changes)
    if options.connect and options.experience_problems:
        if args.experience:
            raise FolifarmError("--experience needs the embedded farm (drop --connect)")
        options = replace(options, experience_problems=())
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FolifarmError(f"--out {out}: exists and is not a folder")
    if args.summary_only and not (out / "runs.jsonl").is_file():
        raise FolifarmError(f"--summary-only: no {out}/runs.jsonl to summarise")
    summary = run_paper_bench(options, out, summary_only=args.summary_only)
    print(f"bench paper ({options.profile}): {len(summary['rows'])} rows, "
          f"{len(summary['experience'])} experience pairs; wrote {out}/summary.md, "
          f"summary.json, runs.jsonl and plots"
          + ("" if options.wall_limit is None else
             f" (whole-solve wall limit {options.wall_limit:g} s: a run past it failed)"))
    print((out / "summary.md").read_text())
    return 0


def _add_paper(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "paper", help="the paper's experiment: problems x task planners x seeds on one farm",
        description="Run every (problem, planner, seed, motion time limit) as its own solve "
        "on one farm (embedded loopback farm by default; several runs in flight at once), "
        "appending each finished run to OUT/runs.jsonl; rerunning with the same OUT resumes "
        "without redoing finished runs. Writes OUT/summary.json, OUT/summary.md (success "
        "with 95 % Wilson intervals, times, loops, failed-task fraction, Table I, "
        "experience first vs second) and plots. Profiles: smoke = one run of simple per "
        "planner (CI); quick = 4 problems x 6 planners x 5 runs at 2 s with a 60 s cap per "
        "solve, plus experience pairs for the RepMap planners on sequential and crossing "
        "(about 30 min on 2 cores); paper = the paper's protocol, 50 runs, 2 s, 100 loops, "
        "no cap.")
    p.add_argument("--profile", choices=("smoke", "quick", "paper"), default=None,
                   help="preset of what to run (default: quick, or for an existing --out "
                   "the options it was run with, from its bench.json); the flags below "
                   "override it")
    p.add_argument("--problems", type=_csv(str, "problem"), default=None,
                   help="comma-separated problems (default: the profile's)")
    p.add_argument("--planners", type=_csv(str, "planner"), default=None,
                   help="comma-separated task planners, e.g. mtg,mtg-repmap,"
                   "mtg-repmap-uniform (default: all six)")
    p.add_argument("--runs", type=_positive_int, default=None,
                   help="seeds per (problem, planner, time limit): 0..N-1")
    p.add_argument("--time-limits", type=_csv(float, "number"), default=None,
                   metavar="S[,S...]", help="motion-planning budgets per task, e.g. 0.3,1,2")
    p.add_argument("--max-loops", type=_positive_int, default=None,
                   help="task-planner rounds per solve (default 100)")
    p.add_argument("--wall-limit", type=float, default=None, metavar="SECONDS",
                   help="cap on one whole solve (quick: 60, paper: none; 0 = none); a run "
                   "past it is a failure")
    p.add_argument("--experience", action="store_true",
                   help="also run each seed of the RepMap planners twice (first with an "
                   "empty experience folder, second loading the first's counts) on every "
                   "selected problem")
    p.add_argument("--no-experience", action="store_true",
                   help="no experience pairs (the quick profile has them on the hard problems)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="worker processes of the embedded farm (default: one per core)")
    p.add_argument("--in-flight", type=_positive_int, default=None,
                   help="runs planned at once (default: the number of workers)")
    p.add_argument("--connect", metavar="EP", default=None,
                   help="use the running farm at this endpoint instead of an embedded one")
    p.add_argument("--prefix", default=None, help="key prefix of that farm")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="output folder (created; an existing one is resumed)")
    p.add_argument("--validate", action="store_true",
                   help="after the runs, check every returned plan under physics (SAPIEN, "
                   "`folifarm validate`) on the farm's workers in parallel: plans kept in "
                   "OUT/plans, outcomes in OUT/validation.jsonl, each run's `validation` in "
                   "runs.jsonl, counts in summary.json/summary.md")
    p.add_argument("--speculative", action="store_true",
                   help="plan every run with speculative dispatch (beyond the paper: idle "
                   "workers also plan the next-best task sequences); default off, the "
                   "paper-faithful loop (also on a --connect farm that defaults it on)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the plots")
    p.add_argument("--summary-only", action="store_true",
                   help="run nothing: write the summary and plots of the runs already in "
                   "DIR (a stopped bench; rerun without it to finish)")
    p.set_defaults(func=_run_paper)


def _run_mbm(args: argparse.Namespace) -> int:
    from pathlib import Path

    from folifarm.bench.mbm import (
        SCENARIOS,
        MbmOptions,
        format_table,
        markdown_table,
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
                                      broadphase=not args.no_broadphase,
                                      mplib=not args.no_mplib,
                                      mplib_python=args.mplib_python))
    print(format_table(report))
    if args.json:
        write_report(report, args.json)
    if args.markdown:
        Path(args.markdown).write_text(markdown_table(report) + "\n")
    return 0


def _non_negative_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError("must be a non-negative number")
    return v


def _add_mbm(sub: argparse._SubParsersAction) -> None:
    from folifarm.bench.mbm import SCENARIOS

    p = sub.add_parser(
        "mbm", help="MotionBenchMaker Panda requests: folifarm vs OMPL RRTConnect (0.005 rad) "
        "and MPLib",
        description="Plan MotionBenchMaker requests (MoveIt scene + joint goal, the request's "
        "finger opening) with folifarm's free-arm planner and OMPL RRTConnect checking every "
        "0.005 rad with the same checker, and MPLib's RRTConnect (raw, simplified and its "
        "time-parameterised output) where MPLib loads; every path is re-checked at 0.005 "
        "rad in a fresh zero-clearance Coal world. Requests outside the joint limits are "
        "refused and listed.")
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
    p.add_argument("--markdown", metavar="OUT", help="write the table as Markdown here")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-broadphase", action="store_true",
                   help="Coal alone as the planners' collision checker (default: two-tier)")
    p.add_argument("--mplib-python", metavar="PYTHON",
                   help="interpreter with MPLib installed (MPLib 0.2.1 needs numpy<2, so "
                   "usually its own venv: python -m venv .venv-mplib && .venv-mplib/bin/pip "
                   "install mplib); default $FOLIFARM_MPLIB_PYTHON or this interpreter. "
                   "Where MPLib does not load there, it is skipped and the report says why")
    p.add_argument("--no-mplib", action="store_true", help="do not run the MPLib peer")
    p.set_defaults(func=_run_mbm)


def _run_plan_time(args: argparse.Namespace) -> int:
    from folifarm.bench.plan_time import (
        PlanTimeOptions,
        format_table,
        run_plan_time_bench,
        write_report,
    )
    from folifarm.coordinator.planners import PLANNER_NAMES, uses_roadmap

    planners = tuple(x for x in args.planners.split(",") if x)
    bad = [x for x in planners if x not in PLANNER_NAMES or not uses_roadmap(x)]
    if not planners or bad:
        raise FolifarmError(f"--planners: {', '.join(bad) or 'none given'} (RepMap planners: "
                            f"{', '.join(x for x in PLANNER_NAMES if uses_roadmap(x))})")
    report = run_plan_time_bench(PlanTimeOptions(problem=args.problem, planners=planners,
                                                 samples=args.samples, rounds=args.rounds,
                                                 seed=args.seed))
    print(format_table(report))
    if args.json:
        write_report(report, args.json)
    return 0


def _add_plan_time(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan-time", help="the RepMap task planners' plan() time with no "
                       "counts and after many counted samples")
    p.add_argument("--problem", default="crossing", help="shipped problem (default crossing)")
    p.add_argument("--planners", default="mtg-repmap,mdp-repmap",
                   help="comma-separated RepMap planners (default mtg-repmap,mdp-repmap)")
    p.add_argument("--samples", type=_positive_int, default=1_000_000,
                   help="synthetic samples counted (default 1000000)")
    p.add_argument("--rounds", type=_positive_int, default=5,
                   help="plan() calls after the first, for the median (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic samples")
    p.add_argument("--json", metavar="OUT", help="write the report as JSON here")
    p.set_defaults(func=_run_plan_time)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``bench`` and its benchmark sub-commands to the ``folifarm`` parser."""
    p = subparsers.add_parser("bench", help="benchmarks (motion planner, farm, the "
                              "paper's experiment)")
    sub = p.add_subparsers(dest="benchmark", metavar="BENCHMARK")
    sub.required = True
    _add_motion(sub)
    _add_farm(sub)
    _add_paper(sub)
    _add_mbm(sub)
    _add_plan_time(sub)
    from folifarm.bench.startup import add_startup
    add_startup(sub)
