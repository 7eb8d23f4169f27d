"""``folifarm solve PROBLEM``: plan a foliated problem end to end.

Argument parsing and printing only: the solve is :class:`folifarm.api.Solver`'s, and every
default not a flag's own is :class:`~folifarm.coordinator.solving.SolveOptions`'.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from folifarm.shared.errors import FolifarmError, OptionError

PLANNER_NAMES = ("mtg", "mdp", "mtg-repmap", "mdp-repmap", "mtg-repmap-uniform",
                 "mdp-repmap-uniform")
"""The task planners' names (:data:`folifarm.coordinator.planners.PLANNER_NAMES`, checked
equal by a test; a copy so that ``--help`` imports no planner)."""
DEFAULT_PLANNER = "mtg-repmap"

#: the flag of each :class:`SolveOptions` field, for error messages
FLAGS = {"seed": "--seed", "time_limit": "--time-limit", "wall_limit": "--solve-time-limit",
         "max_loops": "--max-loops", "workers": "--workers", "rho": "--rho",
         "speculative": "--speculative", "informed_init": "--no-informed-init"}


def _progress(p) -> None:  # a LoopProgress
    print(f"loop {p.loop:3d}: {p.n_tasks} tasks, {p.n_new} planned, {p.n_failed} failed, "
          f"task planner {p.task_planner_seconds * 1e3:.1f} ms, "
          f"motion {p.motion_seconds:.2f} s total", file=sys.stderr, flush=True)


def options_from_args(args: argparse.Namespace):  # -> SolveOptions
    """The :class:`SolveOptions` of the flags; a bad value is a :class:`FolifarmError`
    naming the flag."""
    from folifarm.coordinator.solving import SolveOptions

    kw = {"seed": args.seed, "time_limit": args.time_limit, "wall_limit": args.solve_time_limit,
          "max_loops": args.max_loops, "informed_init": not args.no_informed_init}
    if args.speculative is not None:
        kw["speculative"] = args.speculative
    try:
        options = SolveOptions(**kw)
    except OptionError as exc:
        raise FolifarmError(f"{FLAGS.get(exc.field, exc.field)} {exc.message}") from None
    if args.local:  # in this process: no idle workers, so the paper's loop
        options = replace(options, speculative=False)
    return options


def _experience_note(what: str, path: Path) -> None:
    print(f"experience: loaded the counts of earlier runs from {path}" if what == "loaded"
          else f"experience: counts saved to {path}", file=sys.stderr)


def _solve(args: argparse.Namespace) -> int:
    if args.local and args.speculative:
        raise FolifarmError("--speculative needs the worker farm (drop --local)")
    if args.workers is not None and args.workers < 1:
        raise FolifarmError("--workers must be at least 1")
    if args.problem_seed < 0:
        raise FolifarmError("--problem-seed must be a non-negative integer")
    if args.build_roadmap and args.roadmap is not None:
        raise FolifarmError("--build-roadmap builds the problem's robot's own roadmap; "
                            "--roadmap names another file: give one of them")
    options = options_from_args(args)
    from folifarm.api import Solver, load_problem
    from folifarm.coordinator.planners import uses_roadmap
    from folifarm.timing import process_seconds

    problem = None
    if args.build_roadmap and uses_roadmap(args.planner):
        # before the farm starts: the build uses every core
        from folifarm.roadmaps import ensure_roadmap

        problem = load_problem(args.problem, seed=args.problem_seed, progress=not args.json)
        ensure_roadmap(problem.robot, progress=not args.json)
    # the farm first: its workers import and warm up while the problem and planner load
    with Solver(backend="local" if args.local else "farm", options=options,
                workers=args.workers, roadmap=args.roadmap) as solver:
        if problem is None:
            problem = solver.problem(args.problem, seed=args.problem_seed,
                                     progress=not args.json)
        result = solver.solve(problem, args.planner, experience=args.experience,
                              progress=_progress, on_experience=_experience_note)
    # after the farm has stopped: the process's wall time up to the summary
    result = replace(result, total_seconds=process_seconds())
    if args.out is not None:
        # problem_seed: the construction seed, and problem_source: the problem itself, so
        # that `folifarm validate`/`view` rebuild the same grasps, placements and
        # intersections of the same problem (a problem file of one's own included)
        from folifarm.plan_problem import source_record

        Path(args.out).write_text(json.dumps({
            **result.to_json_dict(), "problem_seed": args.problem_seed,
            "problem_source": result.problem_source or source_record(args.problem)}))
    if args.plot is not None:
        from folifarm.plots import plot_plan, plot_unsolved

        if result.success:
            plot_plan(problem, result.to_json_dict(), args.plot)
        else:
            plot_unsolved(problem, result.summary(), args.plot)
            print(f"folifarm: not solved, so {args.plot} shows the scene, the placements and "
                  "the start and goal tool positions (no plan to draw)", file=sys.stderr)
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
    else:
        verdict = "solved" if result.success else f"not solved ({result.status.value})"
        print(f"{problem.name} with {args.planner}: {verdict} after {result.loops} loops in "
              f"{result.wall_seconds:.2f} s of planning (task planner "
              f"{result.task_planner_seconds:.2f} s, motion {result.motion_planner_seconds:.2f} "
              f"s; {summary['total_seconds']:.2f} s with start-up and loading), path length "
              f"{result.path_length:.2f} rad, {len(result.steps)} steps"
              + (f"; {result.message}" if result.message else "")
              + (f"; plan written to {args.out}" if args.out else ""))
    return 0 if result.success else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "solve", help="plan a problem end to end (task planner + motion planner)",
        description="Plan a foliated problem: the task planner proposes task sequences, the "
        "motion planner plans each task (2 s each by default) and reports tagged samples, "
        "which update the task planner (SPEC §6). Exit code 0 when solved, 1 when not, 2 on "
        "bad input.")
    p.add_argument("problem", metavar="PROBLEM", help="a shipped problem name or a problem file")
    p.add_argument("--planner", choices=PLANNER_NAMES, default=DEFAULT_PLANNER,
                   help=f"task planner (default {DEFAULT_PLANNER})")
    p.add_argument("--local", action="store_true",
                   help="plan in this process instead of on an embedded worker farm")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the embedded farm (default: one per core)")
    p.add_argument("--speculative", action=argparse.BooleanOptionalAction, default=None,
                   help="beyond the paper: idle workers also plan the tasks of the next-best "
                   "task sequences (by the task planner's own costs); the first sequence "
                   "fully planned wins, the others are cancelled. On by default on the "
                   "worker farm (off with --local, which has no idle workers); "
                   "--no-speculative: the paper's loop, one sequence at a time")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the planners (default 0): the task planner's tie-breaks and "
                   "the motion planners' random draws (each job's seed derives from it). A "
                   "run whose motion tasks all succeed on the first straight-line try makes "
                   "no random draw, so several seeds may give byte-identical plans")
    p.add_argument("--problem-seed", type=int, default=0,
                   help="seed of the problem construction (default 0)")
    p.add_argument("--max-loops", type=int, default=100, help="task-planner rounds (default 100)")
    p.add_argument("--time-limit", "--task-time-limit", dest="time_limit", type=float,
                   default=2.0, metavar="SECONDS",
                   help="motion-planning budget of EACH motion task, i.e. one path within one "
                   "manifold (default 2.0); not a limit on the whole solve (see "
                   "--solve-time-limit)")
    p.add_argument("--solve-time-limit", type=float, default=None, metavar="SECONDS",
                   help="wall-clock limit of the whole planning loop (default: none); checked "
                   "before each round, a round that has begun is finished; ends with status "
                   "time_limit")
    p.add_argument("--roadmap", type=Path, default=None,
                   help="roadmap file for the RepMap planners (default: the problem's robot's:"
                   " the shipped one for the Panda, else the one `folifarm roadmap build "
                   "--robot` wrote to the cache folder)")
    p.add_argument("--build-roadmap", action="store_true",
                   help="build the problem's robot's roadmap first if it has none (RepMap "
                   "planners; the default 10000 paths, minutes on a few cores), as "
                   "`folifarm roadmap build --robot` does")
    p.add_argument("--no-informed-init", action="store_true",
                   help="start the RepMap counts at zero instead of seeding them from the scene")
    p.add_argument("--experience", metavar="DIR", type=Path, default=None,
                   help="keep the RepMap counts between runs: load what earlier runs of this "
                   "problem learned from DIR before planning and add this run's counts after "
                   "it (RepMap planners only; a file of another problem or roadmap is refused)")
    p.add_argument("--out", metavar="PLAN.json", default=None,
                   help="write the plan (docs/plan-format.md) here")
    p.add_argument("--json", action="store_true",
                   help="print the result summary (with status and message) as JSON on the "
                   "last line of stdout; an error is a JSON object there too")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw the plan's tool and object paths over the scene (when not "
                   "solved: the scene, placements and start/goal tool positions)")
    p.set_defaults(func=_solve)
