"""The shipped Panda roadmap (package data): thresholds of issue 4, sound components."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import chi2

from folifarm.cli import main
from folifarm.coordinator.roadmap import default_roadmap_path, load_default_roadmap
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.robot import load_panda
from folifarm.shared.scene import scene_from_dict
from folifarm.workers.dataset import EMPTY_SCENE


@pytest.fixture(scope="module")
def world() -> CollisionWorld:
    return CollisionWorld(load_panda(), scene_from_dict(EMPTY_SCENE), ObjectState())


def test_shipped_roadmap_meets_the_thresholds(capsys) -> None:
    assert main(["roadmap", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["robot"] == "panda" and info["dof"] == 7
    assert info["n_components"] >= 200
    assert info["n_paths"] >= 5000
    assert info["largest_connected_fraction"] >= 0.95
    assert 0 < info["file_bytes"] <= 20_000_000
    assert info["path"] == str(default_roadmap_path())
    for key in ("n_edges", "n_waypoints", "build_seconds"):
        assert info[key] > 0


def test_shipped_metadata_describes_the_panda() -> None:
    rm = load_default_roadmap()
    robot = load_panda()
    assert rm.metadata.joint_names == tuple(robot.joint_names)
    np.testing.assert_array_equal(rm.metadata.lower, robot.lower)
    np.testing.assert_array_equal(rm.metadata.upper, robot.upper)
    assert len(rm.path_offsets) == rm.metadata.n_paths + 1
    assert len(rm.labels) == rm.metadata.n_waypoints


def test_shipped_component_means_are_self_collision_free(world) -> None:
    means = load_default_roadmap().components.means
    free = np.array([world.is_free(m) for m in means])
    assert free.all(), f"means in self collision: {np.flatnonzero(~free).tolist()}"


def test_shipped_roadmap_covers_random_valid_configurations(world) -> None:
    """95 % of random self-collision-free configurations lie within the 7-D equivalent of
    "3 sigma" of their component: the radius holding 99.73 % of a Gaussian's mass."""
    rm = load_default_roadmap()
    robot = load_panda()
    Q = robot.random_configurations(np.random.default_rng(7), 700)
    Q = Q[np.array([world.is_free(q) for q in Q])][:500]
    r = rm.components.mahalanobis(Q, rm.lookup(Q))
    assert np.mean(r <= np.sqrt(chi2.ppf(0.9973, rm.dof))) >= 0.95
    assert np.mean(r / np.sqrt(rm.dof) <= 3.0) >= 0.99
