"""``folifarm roadmap build|info``: build the robot's repetition roadmap or describe one.

``build`` composes the worker-side path dataset (:mod:`folifarm.workers.dataset`) with the
coordinator-side mixture fit and graph (:mod:`folifarm.coordinator.roadmap`); the dataset's
chunks are kept in ``<out>.parts/`` until the roadmap is written, so an interrupted build
resumes. ``info`` prints a roadmap file's summary (default: the shipped Panda roadmap).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from folifarm.coordinator.roadmap import (
    Roadmap,
    RoadmapError,
    RoadmapOptions,
    build_roadmap,
    default_roadmap_path,
)
from folifarm.coordinator.roadmap_gmm import GmmOptions
from folifarm.shared.robot import load_panda
from folifarm.workers.dataset import DatasetOptions, generate_dataset


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("roadmap", help="build or describe the repetition roadmap")
    sub = p.add_subparsers(dest="roadmap_command", metavar="ACTION")
    sub.required = True

    b = sub.add_parser("build", help="generate the path dataset, fit the DPGMM, save")
    b.add_argument("--paths", type=int, default=10_000,
                   help="dataset paths (default 10000, as the authors)")
    b.add_argument("--max-components", type=int, default=400,
                   help="upper bound of the Dirichlet-process mixture (default 400)")
    b.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    b.add_argument("--seed", type=int, default=0, help="dataset and fit seed (default 0)")
    b.add_argument("--out", type=Path, default=None,
                   help="roadmap file (default: the shipped roadmap, rebuilt in place)")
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
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=_build)

    i = sub.add_parser("info", help="summary of a roadmap file")
    i.add_argument("path", nargs="?", type=Path, default=None,
                   help="roadmap file (default: the shipped roadmap)")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.set_defaults(func=_info)


def _build(args: argparse.Namespace) -> int:
    if args.paths < 2:
        raise RoadmapError(f"--paths must be >= 2, got {args.paths}")
    if args.max_components < 1:
        raise RoadmapError(f"--max-components must be >= 1, got {args.max_components}")
    out: Path = args.out if args.out is not None else default_roadmap_path()
    parts = args.parts_dir if args.parts_dir is not None else out.with_name(out.name + ".parts")
    robot = load_panda()
    ds_opts = DatasetOptions(n_paths=args.paths, seed=args.seed, workers=args.workers,
                             spacing=args.spacing)
    ds_opts.validate()
    with tqdm(total=args.paths, desc="paths", unit="path", disable=args.quiet,
              file=sys.stderr) as bar:
        dataset = generate_dataset(ds_opts, parts, progress=bar.update)
    if not args.quiet:
        print(f"dataset: {dataset.n_paths} paths, {dataset.n_waypoints} waypoints "
              f"({dataset.n_replanned} needed RRT-Connect) in {dataset.seconds:.1f} s; "
              f"fitting the DPGMM (<= {args.max_components} components, at least "
              f"{args.min_paths_per_component} paths each)...", file=sys.stderr)
    t0 = time.perf_counter()
    opts = RoadmapOptions(GmmOptions(max_components=args.max_components,
                                     subsample=args.subsample, max_iter=args.max_iter),
                          min_transitions=args.min_transitions, seed=args.seed,
                          min_paths_per_component=args.min_paths_per_component)
    built = build_roadmap(dataset.waypoints, dataset.offsets, robot=robot.name,
                          joint_names=robot.joint_names, lower=robot.lower, upper=robot.upper,
                          options=opts, dataset_seed=dataset.seed,
                          dataset_seconds=dataset.seconds, dataset_options=asdict(ds_opts))
    size = built.roadmap.save(out)
    if not args.keep_parts:
        shutil.rmtree(parts, ignore_errors=True)
    info = built.roadmap.info(size)
    split = ", ".join(f"{k} {v:.1f} s" for k, v in info["build_time_split"].items())
    print(f"wrote {out} ({size / 1e6:.2f} MB): {info['n_components']} components, "
          f"{info['n_edges']} edges, largest connected {info['largest_connected_fraction']:.3f};"
          f" {split}; peak memory {info['peak_memory_mb']:.0f} MB"
          f" (workers {info['peak_worker_memory_mb']:.0f} MB); fit + edges + save"
          f" {time.perf_counter() - t0:.1f} s")
    return 0


def _info(args: argparse.Namespace) -> int:
    path: Path = args.path if args.path is not None else default_roadmap_path()
    roadmap = Roadmap.load(path)
    info = roadmap.info(path.stat().st_size)
    info["path"] = str(path)
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
        return 0
    split = ", ".join(f"{k} {v:.1f} s" for k, v in info["build_time_split"].items())
    print(f"{path}\n  robot {info['robot']} ({info['dof']} dof), {info['n_components']} "
          f"components, {info['n_edges']} edges (min_transitions {info['min_transitions']})\n"
          f"  largest connected fraction {info['largest_connected_fraction']:.3f}, mean degree"
          f" {info['mean_degree']:.1f}\n  dataset {info['n_paths']} paths, "
          f"{info['n_waypoints']} waypoints (fit on {info['n_fit_points']}, "
          f"converged {info['converged']} after {info['n_iter']} iterations)\n"
          f"  build {split}\n  file {info['file_bytes'] / 1e6:.2f} MB, format "
          f"{info['format_version']}, sklearn {info['versions'].get('sklearn', '?')}")
    return 0
