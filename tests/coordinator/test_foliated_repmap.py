"""FoliatedRepMap over a problem: node ids, edges, counts (SPEC §3.4–3.5, §5)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from folifarm.coordinator.foliated_repmap import FoliatedRepMap, RepMapError
from folifarm.shared.problem import (
    Endpoint,
    Foliation,
    FoliationKind,
    Intersection,
    ManifoldRef,
    Problem,
)
from folifarm.shared.robot_presets import panda as panda_preset
from folifarm.shared.scene import scene_from_dict
from folifarm.shared.similarity import similarity_matrix
from folifarm.shared.tags import SampleTag
from folifarm.shared.transforms import make_pose
from folifarm.workers.dataset import EMPTY_SCENE


def reference_component(roadmap, q: np.ndarray) -> int:
    """Component of ``q`` by a per-component scipy loop (independent of the lookup)."""
    c = roadmap.components
    return int(np.argmax([c.log_prior[k] + multivariate_normal.logpdf(q, c.means[k],
                                                                      c.covariances[k])
                          for k in range(c.n_components)]))


def hand_made_problem(roadmap) -> Problem:
    """Placements (2), grasps (3), goal placements (1); intersections at component means."""
    m = roadmap.components.means
    poses = [np.stack([make_pose((0.4 + 0.1 * k, 0.0, 0.0)) for k in range(n)])
             for n in (2, 3, 1)]
    kinds = (FoliationKind.PLACEMENT, FoliationKind.GRASP, FoliationKind.PLACEMENT)
    fols = tuple(Foliation(f"f{i}", kinds[i], P, similarity_matrix(P))
                 for i, P in enumerate(poses))
    # (placement ref, grasp ref, motion): a 2-configuration motion and single configurations
    its = (Intersection(ManifoldRef(0, 1), ManifoldRef(1, 2), np.stack([m[0], m[1]])),
           Intersection(ManifoldRef(0, 0), ManifoldRef(1, 0), m[2][None]),
           Intersection(ManifoldRef(2, 0), ManifoldRef(1, 2), np.stack([m[3], m[3], m[4]])),
           Intersection(ManifoldRef(2, 0), ManifoldRef(1, 1), m[1][None]))
    return Problem("hand-made", panda_preset(), scene_from_dict(EMPTY_SCENE), fols, its,
                   Endpoint(ManifoldRef(0, 0), m[5]), Endpoint(ManifoldRef(2, 0), m[6]))


def test_hand_made_problem_nodes_and_edges(small) -> None:
    rm = small.built.roadmap
    K, E = rm.n_components, rm.graph.n_edges
    prob = hand_made_problem(rm)
    fr = FoliatedRepMap(prob, rm)
    assert fr.n_manifolds == 6
    assert fr.n_nodes == 6 * K
    assert fr.n_intra_edges == 6 * E
    assert fr.n_inter_edges == 4 and fr.n_edges == 6 * E + 4
    # node ids: foliation blocks of n_coparams*K, manifold blocks of K, then the component
    j = [reference_component(rm, it.motion[e]) for it in prob.intersections for e in (0, -1)]
    expect = np.array([[1 * K + j[0], 2 * K + 2 * K + j[1]],
                       [0 * K + j[2], 2 * K + 0 * K + j[3]],
                       [5 * K + j[4], 2 * K + 2 * K + j[5]],
                       [5 * K + j[6], 2 * K + 1 * K + j[7]]])
    np.testing.assert_array_equal(fr.inter_edges, expect)
    assert j[2] == j[3] and j[6] == j[7]  # a single configuration: one component
    assert fr.start_node == reference_component(rm, prob.start.q)
    assert fr.goal_node == 5 * K + reference_component(rm, prob.goal.q)
    # node ids round-trip
    f, t, c = fr.node_parts(np.arange(fr.n_nodes))
    np.testing.assert_array_equal(fr.node_id(f, t, c), np.arange(fr.n_nodes))
    assert f.tolist() == [0] * 2 * K + [1] * 3 * K + [2] * K
    # the same roadmap edges in every manifold
    ref = ManifoldRef(1, 2)
    np.testing.assert_array_equal(fr.intra_edges(ref), 4 * K + rm.graph.edges)
    with pytest.raises(RepMapError):
        fr.node_id(1, 3, 0)
    with pytest.raises(RepMapError):
        fr.node_id(0, 0, K)


def test_feedback_counts_follow_the_tags(small, held_out) -> None:
    rm = small.built.roadmap
    fr = FoliatedRepMap(hand_made_problem(rm), rm)
    rng = np.random.default_rng(3)
    Q = held_out[:200]
    tags = rng.integers(0, 4, len(Q)).astype(np.uint8)
    ref = ManifoldRef(1, 1)
    comps = fr.add_feedback(ref, Q, tags)
    fr.add_feedback(ManifoldRef(0, 0), Q[:10], np.zeros(10, np.uint8))
    # independent per-sample loop
    K = rm.n_components
    valid, obj, const, robot = (np.zeros(K, int) for _ in range(4))
    for q, tag in zip(Q, tags, strict=True):
        k = reference_component(rm, q)
        {SampleTag.VALID: valid, SampleTag.OBJECT_COLLISION: obj,
         SampleTag.CONSTRAINT_VIOLATION: const,
         SampleTag.ROBOT_ENV_COLLISION: robot}[SampleTag(int(tag))][k] += 1
    np.testing.assert_array_equal(comps, rm.lookup(Q))
    np.testing.assert_array_equal(fr.c_valid[1][1], valid)
    np.testing.assert_array_equal(fr.c_obj[1][1], obj)
    np.testing.assert_array_equal(fr.c_const[1][1], const)
    assert fr.c_valid[1][[0, 2]].sum() == 0 and fr.c_obj[0].sum() == 0
    np.testing.assert_array_equal(fr.c_valid[0][0], np.bincount(rm.lookup(Q[:10]), minlength=K))
    robot_from_first = robot.copy()
    np.testing.assert_array_equal(fr.c_robot, robot_from_first)
    assert fr.c_valid[1].shape == (3, K) and fr.c_robot.shape == (K,)
    assert sum(fr.total_counts().values()) == 210
    # similarity-weighted sums of SPEC §5 are one product per foliation
    s_valid = fr.similarity[1] @ fr.c_valid[1]
    np.testing.assert_allclose(s_valid[0], fr.similarity[1][0, 1] * valid)
    fr.reset_counts()
    assert sum(fr.total_counts().values()) == 0
    with pytest.raises(RepMapError):
        fr.add_counts(ref, np.array([0, 1]), np.array([0], np.uint8))
    with pytest.raises(RepMapError):
        fr.add_counts(ref, np.array([0]), np.array([7], np.uint8))
    with pytest.raises(RepMapError):
        fr.add_counts(ManifoldRef(2, 1), np.array([0]), np.array([0], np.uint8))


@pytest.mark.slow  # the small roadmap (~15-20 s), crossing-small's construction when not cached
def test_crossing_problem_nodes_and_edges(small, built_problems) -> None:
    # crossing-small: the same foliations, cells and intersection kinds as crossing, fewer
    # of them (what is counted here scales, it does not change)
    prob = built_problems("crossing-small")
    rm = small.built.roadmap
    fr = FoliatedRepMap(prob, rm)
    K, E = rm.n_components, rm.graph.n_edges
    n_manifolds = sum(len(f.coparams) for f in prob.foliations)
    assert fr.n_nodes == n_manifolds * K
    assert fr.n_intra_edges == n_manifolds * E
    assert fr.n_inter_edges == len(prob.intersections) > 0
    sizes = [len(f.coparams) for f in prob.foliations]
    first = np.concatenate([[0], np.cumsum(sizes)])
    for e, it in zip(fr.inter_edges[::25], prob.intersections[::25], strict=True):
        a = (first[it.placement.foliation] + it.placement.coparam) * K + reference_component(
            rm, it.motion[0])
        b = (first[it.grasp.foliation] + it.grasp.coparam) * K + reference_component(
            rm, it.motion[-1])
        assert e.tolist() == [a, b]
