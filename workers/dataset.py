"""Self-collision-free path dataset for the FoliatedRepMap (SPEC §3.1; paper Sec. IV-B, Fig. 4 (1)).

Each path joins two random self-collision-free configurations of the arm with no environment.
A path is first tried as the straight joint-space segment; if that collides it is planned with
OMPL's RRT-Connect in the unconstrained ``RealVectorStateSpace`` (validity: self-collision
only, motions checked every ``resolution`` rad) and then greedily shortcut. Every path is
finally densified so that consecutive waypoints are at most ``spacing`` rad apart (L2 in joint
space), which makes the waypoints cover the path for the Gaussian mixture fit.

The robot is any :class:`~folifarm.shared.robot_description.RobotDescription` (default: the
``panda`` preset); the pool processes get the description and load it themselves.

Generation is split into chunks of ``chunk_size`` paths, each computed in a worker process of a
``multiprocessing`` pool (all cores by default) and written to its own ``.npz`` file in a parts
folder, so an interrupted build resumes where it stopped. Path ``k``'s start and goal are drawn
from ``numpy.random.default_rng([seed, k])`` and are therefore reproducible whatever the number
of workers; the intermediate RRT-Connect states (rarely needed: most pairs are joined by a
straight segment) come from OMPL's process-wide generator, seeded once per worker.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.errors import FolifarmError
from folifarm.shared.robot import Robot, load_robot
from folifarm.shared.robot_description import RobotDescription
from folifarm.shared.robot_presets import panda as panda_description
from folifarm.shared.scene import scene_from_dict
from folifarm.workers.ompl_space import joint_space

EMPTY_SCENE = {"obstacles": [], "supports": [], "object": {"radius": 0.035, "height": 0.1}}
PART_FORMAT = 1


class DatasetError(FolifarmError):
    """Bad dataset options, or a parts folder that belongs to another build."""


@dataclass(frozen=True)
class DatasetOptions:
    """Options of the path dataset.

    ``resolution`` (rad): longest joint-space step between two collision checks of a motion.
    ``spacing`` (rad): longest gap between consecutive stored waypoints. ``plan_time`` (s):
    RRT-Connect budget per path; ``attempts``: new start/goal pairs tried when planning fails.
    ``workers``: processes (``None``: every core). ``clearance`` (m): Coal security margin.
    """

    n_paths: int = 5000
    seed: int = 0
    workers: int | None = None
    chunk_size: int = 25
    resolution: float = 0.02
    spacing: float = 0.1
    plan_time: float = 2.0
    attempts: int = 5
    clearance: float = 0.0

    def validate(self) -> None:
        if self.n_paths < 1:
            raise DatasetError(f"n_paths must be >= 1, got {self.n_paths}")
        if self.workers is not None and self.workers < 1:
            raise DatasetError(f"workers must be >= 1, got {self.workers}")
        if self.chunk_size < 1:
            raise DatasetError(f"chunk_size must be >= 1, got {self.chunk_size}")
        if not (0 < self.resolution <= self.spacing):
            raise DatasetError("need 0 < resolution <= spacing (rad)")
        if self.plan_time <= 0 or self.attempts < 1:
            raise DatasetError("plan_time must be > 0 and attempts >= 1")

    def fingerprint(self, robot_digest: str = "") -> str:
        """Hash of everything that changes a chunk's content (not ``n_paths``/``workers``),
        the robot's content digest included (chunks of another robot are recomputed)."""
        d: dict[str, object] = asdict(self)
        for k in ("n_paths", "workers"):
            d.pop(k)
        d["robot_digest"] = robot_digest
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class PathDataset:
    """Waypoints of every path, concatenated: path ``k`` is
    ``waypoints[offsets[k]:offsets[k + 1]]`` (rad, shape ``[n_waypoints, dof]``)."""

    waypoints: NDArray[np.float64] = field(repr=False)
    offsets: NDArray[np.int64] = field(repr=False)
    seed: int
    seconds: float  # wall time of the generation (s), resumed chunks included as measured
    n_replanned: int  # paths that needed RRT-Connect (straight segment in self collision)
    robot_digest: str = ""  # content digest of the robot description the paths are for

    @property
    def n_paths(self) -> int:
        return int(len(self.offsets) - 1)

    @property
    def n_waypoints(self) -> int:
        return int(len(self.waypoints))

    def path(self, k: int) -> NDArray[np.float64]:
        return self.waypoints[self.offsets[k]:self.offsets[k + 1]]


def densify(path: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """Insert evenly spaced points so no two consecutive ones are more than ``spacing`` apart."""
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return path.copy()
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    steps = np.maximum(1, np.ceil(seg / spacing).astype(np.int64))
    seg_index = np.repeat(np.arange(len(seg)), steps)
    frac = (np.arange(steps.sum()) - np.repeat(np.cumsum(steps) - steps, steps)) / np.repeat(
        steps, steps)
    pts = path[seg_index] + frac[:, None] * (path[seg_index + 1] - path[seg_index])
    return np.vstack([pts, path[-1:]])


class PathGenerator:
    """Plans dataset paths in one process (robot, collision world and OMPL set up once)."""

    def __init__(self, options: DatasetOptions, robot: Robot | None = None) -> None:
        """``robot``: the loaded robot (default: the ``panda`` preset)."""
        from ompl import base as ob
        from ompl import geometric as og

        self._ob, self._og = ob, og
        self.options = options
        self.robot = load_robot(panda_description()) if robot is None else robot
        self.world = CollisionWorld(self.robot, scene_from_dict(EMPTY_SCENE), ObjectState(),
                                    options.clearance)
        dof = self.robot.dof
        space = joint_space(self.robot)
        self.space = space
        self.setup = og.SimpleSetup(space)
        world, n = self.world, dof

        class _SelfCollisionFree(ob.StateValidityChecker):
            def isValid(self, state) -> bool:  # noqa: N802 - OMPL's name
                return world.is_free(np.fromiter((state[i] for i in range(n)), float, n))

        self._checker = _SelfCollisionFree(self.setup.getSpaceInformation())
        self.setup.setStateValidityChecker(self._checker)
        self.setup.getSpaceInformation().setStateValidityCheckingResolution(
            options.resolution / space.getMaximumExtent())

    # -- primitives -----------------------------------------------------------------------
    def motion_free(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
        """Is the straight segment a->b self-collision-free (checked every ``resolution``)?"""
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / self.options.resolution)))
        t = np.linspace(0.0, 1.0, n + 1)
        # Check the middle first: a collision is found sooner on average.
        order = np.argsort(np.abs(t - 0.5), kind="stable")
        return all(self.world.is_free(a + t[i] * (b - a)) for i in order)

    def random_free(self, rng: np.random.Generator) -> NDArray[np.float64]:
        while True:
            q = self.robot.random_configurations(rng, 1)[0]
            if self.world.is_free(q):
                return q

    def shortcut(self, path: NDArray[np.float64]) -> NDArray[np.float64]:
        """Greedy shortcut: from each kept vertex, jump to the farthest visible vertex."""
        out = [path[0]]
        i = 0
        while i < len(path) - 1:
            j = len(path) - 1
            while j > i + 1 and not self.motion_free(path[i], path[j]):
                j -= 1
            out.append(path[j])
            i = j
        return np.asarray(out)

    def rrt_connect(self, a: NDArray[np.float64], b: NDArray[np.float64]
                    ) -> NDArray[np.float64] | None:
        og = self._og
        self.setup.clear()
        self.setup.setPlanner(og.RRTConnect(self.setup.getSpaceInformation()))
        start, goal = self.space.allocState(), self.space.allocState()
        for i in range(self.robot.dof):
            start[i], goal[i] = float(a[i]), float(b[i])
        self.setup.setStartAndGoalStates(start, goal)
        status = self.setup.solve(self.options.plan_time)
        if status.asString() != "Exact solution":
            return None
        sol = self.setup.getSolutionPath()
        return np.array([[s[i] for i in range(self.robot.dof)] for s in sol.getStates()])

    # -- one path / one chunk -------------------------------------------------------------
    def plan(self, index: int) -> tuple[NDArray[np.float64], bool]:
        """Path number ``index`` (densified waypoints) and whether RRT-Connect was needed."""
        rng = np.random.default_rng([self.options.seed, index])
        for _ in range(self.options.attempts):
            a, b = self.random_free(rng), self.random_free(rng)
            if self.motion_free(a, b):
                return densify(np.vstack([a, b]), self.options.spacing), False
            raw = self.rrt_connect(a, b)
            if raw is not None:
                return densify(self.shortcut(raw), self.options.spacing), True
        raise DatasetError(f"path {index}: no path found in {self.options.attempts} attempts")

    def plan_chunk(self, first: int, count: int) -> dict[str, NDArray]:
        paths, replanned = [], 0
        for k in range(first, first + count):
            p, rep = self.plan(k)
            paths.append(p)
            replanned += rep
        lengths = np.array([len(p) for p in paths], dtype=np.int64)
        return {"waypoints": np.vstack(paths), "lengths": lengths,
                "replanned": np.array(replanned, dtype=np.int64)}


# -- process pool -----------------------------------------------------------------------------
_GENERATOR: PathGenerator | None = None


def _init_worker(options: DatasetOptions, ompl_seed: int, description: RobotDescription
                 ) -> None:
    global _GENERATOR
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    # OMPL refuses a seed once an RNG exists in the process; the old seed is kept then.
    with contextlib.suppress(Exception):
        ou.RNG.setSeed(ompl_seed)
    _GENERATOR = PathGenerator(options, load_robot(description))


def _run_chunk(args: tuple[int, int, int, str]) -> int:
    chunk, first, count, path = args
    assert _GENERATOR is not None
    t0 = time.perf_counter()
    data = _GENERATOR.plan_chunk(first, count)
    # hidden (not a chunk_*.npz) and per process: sessions may share a parts folder
    tmp = os.path.join(os.path.dirname(path), f".{os.path.basename(path)}.{os.getpid()}.tmp.npz")
    fingerprint = _GENERATOR.options.fingerprint(_GENERATOR.robot.digest)
    np.savez(tmp, **data, seconds=np.array(time.perf_counter() - t0),
             fingerprint=np.array(fingerprint), first=np.array(first))
    os.replace(tmp, path)
    return count


def _chunk_path(parts: Path, chunk: int) -> Path:
    return parts / f"chunk_{chunk:06d}.npz"


def _chunk_valid(path: Path, fingerprint: str, first: int, count: int) -> bool:
    try:
        with np.load(path, allow_pickle=False) as z:
            return (str(z["fingerprint"]) == fingerprint and int(z["first"]) == first
                    and len(z["lengths"]) == count)
    except (OSError, ValueError, KeyError):
        return False


def generate_dataset(options: DatasetOptions, parts_dir: Path,
                     progress: Callable[[int], None] | None = None,
                     robot: RobotDescription | None = None) -> PathDataset:
    """Generate (or resume) the dataset of ``robot`` (default: the ``panda`` preset);
    chunks are kept in ``parts_dir``.

    ``progress(n)`` is called with the number of paths finished since the last call
    (existing chunks are reported first). Chunk files whose fingerprint differs from
    ``options`` and the robot's digest are recomputed.
    """
    options.validate()
    description = panda_description() if robot is None else robot
    if not description.digest:
        description = description.with_digest()
    parts_dir = Path(parts_dir)
    try:
        parts_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DatasetError(f"cannot create the parts folder {parts_dir}: {exc}") from exc
    fp = options.fingerprint(description.digest)
    n_chunks = -(-options.n_paths // options.chunk_size)
    jobs, done = [], 0
    for c in range(n_chunks):
        first = c * options.chunk_size
        count = min(options.chunk_size, options.n_paths - first)
        path = _chunk_path(parts_dir, c)
        if path.exists() and _chunk_valid(path, fp, first, count):
            done += count
        else:
            jobs.append((c, first, count, str(path)))
    if progress is not None and done:
        progress(done)
    t0 = time.perf_counter()
    workers = min(options.workers or os.cpu_count() or 1, max(1, len(jobs)))
    if jobs:
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_init_worker,
                      initargs=(options, options.seed * 1000 + 1, description)) as pool:
            for n in pool.imap_unordered(_run_chunk, jobs):
                if progress is not None:
                    progress(n)
    seconds = time.perf_counter() - t0
    return load_parts(options, parts_dir, seconds, description.digest)


def load_parts(options: DatasetOptions, parts_dir: Path, seconds: float = 0.0,
               robot_digest: str | None = None) -> PathDataset:
    """Assemble the dataset from a complete parts folder (of the robot with content digest
    ``robot_digest``; default: the ``panda`` preset's)."""
    if robot_digest is None:
        robot_digest = panda_description().digest
    n_chunks = -(-options.n_paths // options.chunk_size)
    wps, lengths, replanned, chunk_seconds = [], [], 0, 0.0
    for c in range(n_chunks):
        path = _chunk_path(Path(parts_dir), c)
        first = c * options.chunk_size
        count = min(options.chunk_size, options.n_paths - first)
        if not _chunk_valid(path, options.fingerprint(robot_digest), first, count):
            raise DatasetError(f"missing or stale dataset chunk {path}")
        with np.load(path, allow_pickle=False) as z:
            wps.append(z["waypoints"])
            lengths.append(z["lengths"])
            replanned += int(z["replanned"])
            chunk_seconds += float(z["seconds"])
    lengths_all = np.concatenate(lengths)
    offsets = np.concatenate([[0], np.cumsum(lengths_all)]).astype(np.int64)
    return PathDataset(np.vstack(wps), offsets, options.seed, seconds, replanned,
                       robot_digest)
