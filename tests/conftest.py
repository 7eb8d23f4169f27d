"""Session-wide fixtures: the tests' own problem cache, built problems shared by tests, and
the numba warm-up the fixtures that spawn workers ask for."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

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


def _construction_digest() -> str:
    """A digest of the construction code: ``coordinator/construction/builder.py`` and every
    project module it imports, directly or not, at the top or inside a function (read from
    the sources, not imported). The tests' cache folder is named by it, so a change to how
    problems are built is never hidden by problems the code before it built (the cache's
    own key covers the problem file, the seed and ``CONSTRUCTION_VERSION``, not the code)."""
    import ast

    todo = [REPO / "coordinator" / "construction" / "builder.py"]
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


def pytest_configure(config: pytest.Config) -> None:
    """Point the folifarm cache (problems, the robot's sphere model) at the tests' own
    folder before anything is collected: ``.pytest_cache/d/folifarm/<construction digest>``
    (pytest's cache, git-ignored; ``--cache-clear`` empties it), kept across runs, so a
    session builds only the problems no earlier run of the same construction code built.
    Entries are content-keyed and written atomically, so sessions running at once share it.
    Tests never see a user's ``~/.cache``; with pytest's cache plugin off
    (``-p no:cacheprovider``), a fresh temporary folder of the session."""
    cache = getattr(config, "cache", None)
    if cache is not None:
        base = cache.mkdir("folifarm")
    else:
        import tempfile

        base = Path(tempfile.mkdtemp(prefix="folifarm-test-cache-"))
    path = base / _construction_digest()
    path.mkdir(parents=True, exist_ok=True)
    os.environ["FOLIFARM_CACHE_DIR"] = str(path)


@pytest.fixture(scope="session")
def _private_cache() -> Path:
    """The session's folifarm cache folder (see :func:`pytest_configure`)."""
    return Path(os.environ["FOLIFARM_CACHE_DIR"])


@pytest.fixture(scope="session")
def compiled_kernels(_private_cache: Path) -> None:
    """Compile the numba kernels once, in this process, before a test spawns workers: on a
    clean clone the first compilation takes seconds, and worker processes started together
    would each compile them instead of loading numba's on-disk cache. Asked for by the
    fixtures and tests that start worker processes (every test under ``tests/farm/``), not
    by the rest, which need no robot."""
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
