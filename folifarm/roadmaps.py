"""A roadmap per robot: which robot ``--robot`` names, and building its roadmap.

Composition of the worker-side path dataset (:mod:`folifarm.workers.dataset`, its pool
processes load the description themselves) with the coordinator-side mixture fit and graph
(:mod:`folifarm.coordinator.roadmap`). ``folifarm roadmap build`` and ``folifarm solve
--build-roadmap`` both go through :func:`build_robot_roadmap`.

A robot's roadmap is kept where :func:`~folifarm.coordinator.roadmap.roadmap_path_for`
says (the shipped file for the ``panda`` preset, else the cache folder keyed by the
description's content digest). A build whose file already holds this robot's roadmap
with the same options is a cache hit and returns at once (``force`` rebuilds). The
dataset's chunks are kept in ``<out>.parts/`` until the roadmap is written, so an
interrupted build resumes.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from folifarm.coordinator.roadmap import (
    Roadmap,
    RoadmapError,
    RoadmapMetadata,
    RoadmapOptions,
    build_roadmap,
    roadmap_path_for,
)
from folifarm.coordinator.roadmap_gmm import GmmOptions
from folifarm.shared.errors import FolifarmError
from folifarm.shared.robot_description import RobotDescription


@dataclass(frozen=True)
class RoadmapBuildOptions:
    """What a roadmap is built with (the ``roadmap build`` flags; defaults: the authors'
    10000 paths and the shipped Panda roadmap's fit)."""

    n_paths: int = 10_000
    max_components: int = 400
    workers: int | None = None  # dataset processes (None: every core)
    seed: int = 0  # dataset and fit
    subsample: int = 40_000
    max_iter: int = 100
    min_transitions: int = 1
    min_paths_per_component: int = 10
    spacing: float = 0.1  # rad between stored waypoints

    def validate(self) -> None:
        if self.n_paths < 2:
            raise RoadmapError(f"--paths must be >= 2, got {self.n_paths}")
        if self.max_components < 1:
            raise RoadmapError(f"--max-components must be >= 1, got {self.max_components}")

    def matches(self, meta: RoadmapMetadata) -> bool:
        """Whether a roadmap with metadata ``meta`` was built with these options (the
        number of processes aside)."""
        g, d = meta.gmm, meta.dataset
        return (meta.n_paths == self.n_paths and meta.dataset_seed == self.seed
                and meta.fit_seed == self.seed and meta.min_transitions == self.min_transitions
                and g.get("requested_max_components") == self.max_components
                and g.get("subsample") == self.subsample and g.get("max_iter") == self.max_iter
                and g.get("min_paths_per_component") == self.min_paths_per_component
                and d.get("spacing") == self.spacing)


@dataclass(frozen=True)
class RoadmapOutcome:
    """What :func:`build_robot_roadmap` did: ``cached`` (the file already held it),
    ``seconds`` (this call's wall time)."""

    path: Path
    roadmap: Roadmap
    cached: bool
    file_bytes: int
    seconds: float


def robot_from_source(source: str) -> RobotDescription:
    """The robot ``--robot`` names: a preset (``panda``, ``ur5``), a robot description
    file (YAML/JSON, the full form of docs/problem-format.md, or ``{preset: …}``), or a
    problem file (or shipped problem name) whose ``robot:`` is used."""
    import yaml

    from folifarm.coordinator.construction.builder import resolve_problem_file, shipped_problems
    from folifarm.shared.robot_description import description_from_dict
    from folifarm.shared.robot_presets import PRESETS, preset

    if source in PRESETS:
        return preset(source, "--robot")
    path = Path(source).expanduser()
    if not path.is_file():
        if source in shipped_problems():
            path = resolve_problem_file(source)
        else:
            raise FolifarmError(f"--robot {source}: neither a preset ({', '.join(PRESETS)}) "
                                "nor a robot description or problem file")
    try:
        raw = yaml.safe_load(path.read_text())  # JSON is YAML
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise FolifarmError(f"--robot {source}: cannot read it ({first})") from None
    if isinstance(raw, dict) and ({"foliations", "scene"} & set(raw)):
        return description_from_dict(raw.get("robot", "panda"), path.parent)
    return description_from_dict(raw, path.parent)


def cached_roadmap(robot: RobotDescription, path: Path,
                   options: RoadmapBuildOptions | None = None) -> Roadmap | None:
    """The roadmap in ``path`` if it is ``robot``'s (and, given ``options``, built with
    them); ``None`` when there is none or it is another's."""
    from folifarm.coordinator.roadmap import is_shipped

    if not path.is_file():
        return None
    try:
        roadmap = Roadmap.load(path)
    except RoadmapError:
        return None
    meta = roadmap.metadata
    shipped = is_shipped(robot) and path == roadmap_path_for(robot)
    mine = meta.robot_digest == robot.digest or (shipped and meta.robot == robot.name)
    if not mine or (options is not None and not shipped and not options.matches(meta)):
        return None
    return roadmap


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def build_robot_roadmap(robot: RobotDescription, options: RoadmapBuildOptions | None = None,
                        *, out: Path | None = None, parts_dir: Path | None = None,
                        keep_parts: bool = False, force: bool = False,
                        use_cache: bool = True, progress: bool = True,
                        say: Callable[[str], None] | None = _say) -> RoadmapOutcome:
    """Build ``robot``'s roadmap into ``out`` (default: :func:`roadmap_path_for`) and
    return it. With ``use_cache`` and not ``force``, a file that already holds it (same
    robot digest and options; the shipped Panda roadmap for the ``panda`` preset) is
    returned as it is (``cached``; nothing is said). ``progress``: a progress bar on
    stderr; ``say``: where the build's notes go (``None``: nowhere)."""
    from tqdm import tqdm

    from folifarm.shared.robot import load_robot
    from folifarm.workers.dataset import DatasetOptions, generate_dataset

    t_call = time.perf_counter()
    options = options or RoadmapBuildOptions()
    options.validate()
    note = say or (lambda _text: None)
    out = Path(out) if out is not None else roadmap_path_for(robot)
    if use_cache and not force:
        hit = cached_roadmap(robot, out, options)
        if hit is not None:
            return RoadmapOutcome(out, hit, True, out.stat().st_size,
                                  time.perf_counter() - t_call)
    model = load_robot(robot)  # checks the description here, before any process starts
    parts = parts_dir if parts_dir is not None else out.with_name(out.name + ".parts")
    ds_opts = DatasetOptions(n_paths=options.n_paths, seed=options.seed,
                             workers=options.workers, spacing=options.spacing)
    ds_opts.validate()
    note(f"building the roadmap of robot {robot.name!r} ({model.dof} joints, digest "
         f"{robot.digest}): {options.n_paths} self-collision-free paths, then the DPGMM;"
         f" into {out}")
    with tqdm(total=options.n_paths, desc="paths", unit="path", disable=not progress,
              file=sys.stderr) as bar:
        dataset = generate_dataset(ds_opts, parts, progress=bar.update, robot=robot)
    note(f"dataset: {dataset.n_paths} paths, {dataset.n_waypoints} waypoints "
         f"({dataset.n_replanned} needed RRT-Connect) in {dataset.seconds:.1f} s; fitting "
         f"the DPGMM (<= {options.max_components} components, at least "
         f"{options.min_paths_per_component} paths each)...")
    fit_opts = RoadmapOptions(GmmOptions(max_components=options.max_components,
                                         subsample=options.subsample,
                                         max_iter=options.max_iter),
                              min_transitions=options.min_transitions, seed=options.seed,
                              min_paths_per_component=options.min_paths_per_component)
    built = build_roadmap(dataset.waypoints, dataset.offsets, robot=model.name,
                          joint_names=model.joint_names, lower=model.lower, upper=model.upper,
                          options=fit_opts, dataset_seed=dataset.seed,
                          dataset_seconds=dataset.seconds, dataset_options=asdict(ds_opts),
                          robot_digest=robot.digest)
    size = built.roadmap.save(out)
    if not keep_parts:
        shutil.rmtree(parts, ignore_errors=True)
    return RoadmapOutcome(out, built.roadmap, False, size, time.perf_counter() - t_call)


def ensure_roadmap(robot: RobotDescription, *, progress: bool = True,
                   say: Callable[[str], None] | None = _say) -> RoadmapOutcome:
    """``robot``'s roadmap, built first (default options) when it has none
    (``folifarm solve --build-roadmap``); any roadmap of the robot already there serves."""
    path = roadmap_path_for(robot)
    hit = cached_roadmap(robot, path)
    if hit is not None:
        return RoadmapOutcome(path, hit, True, path.stat().st_size, 0.0)
    return build_robot_roadmap(robot, out=path, use_cache=False, progress=progress, say=say)
