"""Session-wide fixtures: the tests' own problem cache, built problems shared by tests, and
the numba warm-up the fixtures that spawn workers ask for."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


_PACKAGES = {"folifarm.shared": "shared", "folifarm.coordinator": "coordinator",
             "folifarm.workers": "workers", "folifarm": "folifarm"}


def _module_file(name: str) -> Path | None:
    """The source file of project module ``name`` (``None``: not the project's)."""
    for package, folder in _PACKAGES.items():
        if name == package or name.startswith(package + "."):
            rel = REPO / folder / Path(*name[len(package):].lstrip(".").split("."))
            for f in (rel.with_suffix(".py"), rel / "__init__.py"):
                if f.is_file():
                    return f
            return None
    return None


def code_digest(*sources: str) -> str:
    """A digest of ``sources`` (paths from the repository root) and every project module
    they import, directly or not, at the top or inside a function (read from the sources,
    not imported). Folders the tests keep across runs are named by it, so a change to the
    code that made their contents is never hidden by what the code before it made."""
    import ast

    todo = [REPO / s for s in sources]
    seen: set[Path] = set()
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        for node in ast.walk(ast.parse(f.read_text())):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for name in names:
                g = _module_file(name)
                if g is not None:
                    todo.append(g)
    h = hashlib.sha256()
    for f in sorted(seen):
        h.update(str(f.relative_to(REPO)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _kept_base(config: pytest.Config) -> Path:
    """Where the tests keep what they build across runs: pytest's cache
    (``.pytest_cache/d/folifarm``, git-ignored; ``--cache-clear`` empties it), or a fresh
    temporary folder of the session with pytest's cache plugin off."""
    cache = getattr(config, "cache", None)
    if cache is not None:
        return Path(cache.mkdir("folifarm"))
    if not hasattr(config, "_folifarm_tmp"):
        import tempfile

        config._folifarm_tmp = Path(tempfile.mkdtemp(prefix="folifarm-test-cache-"))  # type: ignore[attr-defined]
    return config._folifarm_tmp  # type: ignore[attr-defined]


KEPT_DAYS = 14
"""Kept folders no run has used for this many days are removed (old code's digests)."""


def _kept(config: pytest.Config, name: str) -> Path:
    """``<kept>/<name>``, created, marked as used now; folders beside it unused for
    :data:`KEPT_DAYS` days removed."""
    import shutil
    import time

    base = _kept_base(config)
    path = base / name
    path.mkdir(parents=True, exist_ok=True)
    os.utime(path)
    old = time.time() - KEPT_DAYS * 86400
    for other in base.iterdir():
        if other.is_dir() and other != path and other.stat().st_mtime < old:
            shutil.rmtree(other, ignore_errors=True)
    return path


def pytest_configure(config: pytest.Config) -> None:
    """Point the folifarm cache (problems, the robot's sphere model) at the tests' own
    folder before anything is collected: ``<kept>/<digest of the construction code>`` (see
    :func:`_kept_base`, :func:`code_digest`), kept across runs, so a session builds only
    the problems no earlier run of the same construction code built. Entries are
    content-keyed and written atomically, so sessions running at once share it. Tests never
    see a user's ``~/.cache``."""
    path = _kept(config, code_digest("coordinator/construction/builder.py"))
    os.environ["FOLIFARM_CACHE_DIR"] = str(path)


@pytest.fixture(scope="session")
def kept_folder(request: pytest.FixtureRequest):
    """``kept_folder(name, *sources)`` → a folder kept across runs for what ``sources``
    (and the project modules they import) make: ``<kept>/<name>-<digest>``."""

    def get(name: str, *sources: str) -> Path:
        return _kept(request.config, f"{name}-{code_digest(*sources)}")

    return get


@pytest.fixture(scope="session")
def _private_cache() -> Path:
    """The session's folifarm cache folder (see :func:`pytest_configure`)."""
    return Path(os.environ["FOLIFARM_CACHE_DIR"])


@pytest.fixture(scope="session")
def compiled_kernels(_private_cache: Path) -> None:
    """Compile the numba kernels once, in this process, before a test spawns workers: on a
    clean clone the first compilation takes seconds, and worker processes started together
    would each compile them instead of loading numba's on-disk cache. Asked for by the
    fixtures and tests that start worker processes (every test under ``tests/farm/``) and
    those that time a planner's first call, not by the rest."""
    from folifarm.shared.robot import load_panda
    from folifarm.workers.warmup import warm_up

    warm_up(load_panda())


@pytest.fixture(scope="session")
def built_problems(_private_cache: Path):
    """``built_problems(name)`` → the shipped problem built once (seed 0): from the tests'
    cache, which a session fills once for every later one."""
    from folifarm.coordinator.construction import load_problem

    cache: dict[str, object] = {}

    def get(name: str):
        if name not in cache:
            cache[name] = load_problem(name, seed=0)
        return cache[name]

    return get


# (joint 2, joint 4) directions tried in turn, the shoulder and elbow bent forward first:
# which one takes the hand into the table depends on the waypoint, and which waypoints a plan
# has on its seed and on the planner's timing (in one CI run no waypoint of the first task
# reached the table bent forward only)
_BENDS = ((1, 1), (1, 0), (1, -1), (0, 1), (-1, 1), (0, -1), (-1, 0), (-1, -1))


def _into_table(q: np.ndarray) -> np.ndarray | None:
    """``q`` with joints 2 and 4 bent (in the first of :data:`_BENDS` that gets there before
    their limits) until the hand is 6 cm into the table; ``None`` when none does. Every
    loop ends: each step moves a joint toward its limit, or the direction is given up."""
    from folifarm.shared.robot import load_panda

    robot = load_panda()
    for s2, s4 in _BENDS:
        out = q.copy()
        while robot.fk(out)[2, 3] > -0.06:
            before = out.copy()
            out[1] = np.clip(out[1] + 0.02 * s2, robot.lower[1], robot.upper[1])
            out[3] = np.clip(out[3] + 0.02 * s4, robot.lower[3], robot.upper[3])
            if np.array_equal(out, before):
                break
        else:
            return out
    return None


def _push_into_table(path: np.ndarray) -> tuple[int, np.ndarray]:
    """``(k, path)``: ``path`` with waypoint ``k`` (the middle one, or the nearest to it
    that can be) pushed into the table."""
    mid = len(path) // 2
    for k in sorted(range(len(path)), key=lambda k: abs(k - mid)):
        q = _into_table(path[k])
        if q is not None:
            out = path.copy()
            out[k] = q
            return k, out
    raise AssertionError("no waypoint of the plan's first task reaches the table")


def _push_plan_into_table(tasks: list[dict]) -> tuple[int, int]:
    """``(i, k)``: waypoint ``k`` of ``tasks[i]``, the first transit (placement) task with a
    waypoint that bends into the table, pushed there (``tasks`` edited in place). Which
    waypoints a plan has depends on its seed and on the planner's timing: in one CI run none
    of the first task's did."""
    for i, task in enumerate(tasks):
        if task["kind"] != "placement":
            continue
        try:
            k, path = _push_into_table(np.asarray(task["path"]))
        except AssertionError:
            continue
        task["path"] = path.tolist()
        return i, k
    raise AssertionError("no waypoint of the plan's transit tasks reaches the table")


@pytest.fixture(scope="session")
def push_into_table():
    """:func:`_push_plan_into_table`, for the execution-check tests here and on a farm."""
    return _push_plan_into_table


UR5_ROADMAP_PATHS = 60
"""Paths of the suite's small UR5 roadmap (:func:`ur5_roadmap`): enough for ``simple-ur5``."""


def ur5_roadmap_options():
    """The :class:`~folifarm.roadmaps.RoadmapBuildOptions` of the suite's UR5 roadmap: one
    pool process (chunks in order, so one OMPL random stream: the same roadmap on every
    run) and a quick fit."""
    from folifarm.roadmaps import RoadmapBuildOptions

    return RoadmapBuildOptions(n_paths=UR5_ROADMAP_PATHS, workers=1, subsample=4000,
                               max_iter=60, seed=3)


@pytest.fixture(scope="session")
def ur5_roadmap(_private_cache: Path, kept_folder) -> Path:
    """A small ``ur5`` roadmap where :func:`~folifarm.coordinator.roadmap.roadmap_for`
    looks for it in the suite's cache, so ``simple-ur5`` plans with the RepMap planners.
    Built once (about 15 s) into a folder kept across runs, named by a digest of the code
    that builds it, and copied into the cache."""
    import shutil

    from folifarm.coordinator.roadmap import roadmap_cache_path
    from folifarm.roadmaps import build_robot_roadmap
    from folifarm.shared.robot_presets import ur5

    robot = ur5()
    kept = kept_folder("roadmap-ur5", "folifarm/roadmaps.py") / f"ur5-{robot.digest}.npz"
    build_robot_roadmap(robot, ur5_roadmap_options(), out=kept, progress=False, say=None)
    dest = roadmap_cache_path(robot)
    if not dest.is_file() or dest.read_bytes() != kept.read_bytes():
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        shutil.copyfile(kept, tmp)
        os.replace(tmp, dest)
    return dest


@pytest.fixture
def cache_without_roadmaps(_private_cache: Path, tmp_path: Path, monkeypatch) -> Path:
    """A folifarm cache folder of this test's own with no robot roadmap in it: the suite's
    cache entries (problems, sphere models, …) linked in, ``roadmaps/`` left out."""
    cache = tmp_path / "cache"
    cache.mkdir()
    for name in ("problems", "spheres", "robots", "meshes"):  # linked even when not made yet
        (_private_cache / name).mkdir(exist_ok=True)
    for entry in _private_cache.iterdir():
        if entry.name != "roadmaps":
            (cache / entry.name).symlink_to(entry)
    monkeypatch.setenv("FOLIFARM_CACHE_DIR", str(cache))
    return cache
