"""``folifarm problems list|show``: the shipped problems and what a problem file builds."""

from __future__ import annotations

import argparse
import json
import time

from folifarm.coordinator.construction import load_problem, shipped_problems
from folifarm.coordinator.construction.builder import (
    problem_cache_path,
    resolve_problem_file,
)
from folifarm.coordinator.construction.spec import load_spec
from folifarm.coordinator.construction.summary import problem_summary


def _list(args: argparse.Namespace) -> int:
    for name in shipped_problems():
        print(name)
    return 0


def _show(args: argparse.Namespace) -> int:
    path = resolve_problem_file(args.problem)
    spec = load_spec(path)
    cached = (not args.no_cache) and problem_cache_path(spec, args.seed).is_file()
    t0 = time.perf_counter()
    problem = load_problem(args.problem, args.seed, use_cache=not args.no_cache,
                           workers=args.workers, progress=not args.json)
    summary = problem_summary(problem, time.perf_counter() - t0, cached)
    if args.plot is not None:
        from folifarm.plots import plot_problem

        plot_problem(problem, args.plot)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{summary['name']}: {spec.description}")
    print(f"  file: {path}")
    print(f"  robot: {summary['robot']} ({summary['dof']} DoF, tool frame "
          f"{summary['tool_frame']})")
    obj = summary["object"]
    if obj["kind"] == "box":
        size = f"box {' x '.join(f'{v:g}' for v in obj['box'])} m"
    elif obj["kind"] == "mesh":
        size = (f"mesh of {obj['vertices']} vertices, {obj['faces']} faces; convex hull of "
                f"{obj['hull_vertices']} vertices, height {obj['height']:g} m, footprint "
                f"radius {obj['footprint_radius']:g} m")
    else:
        size = f"cylinder radius {obj['radius']:g} m, height {obj['height']:g} m"
    print(f"  object: {obj['name']} ({size})")
    print("  foliations:")
    for f in summary["foliations"]:
        print(f"    {f['name']:<24} {f['kind']:<10} {f['n_manifolds']:>4} manifolds "
              f"(of {f['n_coparams_generated']} generated)")
    print(f"  intersections: {summary['n_intersections']}")
    for pair, n in summary["intersections_by_pair"].items():
        print(f"    {pair:<40} {n:>5}")
    for key_ in ("start", "goal"):
        ep = summary[key_]
        print(f"  {key_}: {ep['manifold']['name']}  q = {ep['q']}")
    how = "cached" if cached else "built"
    print(f"  {how} in {summary['build_seconds']:.2f} s "
          f"(construction {summary['construction_seconds']:.2f} s)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("problems", help="list the shipped problems or show what one builds",
                       description="Shipped foliated problems (simple, simple-box, "
                       "simple-mesh, simple-obstacles, sequential, crossing; sequential-small, "
                       "crossing-small as smoke "
                       "tests) and user problem files (YAML/JSON; see "
                       "docs/problem-format.md).")
    s = p.add_subparsers(dest="problems_command", metavar="ACTION")
    s.required = True
    lp = s.add_parser("list", help="one line per shipped problem name")
    lp.set_defaults(func=_list)
    sp = s.add_parser("show", help="build (or load from cache) a problem and summarise it",
                      description="Build the problem's grasps, placements and intersections "
                      "(cached on disk; FOLIFARM_CACHE_DIR overrides the cache folder) and "
                      "print a summary.")
    sp.add_argument("problem", metavar="NAME_OR_PATH",
                    help="a shipped problem name or a problem file (.yaml/.json)")
    sp.add_argument("--json", action="store_true", help="print one JSON object")
    sp.add_argument("--seed", type=int, default=0, help="construction seed (default 0)")
    sp.add_argument("--workers", type=int, default=None,
                    help="processes for the intersection search (default: all cores)")
    sp.add_argument("--no-cache", action="store_true", help="rebuild, ignore the cache")
    sp.add_argument("--plot", metavar="FILE.png", default=None,
                    help="also draw the scene, placements and grasp approaches (top view)")
    sp.set_defaults(func=_show)
