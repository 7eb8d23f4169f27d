"""Session-wide fixtures: a private problem cache and built problems shared by tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Point the problem cache at a per-session folder (tests never see a user's cache)."""
    path = tmp_path_factory.mktemp("folifarm-cache")
    os.environ["FOLIFARM_CACHE_DIR"] = str(path)
    return path


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels(_private_cache: Path) -> None:
    """Compile the numba kernels once, in this process, before any test spawns workers: on a
    clean clone the first compilation takes seconds, and worker processes started together
    would each compile them instead of loading numba's on-disk cache."""
    from folifarm.shared.robot import load_panda
    from folifarm.workers.warmup import warm_up

    warm_up(load_panda())


@pytest.fixture(scope="session")
def built_problems(_private_cache: Path):
    """``built_problems(name)`` → the shipped problem built once per session (seed 0)."""
    from folifarm.coordinator.construction import load_problem

    cache: dict[str, object] = {}

    def get(name: str):
        if name not in cache:
            cache[name] = load_problem(name, seed=0)
        return cache[name]

    return get
