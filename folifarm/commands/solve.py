"""``folifarm solve PROBLEM``: plan a foliated problem end to end."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from folifarm.coordinator.construction import load_problem
from folifarm.coordinator.loop import LoopOptions, LoopProgress, solve_problem
from folifarm.coordinator.planners import DEFAULT_PLANNER, PLANNER_NAMES, make_task_planner
from folifarm.shared.errors import FolifarmError
from folifarm.timing import process_seconds


def _progress(p: LoopProgress) -> None:
    print(f"loop {p.loop:3d}: {p.n_tasks} tasks, {p.n_new} planned, {p.n_failed} failed, "
          f"task planner {p.task_planner_seconds * 1e3:.1f} ms, "
          f"motion {p.motion_seconds:.2f} s total", file=sys.stderr, flush=True)


def _solve(args: argparse.Namespace) -> int:
    if args.max_loops < 1:
        raise FolifarmError("--max-loops must be at least 1")
    if not args.time_limit > 0:
        raise FolifarmError("--time-limit must be positive")
    if args.solve_time_limit is not None and not args.solve_time_limit > 0:
        raise FolifarmError("--solve-time-limit must be positive")
    if args.workers is not None and args.workers < 1:
        raise FolifarmError("--workers must be at least 1")
    problem = load_problem(args.problem, seed=args.problem_seed, progress=not args.json)
    roadmap = None
    if args.roadmap is not None:
        from folifarm.coordinator.roadmap import Roadmap

        roadmap = Roadmap.load(args.roadmap)
    planner = make_task_planner(args.planner, problem, roadmap,
                                informed_init=not args.no_informed_init, seed=args.seed)
    options = LoopOptions(max_loops=args.max_loops, time_limit=args.time_limit, seed=args.seed,
                          wall_limit=args.solve_time_limit)
    from folifarm.coordinator.experience import experience_around

    speculative = getattr(args, "speculative", None)
    if args.local and speculative:
        raise FolifarmError("--speculative needs the worker farm (drop --local)")
    speculative = not args.local if speculative is None else speculative
    with experience_around(planner, args.experience, problem) as exp:
        if exp.loaded:
            print(f"experience: loaded the counts of earlier runs from {args.experience}",
                  file=sys.stderr)
        if args.local:
            from folifarm.local_backend import LocalBackend

            backend = LocalBackend()
            try:
                result = solve_problem(problem, planner, backend, options, _progress)
            finally:
                backend.close()
        else:
            try:
                from folifarm.farm import solve_embedded
            except ImportError:
                raise FolifarmError("the embedded worker farm is not available in this build; "
                                    "use --local") from None
            result = solve_embedded(problem, planner, options, getattr(args, "workers", None),
                                    _progress, speculative=speculative)
        result = replace(result, total_seconds=process_seconds())
    if exp.saved is not None:
        print(f"experience: counts saved to {exp.saved}", file=sys.stderr)
    if args.out is not None:
        # problem_seed: the construction seed, so that `folifarm validate`/`view` rebuild the
        # same grasps, placements and intersections
        Path(args.out).write_text(json.dumps({**result.to_json_dict(),
                                              "problem_seed": args.problem_seed}))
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
                   help="roadmap file for the RepMap planners (default: the shipped one)")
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
