"""A small Panda roadmap shared by the roadmap tests (seeded; ~15 s to plan its dataset,
which later runs of the same code read back).

The dataset is generated with the real robot model, collision checker and OMPL in a
two-process pool; the mixture is fitted with scikit-learn on the waypoints.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from folifarm.coordinator.roadmap import RoadmapBuild, RoadmapOptions, build_roadmap
from folifarm.coordinator.roadmap_gmm import GmmOptions
from folifarm.shared.robot import Robot, load_panda
from folifarm.workers.dataset import DatasetOptions, PathDataset, generate_dataset

SMALL_PATHS = 300
SMALL_COMPONENTS = 16


@dataclass(frozen=True)
class SmallRoadmap:
    robot: Robot
    dataset: PathDataset
    dataset_options: DatasetOptions
    parts: Path
    built: RoadmapBuild


@pytest.fixture(scope="session")
def small(kept_folder) -> SmallRoadmap:
    """Kept across runs (``kept_folder``: named by a digest of the code that makes them,
    this file included): the dataset's chunks, so a run resumes from them instead of
    planning the 300 paths again, and the fitted roadmap (pickled, per scikit-learn and
    numpy version). ``test_roadmap_dataset.py`` generates chunks from scratch itself and
    ``test_roadmap_cli.py`` builds a roadmap end to end."""
    import contextlib
    import os
    import pickle

    import sklearn

    robot = load_panda()
    parts = kept_folder("roadmap-small-parts", "workers/dataset.py")
    # one pool process: chunks run in order, so the OMPL random stream (one per process) and
    # hence the dataset are the same on every run
    opts = DatasetOptions(n_paths=SMALL_PATHS, seed=11, workers=1, chunk_size=20)
    dataset = generate_dataset(opts, parts)
    fitted = kept_folder("roadmap-small-fit", "tests/coordinator/conftest.py",
                         "coordinator/roadmap.py", "workers/dataset.py") / (
        f"build-sklearn{sklearn.__version__}-numpy{np.__version__}.pickle")
    built = None
    if fitted.is_file():
        with contextlib.suppress(Exception):
            built = pickle.loads(fitted.read_bytes())
    if not isinstance(built, RoadmapBuild):
        built = build_roadmap(
            dataset.waypoints, dataset.offsets, robot=robot.name,
            joint_names=robot.joint_names, lower=robot.lower, upper=robot.upper,
            options=RoadmapOptions(GmmOptions(max_components=SMALL_COMPONENTS,
                                              subsample=4000, max_iter=60), seed=5),
            dataset_seed=opts.seed, dataset_seconds=dataset.seconds)
        tmp = fitted.with_name(f".{fitted.name}.{os.getpid()}.tmp")
        tmp.write_bytes(pickle.dumps(built))
        os.replace(tmp, fitted)
    return SmallRoadmap(robot, dataset, opts, parts, built)


@pytest.fixture(scope="session")
def held_out(small: SmallRoadmap) -> np.ndarray:
    """500 random self-collision-free configurations drawn independently of the dataset."""
    from folifarm.shared.collision import CollisionWorld, ObjectState
    from folifarm.shared.scene import scene_from_dict
    from folifarm.workers.dataset import EMPTY_SCENE

    world = CollisionWorld(small.robot, scene_from_dict(EMPTY_SCENE), ObjectState())
    rng = np.random.default_rng(2024)
    Q = small.robot.random_configurations(rng, 700)
    free = np.array([world.is_free(q) for q in Q])
    return Q[free][:500]
