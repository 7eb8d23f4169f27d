"""Build a :class:`~folifarm.shared.problem.Problem` from a problem file, with a disk cache.

Steps (SPEC §1–2): placements per placement foliation; side grasps per grasp foliation
(around a cylinder, on a box's face pairs: grasps.py);
start/goal validated against the scene; intersections for every placement × grasp of the
paired foliations (in parallel processes, one placement per job, each with its own seeded
generator so the result does not depend on the number of processes); grasps without the
required intersections dropped; similarity matrices. The result is cached under a key of
the problem file's content, the seed and :data:`CONSTRUCTION_VERSION`.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from folifarm.coordinator.construction.grasps import object_grasps
from folifarm.coordinator.construction.intersections import (
    GraspSide,
    PlacementIntersector,
    grasp_constraint,
    held_world,
)
from folifarm.coordinator.construction.placements import placements
from folifarm.coordinator.construction.spec import ConstructionSpec, ProblemSpec, load_spec
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.errors import MessageError, ProblemError, UnknownNameError
from folifarm.shared.problem import (
    Endpoint,
    Foliation,
    FoliationKind,
    GraspConstraintSpec,
    Intersection,
    ManifoldRef,
    Problem,
    support_region,
)
from folifarm.shared.robot import load_robot
from folifarm.shared.robot_description import RobotDescription
from folifarm.shared.scene import Scene, scene_from_dict
from folifarm.shared.similarity import similarity_matrix

CONSTRUCTION_VERSION = "2"  # 2: default clearance 0.003 m, the motion planner's


def shipped_problems() -> list[str]:
    """Names of the problem files shipped with the package."""
    root = resources.files("folifarm.shared") / "problems"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def resolve_problem_file(name_or_path: str) -> Path:
    """A shipped problem's file, or ``name_or_path`` itself if it is a file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml", ".json") or os.sep in name_or_path:
        if not p.is_file():
            raise ProblemError(name_or_path, "problem file does not exist")
        return p
    names = shipped_problems()
    if name_or_path not in names:
        raise UnknownNameError("problem", name_or_path, names)
    return Path(str(resources.files("folifarm.shared") / "problems" / f"{name_or_path}.yaml"))


def cache_dir() -> Path:
    env = os.environ.get("FOLIFARM_CACHE_DIR")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")
                                      ) / "folifarm"
    return base / "problems"


@dataclass(frozen=True)
class _Chunk:
    scene: dict
    X_WorldObject: NDArray[np.float64]
    sides: tuple[tuple[int, GraspSide], ...]
    spec_construction: ConstructionSpec
    seed: tuple[int, ...]
    robot: RobotDescription


class _HeldWorlds:
    """Held-object worlds and constraints per grasp, reused across the placements a process
    handles. Keyed by everything they depend on; forgotten when another scene or
    construction spec comes along, so a long-running process keeps one problem's worth."""

    def __init__(self) -> None:
        self.context = ""
        self.items: dict[tuple, tuple[CollisionWorld, object]] = {}

    def use(self, chunk: _Chunk) -> None:
        """Start a chunk: forget the worlds if its scene, construction spec or robot
        differ."""
        context = hashlib.sha256(repr((chunk.scene, chunk.spec_construction,
                                       chunk.robot.digest)).encode()).hexdigest()
        if context != self.context:
            self.context, self.items = context, {}

    def get(self, robot, scene: Scene, clearance: float, side: GraspSide,
            X_ObjectHand: NDArray[np.float64]) -> tuple[CollisionWorld, object]:
        key = (X_ObjectHand.tobytes(), side.tilt_tolerance, side.slide_height,
               side.height_tolerance, side.slide_obstacle, side.yaw_tolerance,
               side.slide_region)
        if key not in self.items:
            self.items[key] = (held_world(robot, scene, X_ObjectHand, side, clearance),
                               grasp_constraint(X_ObjectHand, side))
        return self.items[key]


_POOL_HELD: _HeldWorlds | None = None
"""The held worlds of a pool process (set by :func:`_init_pool_process`, only there)."""


def _init_pool_process() -> None:
    global _POOL_HELD
    _POOL_HELD = _HeldWorlds()


def _run_chunk(chunk: _Chunk, held: _HeldWorlds | None = None
               ) -> list[tuple[int, int, NDArray[np.float64]]]:
    """Intersections of one placement: ``(grasp foliation, grasp index, motion)``.
    ``held``: the held worlds to reuse (a pool process's own when ``None``)."""
    held = _POOL_HELD if held is None else held
    assert held is not None, "a pool process without its initialiser"
    robot = load_robot(chunk.robot)
    scene: Scene = scene_from_dict(chunk.scene)
    rng = np.random.default_rng(list(chunk.seed))
    inter = PlacementIntersector(robot, scene, chunk.X_WorldObject, chunk.spec_construction,
                                 rng)
    held.use(chunk)
    clearance = chunk.spec_construction.clearance
    out = []
    for fol_index, side in chunk.sides:
        for g, X_ObjectHand in enumerate(side.grasps):
            world, constraint = held.get(robot, scene, clearance, side, X_ObjectHand)
            for motion in inter.intersect(X_ObjectHand, world, constraint):  # type: ignore[arg-type]
                out.append((fol_index, g, motion))
    return out


def _check_endpoint(spec: ProblemSpec, which: str, coparams: dict[str, NDArray[np.float64]],
                    scene: Scene, clearance: float) -> tuple[int, int, NDArray[np.float64]]:
    ep = getattr(spec, which)
    names = [f.name for f in spec.foliations]
    poses = coparams[ep.foliation]
    index = ep.index
    if ep.xy is not None:
        d = np.linalg.norm(poses[:, :2, 3] - np.asarray(ep.xy), axis=1)
        index = int(np.argmin(d))
        if d[index] > 0.01:
            raise ProblemError(f"{which}.xy", f"no placement of {ep.foliation!r} at {ep.xy}")
    elif index >= len(poses):
        raise ProblemError(f"{which}.index", f"{ep.foliation!r} has only {len(poses)} placements")
    q = np.asarray(ep.q, dtype=float)
    world = CollisionWorld(load_robot(spec.robot), scene,
                           ObjectState.standing(poses[index]), clearance)
    if not world.is_free(q):
        pairs = ", ".join(f"{a}/{b}" for a, b in world.colliding_pairs(q)[:3]) or "limits"
        raise ProblemError(f"{which}.q", f"configuration is in collision ({pairs})")
    return names.index(ep.foliation), index, q


def build_problem(spec: ProblemSpec, seed: int = 0, workers: int | None = None,
                  progress: bool = False) -> Problem:
    """Construct the problem (no cache). ``workers``: processes (default: all cores)."""
    t0 = time.perf_counter()
    scene = spec.scene
    coparams: dict[str, NDArray[np.float64]] = {}
    for i, fs in enumerate(spec.foliations):
        if fs.kind is FoliationKind.PLACEMENT:
            coparams[fs.name] = placements(scene, fs.placements, f"foliations[{i}]")  # type: ignore[arg-type]
        else:
            g = fs.grasps
            coparams[fs.name] = object_grasps(  # type: ignore[union-attr]
                scene.object, g.count, g.heights, g.pitches_deg, g.yaw_range_deg,  # type: ignore[union-attr]
                spec.finger_opening, spec.construction.clearance)
    clearance = spec.construction.clearance
    start = _check_endpoint(spec, "start", coparams, scene, clearance)
    goal = _check_endpoint(spec, "goal", coparams, scene, clearance)

    names = [f.name for f in spec.foliations]
    sides: dict[str, GraspSide] = {}
    for fs in spec.foliations:
        if fs.kind is FoliationKind.GRASP:
            c = fs.constraint
            slide = scene.support(c.slide_on) if c and c.slide_on else None  # type: ignore[union-attr]
            lift = _slide_lift(spec, fs.name, slide.name) if slide else 0.0
            sides[fs.name] = GraspSide(
                coparams[fs.name], c.tilt_tolerance,  # type: ignore[union-attr]
                None if slide is None else slide.height + lift,
                c.height_tolerance,  # type: ignore[union-attr]
                None if slide is None else slide.obstacle,
                c.yaw_tolerance,  # type: ignore[union-attr]
                None if slide is None else support_region(scene, slide.name))
    chunks: list[tuple[int, int, _Chunk]] = []
    scene_dict = scene.to_dict()
    for pi, pname in enumerate(names):
        if spec.foliations[pi].kind is not FoliationKind.PLACEMENT:
            continue
        paired = tuple((names.index(g), sides[g]) for p, g in spec.intersect if p == pname)
        if not paired:
            continue
        for k, X in enumerate(coparams[pname]):
            chunks.append((pi, k, _Chunk(scene_dict, X, paired, spec.construction,
                                         (seed, pi, k), spec.robot)))
    n_workers = min(workers or os.cpu_count() or 1, len(chunks))
    raw: list[tuple[int, int, int, int, NDArray[np.float64]]] = []
    bar = tqdm(total=len(chunks), desc=f"intersections {spec.name}", unit="placement",
               disable=not progress, leave=False)
    if n_workers <= 1:
        held = _HeldWorlds()  # this build's own
        results = (_run_chunk(c, held) for _, _, c in chunks)
        pool = None
    else:
        # spawn, as everywhere in the project: the caller may run Zenoh's threads (a
        # coordinator building a problem for a request), which a fork would copy mid-state
        pool = ProcessPoolExecutor(max_workers=n_workers, initializer=_init_pool_process,
                                   mp_context=multiprocessing.get_context("spawn"))
        results = pool.map(_run_chunk, [c for _, _, c in chunks])
    try:
        for (pi, k, _), res in zip(chunks, results, strict=True):
            raw.extend((pi, k, gi, g, m) for gi, g, m in res)
            bar.update()
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown()

    # keep grasps with the required intersections, re-index them
    keep: dict[int, NDArray[np.int64]] = {}
    for gi, fs in enumerate(spec.foliations):
        if fs.kind is not FoliationKind.GRASP:
            continue
        n = len(coparams[fs.name])
        partners = {names.index(p) for p, g in spec.intersect if g == fs.name}
        met: list[set[tuple[int, int]]] = [set() for _ in range(n)]
        for pi, k, gj, g, _ in raw:
            if gj == gi:
                met[g].add((pi, k))
        if fs.min_placements > 0:
            ok = [len(m) >= fs.min_placements for m in met]
        else:
            ok = [partners <= {pi for pi, _ in m} for m in met]
        keep[gi] = np.flatnonzero(ok)
    foliations = []
    for i, fs in enumerate(spec.foliations):
        poses = coparams[fs.name]
        if fs.kind is FoliationKind.GRASP:
            poses = poses[keep[i]]
            side = sides[fs.name]
            c = fs.constraint
            foliations.append(Foliation(
                fs.name, fs.kind, poses, similarity_matrix(poses),
                GraspConstraintSpec(c.tilt_tolerance, c.slide_on, side.slide_height,  # type: ignore[union-attr]
                                    c.height_tolerance, side.slide_obstacle,  # type: ignore[union-attr]
                                    c.yaw_tolerance),  # type: ignore[union-attr]
                n_generated=len(coparams[fs.name])))
        else:
            ps = fs.placements
            foliations.append(Foliation(
                fs.name, fs.kind, poses, similarity_matrix(poses), None, support=ps.support,  # type: ignore[union-attr]
                support_obstacle=scene.support(ps.support).obstacle,  # type: ignore[union-attr]
                n_generated=len(poses)))
    remap = {gi: {int(old): new for new, old in enumerate(idx)} for gi, idx in keep.items()}
    intersections = tuple(
        Intersection(ManifoldRef(pi, k), ManifoldRef(gi, remap[gi][g]), m)
        for pi, k, gi, g, m in raw if g in remap[gi])
    return Problem(
        name=spec.name, robot=spec.robot, scene=scene, foliations=tuple(foliations),
        intersections=intersections,
        start=Endpoint(ManifoldRef(start[0], start[1]), start[2]),
        goal=Endpoint(ManifoldRef(goal[0], goal[1]), goal[2]),
        seed=seed, build_seconds=time.perf_counter() - t0,
        cache_key=spec.cache_key(seed, CONSTRUCTION_VERSION))


def _slide_lift(spec: ProblemSpec, grasp_name: str, support: str) -> float:
    """The sliding height above the support: the lift of the placements it meets there."""
    for p, g in spec.intersect:
        ps = spec.foliation(p).placements
        if g == grasp_name and ps is not None and ps.support == support:
            return ps.lift
    return 0.005


def problem_cache_path(spec: ProblemSpec, seed: int) -> Path:
    """Where the built problem of ``spec`` and ``seed`` is cached."""
    return cache_dir() / f"{spec.name}-{spec.cache_key(seed, CONSTRUCTION_VERSION)}.msgpack"


def load_problem(name_or_path: str, seed: int = 0, *, use_cache: bool = True,
                 workers: int | None = None, progress: bool = False) -> Problem:
    """Shipped problem name or problem-file path → built :class:`Problem` (cached on disk)."""
    return problem_from_spec(load_spec(resolve_problem_file(name_or_path)), seed,
                             use_cache=use_cache, workers=workers, progress=progress)


def problem_from_spec(spec: ProblemSpec, seed: int = 0, *, use_cache: bool = True,
                      workers: int | None = None, progress: bool = False) -> Problem:
    """A validated problem description (:func:`~.spec.spec_from_dict`, or a file's) → built
    :class:`Problem`, cached on disk by its content and ``seed``."""
    path = problem_cache_path(spec, seed)
    if use_cache and path.is_file():
        try:
            return Problem.from_bytes(path.read_bytes())
        except MessageError:
            pass  # stale or corrupt cache entry: rebuild it
    problem = build_problem(spec, seed, workers, progress)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(problem.to_bytes())
        tmp.replace(path)
    return problem
