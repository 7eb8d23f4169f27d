"""The repetition roadmap of one robot: Gaussian components + graph, built from a path
dataset, saved as one versioned file (SPEC §3.1–3.3, §3.6; paper Sec. IV-B).

File format (``FORMAT_VERSION``): a compressed ``.npz`` holding the arrays of
:class:`~folifarm.coordinator.roadmap_gmm.GaussianComponents`, the graph's ``edges`` and
``edge_counts``, every dataset waypoint's component (``labels`` with ``path_offsets``, so the
graph can be rebuilt for another ``min_transitions`` without refitting) and ``metadata_json``:
UTF-8 JSON of :class:`RoadmapMetadata` (robot, its description's content digest, joint names
and limits, dataset size, seeds, library versions, build time split). It loads with
``allow_pickle=False`` and never refits.

Each robot has its own roadmap (:func:`roadmap_for`): the ``panda`` preset's ships with the
package (whatever its locked finger opening: the fingers are not planned joints); any other
robot's is built by ``folifarm roadmap build --robot …`` into the cache folder, keyed by the
description's content digest (:func:`roadmap_cache_path`).
"""

from __future__ import annotations

import io
import json
import os
import time
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.roadmap_gmm import (
    GaussianComponents,
    GmmFit,
    GmmOptions,
    fit_components,
)
from folifarm.coordinator.roadmap_graph import ComponentGraph, build_graph
from folifarm.shared.errors import FolifarmError
from folifarm.shared.robot_description import RobotDescription

FORMAT_VERSION = 1
DEFAULT_FILE = "panda_roadmap.npz"
SHIPPED_PRESET = "panda"  # the preset whose roadmap ships (DEFAULT_FILE)
_ARRAYS = ("means", "covariances", "precision_cholesky", "weights", "log_det", "log_prior")


class RoadmapError(FolifarmError):
    """A roadmap file is missing, malformed, of another format version or another robot."""


class MissingRoadmapError(RoadmapError):
    """No roadmap has been built for a robot: the one-line message says how to build it."""

    def __init__(self, robot: RobotDescription, path: Path) -> None:
        self.robot, self.path = robot, path
        file = "" if robot.preset else ", FILE: its description or a problem file of it"
        super().__init__(
            f"no roadmap for robot {robot.name!r} (digest {robot.digest}): build it with "
            f"`{build_command(robot)}` ({build_estimate(robot)}{file}), or solve with "
            f"--build-roadmap to build it first")


@dataclass(frozen=True)
class RoadmapOptions:
    """Options of the roadmap construction from a dataset. ``seed`` drives the subsample
    and the mixture's initialisation; ``min_transitions``: paths needed for an edge.

    ``min_paths_per_component`` caps the mixture's size at ``n_paths // min_paths_per_component``
    components (0: no cap). Dataset paths are mostly straight joint-space segments; with
    about one component per path the mixture fits each path with its own needle-thin
    Gaussian, waypoints never change component along a path and the graph falls apart
    (300 paths, 400 components: 278 components, 7 edges).
    """

    gmm: GmmOptions = GmmOptions()
    min_transitions: int = 1
    seed: int = 0
    min_paths_per_component: int = 10


@dataclass(frozen=True)
class RoadmapMetadata:
    """Everything about a roadmap that is not an array. Times in s, limits in rad."""

    robot: str
    joint_names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    n_paths: int
    n_waypoints: int
    dataset_seed: int
    fit_seed: int
    min_transitions: int
    max_components: int
    n_fit_points: int
    converged: bool
    n_iter: int
    build_seconds: dict[str, float]  # paths, fit, predict, edges, total
    dataset: dict[str, Any] = field(default_factory=dict)  # dataset options, as given
    gmm: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)  # sklearn, numpy, folifarm
    peak_memory_mb: float = 0.0  # this process (dataset assembly, fit, edges)
    peak_worker_memory_mb: float = 0.0  # largest finished child process (dataset workers)
    created: str = ""
    robot_digest: str = ""  # content digest of the robot description ("": not recorded)
    format_version: int = FORMAT_VERSION

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @staticmethod
    def from_json(text: str) -> RoadmapMetadata:
        d = json.loads(text)
        for k in ("joint_names", "lower", "upper"):
            d[k] = tuple(d[k])
        return RoadmapMetadata(**d)


@dataclass(frozen=True)
class Roadmap:
    """A robot's repetition roadmap: ``components`` (nodes) and ``graph`` (edges)."""

    components: GaussianComponents
    graph: ComponentGraph
    labels: NDArray[np.int64] = field(repr=False)  # component of every dataset waypoint
    path_offsets: NDArray[np.int64] = field(repr=False)  # [n_paths + 1]
    metadata: RoadmapMetadata

    @property
    def n_components(self) -> int:
        return self.components.n_components

    @property
    def dof(self) -> int:
        return self.components.dof

    def lookup(self, Q: NDArray[np.float64]) -> NDArray[np.int64]:
        """Component of each configuration of ``Q`` [n, dof] (weighted max posterior)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if Q.shape[1] != self.dof:
            raise RoadmapError(f"configurations have {Q.shape[1]} joints, roadmap {self.dof}")
        return self.components.lookup(Q)

    def with_min_transitions(self, min_transitions: int) -> Roadmap:
        """The same roadmap with the graph rebuilt for another edge threshold."""
        graph = build_graph(self.labels, self.path_offsets, self.n_components, min_transitions)
        meta = RoadmapMetadata(**{**asdict(self.metadata), "min_transitions": min_transitions})
        return Roadmap(self.components, graph, self.labels, self.path_offsets, meta)

    # -- file -----------------------------------------------------------------------------
    def save(self, path: Path | str) -> int:
        """Write the roadmap file (atomically); returns its size in bytes."""
        path = Path(path)
        arrays = {k: getattr(self.components, k) for k in _ARRAYS}
        label_type = np.int16 if self.n_components < 2**15 else np.int32
        buf = io.BytesIO()
        np.savez_compressed(
            buf, **arrays, edges=self.graph.edges, edge_counts=self.graph.counts,
            labels=self.labels.astype(label_type), path_offsets=self.path_offsets,
            metadata_json=np.frombuffer(self.metadata.to_json().encode(), dtype=np.uint8))
        tmp = path.with_name(path.name + ".tmp")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_bytes(buf.getvalue())
            tmp.replace(path)
            return path.stat().st_size
        except OSError as exc:
            raise RoadmapError(f"cannot write {path}: {exc.strerror or exc}") from exc

    @staticmethod
    def load(path: Path | str) -> Roadmap:
        """Read a roadmap file written by :meth:`save` (no refitting)."""
        path = Path(path)
        if not path.is_file():
            raise RoadmapError(f"roadmap file not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = RoadmapMetadata.from_json(bytes(z["metadata_json"]).decode())
                if meta.format_version != FORMAT_VERSION:
                    raise RoadmapError(f"{path}: format version {meta.format_version}, "
                                       f"this folifarm reads {FORMAT_VERSION}")
                comps = GaussianComponents(**{k: np.array(z[k], dtype=float) for k in _ARRAYS})
                graph = ComponentGraph(comps.n_components, np.array(z["edges"], np.int32),
                                       np.array(z["edge_counts"], np.int32))
                labels = np.array(z["labels"], dtype=np.int64)
                offsets = np.array(z["path_offsets"], dtype=np.int64)
        except RoadmapError:
            raise
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise RoadmapError(f"{path}: not a roadmap file ({type(exc).__name__}: {exc})"
                               ) from exc
        return Roadmap(comps, graph, labels, offsets, meta)

    def info(self, file_bytes: int = 0) -> dict[str, Any]:
        """Summary for ``folifarm roadmap info`` (JSON-serialisable)."""
        m = self.metadata
        return {
            "robot": m.robot, "robot_digest": m.robot_digest, "dof": self.dof,
            "n_components": self.n_components,
            "n_edges": self.graph.n_edges, "n_paths": m.n_paths, "n_waypoints": m.n_waypoints,
            "largest_connected_fraction": self.graph.largest_connected_fraction(),
            "mean_degree": float(self.graph.degree().mean()) if self.n_components else 0.0,
            "min_transitions": m.min_transitions, "max_components": m.max_components,
            "n_fit_points": m.n_fit_points, "converged": m.converged, "n_iter": m.n_iter,
            "build_seconds": m.build_seconds.get("total", 0.0),
            "build_time_split": m.build_seconds, "peak_memory_mb": m.peak_memory_mb,
            "peak_worker_memory_mb": m.peak_worker_memory_mb,
            "dataset_seed": m.dataset_seed, "fit_seed": m.fit_seed, "versions": m.versions,
            "created": m.created, "format_version": m.format_version,
            "file_bytes": int(file_bytes),
        }


@dataclass(frozen=True)
class RoadmapBuild:
    """Result of :func:`build_roadmap`."""

    roadmap: Roadmap
    fit: GmmFit


def default_roadmap_path() -> Path:
    """Where the shipped Panda roadmap lives (package data of ``folifarm.coordinator``)."""
    return Path(str(resources.files("folifarm.coordinator") / "data" / DEFAULT_FILE))


def load_default_roadmap() -> Roadmap:
    """The shipped Panda roadmap."""
    return Roadmap.load(default_roadmap_path())


def roadmap_cache_path(robot: RobotDescription) -> Path:
    """Where a built roadmap of ``robot`` is kept: ``<cache>/roadmaps/<name>-<digest>.npz``
    (cache: :func:`folifarm.shared.sphere_model.cache_folder`)."""
    from folifarm.shared.sphere_model import cache_folder

    digest = robot.digest or robot.with_digest().digest
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in robot.name)[:64] or "robot"
    return cache_folder() / "roadmaps" / f"{safe}-{digest}.npz"


def is_shipped(robot: RobotDescription) -> bool:
    """Whether ``robot``'s roadmap is the shipped one (the ``panda`` preset, any opening)."""
    return robot.preset == SHIPPED_PRESET


def roadmap_path_for(robot: RobotDescription) -> Path:
    """The roadmap file of ``robot``: the shipped one for the ``panda`` preset, else
    :func:`roadmap_cache_path` (which may not exist yet)."""
    return default_roadmap_path() if is_shipped(robot) else roadmap_cache_path(robot)


def roadmap_for(robot: RobotDescription) -> Roadmap:
    """The roadmap of ``robot`` (:func:`roadmap_path_for`). Raises
    :class:`MissingRoadmapError` (one line: the command that builds it and about how long
    it takes) when none has been built, :class:`RoadmapError` when the file is of another
    robot."""
    path = roadmap_path_for(robot)
    if not path.is_file():
        raise MissingRoadmapError(robot, path)
    roadmap = Roadmap.load(path)
    got = roadmap.metadata.robot_digest
    if not is_shipped(robot) and got != robot.digest:
        raise RoadmapError(f"{path}: built for robot digest {got or '(none)'}, not "
                           f"{robot.name!r}'s {robot.digest}; rebuild it with "
                           f"`{build_command(robot)} --force`")
    return roadmap


def build_command(robot: RobotDescription) -> str:
    """The command that builds ``robot``'s roadmap: a preset by name, another robot by its
    description or problem file (``FILE``: this module does not know which)."""
    return f"folifarm roadmap build --robot {robot.preset or 'FILE'}"


# From the UR5's build on 2 cores (BENCHMARKS.md, "Roadmap per robot"): the dataset takes
# about this much CPU per path (a core's seconds), the mixture fit (on a fixed subsample of
# 40000 waypoints) about this long whatever the dataset's size.
ESTIMATE_PATH_CORE_SECONDS = 0.12
ESTIMATE_FIT_SECONDS = 300.0


def build_estimate(robot: RobotDescription, n_paths: int = 10_000,
                   cores: int | None = None) -> str:
    """About how long building ``robot``'s roadmap takes here (``cores``: this machine's,
    idle), as words for a message; a rough figure from the UR5's measured build, not a
    promise (other work on the cores stretches it: 25 min on 2 cores at load 4-5)."""
    cores = max(1, cores or os.cpu_count() or 1)
    seconds = n_paths * ESTIMATE_PATH_CORE_SECONDS / cores + ESTIMATE_FIT_SECONDS
    return f"about {max(1, round(seconds / 60))} min on {cores} idle cores"


def build_roadmap(waypoints: NDArray[np.float64], offsets: NDArray[np.int64], *,
                  robot: str, joint_names: list[str], lower: NDArray[np.float64],
                  upper: NDArray[np.float64], options: RoadmapOptions = RoadmapOptions(),
                  dataset_seed: int = 0, dataset_seconds: float = 0.0,
                  dataset_options: dict[str, Any] | None = None,
                  robot_digest: str = "") -> RoadmapBuild:
    """Fit the components and build the graph from a path dataset.

    ``waypoints`` [n, dof] (rad) concatenates the paths; path ``k`` is
    ``waypoints[offsets[k]:offsets[k + 1]]``. Returns the roadmap with the mixture fit
    (whose scikit-learn estimator is not saved; for diagnostics and tests).
    """
    import sklearn

    from folifarm import __version__

    waypoints = np.asarray(waypoints, dtype=float)
    offsets = np.asarray(offsets, dtype=np.int64)
    if waypoints.ndim != 2 or waypoints.shape[1] != len(joint_names):
        raise RoadmapError(f"waypoints must be [n, {len(joint_names)}], got {waypoints.shape}")
    if offsets[0] != 0 or offsets[-1] != len(waypoints) or np.any(np.diff(offsets) < 1):
        raise RoadmapError("path offsets do not partition the waypoints")
    if options.min_transitions < 1:
        raise RoadmapError(f"min_transitions must be >= 1, got {options.min_transitions}")
    if options.gmm.max_components < 1 or options.gmm.subsample < 2:
        raise RoadmapError("max_components must be >= 1 and subsample >= 2")
    if options.min_paths_per_component < 0:
        raise RoadmapError("min_paths_per_component must be >= 0")
    gmm = options.gmm
    n_paths = int(len(offsets) - 1)
    if options.min_paths_per_component > 0:
        cap = max(1, n_paths // options.min_paths_per_component)
        gmm = replace(gmm, max_components=min(gmm.max_components, cap))
    rng = np.random.default_rng(options.seed)
    fit = fit_components(waypoints, gmm, rng)
    t0 = time.perf_counter()
    graph = build_graph(fit.labels, offsets, fit.components.n_components,
                        options.min_transitions)
    edge_seconds = time.perf_counter() - t0
    split = {"paths": float(dataset_seconds), "fit": fit.fit_seconds,
             "predict": fit.predict_seconds, "edges": edge_seconds}
    split["total"] = float(sum(split.values()))
    meta = RoadmapMetadata(
        robot=robot, joint_names=tuple(joint_names),
        lower=tuple(float(x) for x in lower), upper=tuple(float(x) for x in upper),
        n_paths=int(len(offsets) - 1), n_waypoints=int(len(waypoints)),
        dataset_seed=int(dataset_seed), fit_seed=int(options.seed),
        min_transitions=int(options.min_transitions),
        max_components=int(gmm.max_components), n_fit_points=fit.n_fit_points,
        converged=fit.converged, n_iter=fit.n_iter, build_seconds=split,
        dataset=dict(dataset_options or {}),
        gmm={**asdict(gmm), "requested_max_components": options.gmm.max_components,
             "min_paths_per_component": options.min_paths_per_component},
        versions={"sklearn": sklearn.__version__, "numpy": np.__version__,
                  "folifarm": __version__},
        peak_memory_mb=_peak_memory_mb(), peak_worker_memory_mb=_peak_memory_mb(children=True),
        created=time.strftime("%Y-%m-%dT%H:%M:%S%z"), robot_digest=str(robot_digest))
    return RoadmapBuild(Roadmap(fit.components, graph, fit.labels, offsets, meta), fit)


def _peak_memory_mb(children: bool = False) -> float:
    """Peak resident memory (MB) of this process or of its largest finished child process,
    0 where unknown."""
    try:
        import resource

        who = resource.RUSAGE_CHILDREN if children else resource.RUSAGE_SELF
        return float(resource.getrusage(who).ru_maxrss) / 1024.0
    except (ImportError, OSError):  # pragma: no cover - non-POSIX
        return 0.0
