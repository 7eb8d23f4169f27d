"""Path dataset: self-collision-free, dense, seeded and resumable (SPEC §3.1)."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.scene import scene_from_dict
from folifarm.workers.dataset import (
    EMPTY_SCENE,
    DatasetError,
    DatasetOptions,
    PathGenerator,
    densify,
    generate_dataset,
)


def test_densify_bounds_gaps_and_keeps_vertices() -> None:
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.25]])
    d = densify(path, 0.1)
    gaps = np.linalg.norm(np.diff(d, axis=0), axis=1)
    assert gaps.max() <= 0.1 + 1e-12
    assert len(d) == 10 + 3 + 1
    for v in path:
        assert np.min(np.linalg.norm(d - v, axis=1)) < 1e-12


@pytest.mark.slow  # every tenth path re-checked every 0.005 rad
def test_paths_are_self_collision_free_when_rechecked_densely(small) -> None:
    world = CollisionWorld(small.robot, scene_from_dict(EMPTY_SCENE), ObjectState())
    ds = small.dataset
    assert ds.n_paths == small.dataset_options.n_paths
    for k in range(0, ds.n_paths, 10):
        fine = densify(ds.path(k), 0.005)
        assert all(world.is_free(q) for q in fine), f"path {k} collides"
    gaps = np.linalg.norm(np.diff(ds.waypoints, axis=0), axis=1)
    inside = np.ones(len(gaps), bool)
    inside[ds.offsets[1:-1] - 1] = False  # jumps between paths
    assert gaps[inside].max() <= small.dataset_options.spacing + 1e-9
    assert np.all(ds.waypoints >= small.robot.lower - 1e-9)
    assert np.all(ds.waypoints <= small.robot.upper + 1e-9)


def test_path_endpoints_depend_only_on_seed_and_index(small) -> None:
    gen = PathGenerator(small.dataset_options, small.robot)
    for k in (0, 17, small.dataset.n_paths - 1):
        p, _ = gen.plan(k)
        ref = small.dataset.path(k)
        np.testing.assert_allclose(p[[0, -1]], ref[[0, -1]])
    other = PathGenerator(DatasetOptions(seed=small.dataset_options.seed + 1), small.robot)
    assert not np.allclose(other.plan(0)[0][0], small.dataset.path(0)[0])


def test_generation_resumes_from_kept_chunks(small, tmp_path) -> None:
    opts = small.dataset_options
    chunks = sorted(small.parts.glob("chunk_*.npz"))
    assert len(chunks) == -(-opts.n_paths // opts.chunk_size)
    import shutil

    for c in chunks:
        shutil.copy(c, tmp_path / c.name)
    (tmp_path / chunks[1].name).unlink()
    calls: list[int] = []
    again = generate_dataset(opts, tmp_path, progress=calls.append)
    assert calls[0] == opts.n_paths - opts.chunk_size  # the kept chunks, reported first
    assert sum(calls) == opts.n_paths
    first = slice(0, int(small.dataset.offsets[opts.chunk_size]))
    np.testing.assert_array_equal(again.waypoints[first], small.dataset.waypoints[first])
    np.testing.assert_array_equal(again.path(opts.chunk_size)[[0, -1]],
                                  small.dataset.path(opts.chunk_size)[[0, -1]])


def test_stale_chunks_are_recomputed(small, tmp_path) -> None:
    import shutil

    opts = DatasetOptions(n_paths=20, seed=small.dataset_options.seed, chunk_size=20,
                          workers=1)
    shutil.copy(sorted(small.parts.glob("chunk_*.npz"))[0], tmp_path / "chunk_000000.npz")
    moved = DatasetOptions(n_paths=20, seed=opts.seed, chunk_size=20, workers=1, spacing=0.2)
    ds = generate_dataset(moved, tmp_path)  # other spacing: the kept chunk is stale
    gaps = np.linalg.norm(np.diff(ds.path(0), axis=0), axis=1)
    assert gaps.max() > small.dataset_options.spacing + 1e-6


@pytest.mark.parametrize("bad", [dict(n_paths=0), dict(workers=0), dict(spacing=0.01),
                                 dict(chunk_size=0)])
def test_bad_options_raise(bad, tmp_path) -> None:
    with pytest.raises(DatasetError):
        generate_dataset(DatasetOptions(**bad), tmp_path)
