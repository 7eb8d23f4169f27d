"""``folifarm roadmap build|info``: build a robot's repetition roadmap or describe one.

Argument parsing and printing only: the build is :mod:`folifarm.roadmaps`' (the dataset's
chunks are kept in ``<out>.parts/`` until the roadmap is written, so an interrupted build
resumes; ``--robot``: written to the cache folder keyed by the robot's content digest, and
a second build is a cache hit). ``info`` prints a roadmap file's summary (default: the
shipped Panda roadmap).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from folifarm.coordinator.roadmap import Roadmap, default_roadmap_path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("roadmap", help="build or describe a robot's repetition roadmap")
    sub = p.add_subparsers(dest="roadmap_command", metavar="ACTION")
    sub.required = True

    b = sub.add_parser("build", help="generate the path dataset, fit the DPGMM, save")
    b.add_argument("--robot", metavar="PRESET|FILE", default=None,
                   help="the robot: a preset (panda, ur5), a robot description file or a "
                   "problem file (its robot); written to <cache>/roadmaps/<name>-<digest>.npz "
                   "(the panda preset: the shipped roadmap), and a second build with the same "
                   "options is a cache hit. Default: the Panda, rebuilt in place")
    b.add_argument("--force", action="store_true",
                   help="rebuild even when the roadmap is already there (with --robot)")
    b.add_argument("--paths", type=int, default=10_000,
                   help="dataset paths (default 10000, as the authors)")
    b.add_argument("--max-components", type=int, default=400,
                   help="upper bound of the Dirichlet-process mixture (default 400)")
    b.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    b.add_argument("--seed", type=int, default=0, help="dataset and fit seed (default 0)")
    b.add_argument("--out", type=Path, default=None,
                   help="roadmap file (default: the robot's, see --robot)")
    b.add_argument("--subsample", type=int, default=40_000,
                   help="waypoints the mixture is fitted on (default 40000)")
    b.add_argument("--max-iter", type=int, default=100, help="variational EM iterations")
    b.add_argument("--min-transitions", type=int, default=1,
                   help="paths needed to keep an edge (default 1)")
    b.add_argument("--min-paths-per-component", type=int, default=10,
                   help="cap the mixture at paths/this components (default 10; 0: no cap)")
    b.add_argument("--spacing", type=float, default=0.1,
                   help="largest gap between stored waypoints, rad (default 0.1)")
    b.add_argument("--parts-dir", type=Path, default=None,
                   help="where dataset chunks are kept (default: <out>.parts)")
    b.add_argument("--keep-parts", action="store_true", help="keep the dataset chunks")
    b.add_argument("--quiet", action="store_true", help="no progress bar or notes")
    b.set_defaults(func=_build)

    i = sub.add_parser("info", help="summary of a roadmap file")
    i.add_argument("path", nargs="?", type=Path, default=None,
                   help="roadmap file (default: the shipped roadmap)")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.set_defaults(func=_info)


def _build(args: argparse.Namespace) -> int:
    from folifarm.roadmaps import RoadmapBuildOptions, build_robot_roadmap, robot_from_source
    from folifarm.shared.robot_presets import panda

    options = RoadmapBuildOptions(
        n_paths=args.paths, max_components=args.max_components, workers=args.workers,
        seed=args.seed, subsample=args.subsample, max_iter=args.max_iter,
        min_transitions=args.min_transitions,
        min_paths_per_component=args.min_paths_per_component, spacing=args.spacing)
    options.validate()
    robot = panda() if args.robot is None else robot_from_source(args.robot)
    done = build_robot_roadmap(robot, options, out=args.out, parts_dir=args.parts_dir,
                               keep_parts=args.keep_parts, force=args.force,
                               use_cache=args.robot is not None, progress=not args.quiet,
                               say=None if args.quiet else _say)
    if done.cached:
        m = done.roadmap.metadata
        print(f"cache hit: {done.path} already holds the roadmap of robot {m.robot!r} "
              f"(digest {robot.digest}, {m.n_paths} paths, {done.roadmap.n_components} "
              f"components); --force rebuilds it")
        return 0
    info = done.roadmap.info(done.file_bytes)
    split = ", ".join(f"{k} {v:.1f} s" for k, v in info["build_time_split"].items())
    print(f"wrote {done.path} ({done.file_bytes / 1e6:.2f} MB): {info['n_components']} "
          f"components, {info['n_edges']} edges, largest connected "
          f"{info['largest_connected_fraction']:.3f}; {split}; peak memory "
          f"{info['peak_memory_mb']:.0f} MB (workers {info['peak_worker_memory_mb']:.0f} MB);"
          f" this call {done.seconds:.1f} s")
    return 0


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _info(args: argparse.Namespace) -> int:
    path: Path = args.path if args.path is not None else default_roadmap_path()
    roadmap = Roadmap.load(path)
    info = roadmap.info(path.stat().st_size)
    info["path"] = str(path)
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
        return 0
    split = ", ".join(f"{k} {v:.1f} s" for k, v in info["build_time_split"].items())
    digest = f", digest {info['robot_digest']}" if info["robot_digest"] else ""
    print(f"{path}\n  robot {info['robot']} ({info['dof']} dof{digest}), "
          f"{info['n_components']} components, {info['n_edges']} edges (min_transitions "
          f"{info['min_transitions']})\n"
          f"  largest connected fraction {info['largest_connected_fraction']:.3f}, mean degree"
          f" {info['mean_degree']:.1f}\n  dataset {info['n_paths']} paths, "
          f"{info['n_waypoints']} waypoints (fit on {info['n_fit_points']}, "
          f"converged {info['converged']} after {info['n_iter']} iterations)\n"
          f"  build {split}\n  file {info['file_bytes'] / 1e6:.2f} MB, format "
          f"{info['format_version']}, sklearn {info['versions'].get('sklearn', '?')}")
    return 0
