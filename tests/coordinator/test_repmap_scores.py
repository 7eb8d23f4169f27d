"""SPEC §5 formulas on a hand-computed example: two grasps, three components."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.coordinator.repmap_scores import (
    MTGScoreOptions,
    ProbabilityPrior,
    mdp_edge_probabilities,
    mdp_node_scores,
    mtg_edge_weights,
    mtg_node_scores,
)

S = np.array([[1.0, 0.5], [0.5, 1.0]])
C_VALID = np.array([[10, 0, 2], [0, 4, 0]])
C_OBJ = np.array([[0, 1, 0], [3, 0, 0]])
C_CONST = np.array([[0, 0, 1], [0, 2, 0]])
C_ROBOT = np.array([5, 0, 1])


def test_mtg_scores_by_hand() -> None:
    s = mtg_node_scores(S, C_VALID, C_OBJ, C_CONST, C_ROBOT)
    # node (grasp 0, component 0): 1.0*5 + 1.0*(0.01*10 + 0) + 0.5*(0.01*0 + 3) = 6.6
    assert s[0, 0] == pytest.approx(6.6)
    # node (grasp 1, component 1): 0 + 0.5*(0.01*0 + 1) + 1.0*(0.01*4 + 2) = 2.54
    assert s[1, 1] == pytest.approx(2.54)
    # node (grasp 0, component 2): 1 + 1.0*(0.02 + 1) + 0.5*0 = 2.02
    assert s[0, 2] == pytest.approx(2.02)
    custom = mtg_node_scores(S, C_VALID, C_OBJ, C_CONST, C_ROBOT, MTGScoreOptions(0.0, 2.0))
    assert custom[0, 0] == pytest.approx(2 * 5 + 0.5 * 2 * 3)
    flat = s.reshape(-1)
    edges = np.array([[0, 1], [1, 4]])
    np.testing.assert_allclose(mtg_edge_weights(flat, edges),
                               [s[0, 0] + s[0, 1], s[0, 1] + s[1, 1]])


def test_mdp_scores_and_probabilities_by_hand() -> None:
    s_plus, s_minus = mdp_node_scores(S, C_VALID, C_OBJ, C_CONST, C_ROBOT)
    assert s_plus[0, 0] == pytest.approx(10.0)       # 1*10 + 0.5*0
    assert s_plus[1, 1] == pytest.approx(4.0)        # 0.5*0 + 1*4
    assert s_minus[0, 0] == pytest.approx(5 + 1.5)   # C_robot + 0.5*3
    assert s_minus[1, 1] == pytest.approx(0 + 0.5 * 1 + 2)
    flat_p, flat_m = s_plus.reshape(-1), s_minus.reshape(-1)
    edges = np.array([[0, 4]])
    p = mdp_edge_probabilities(flat_p, flat_m, edges)
    expected = (1 + 10 + 4) / (1 + 10 + 4 + 6.5 + 2.5)
    assert p[0] == pytest.approx(expected)
    # untouched nodes give 0.5
    zero = np.zeros(4)
    assert mdp_edge_probabilities(zero, zero, np.array([[0, 1]]))[0] == 0.5


def test_failure_spreads_to_similar_not_dissimilar() -> None:
    S3 = np.array([[1.0, 0.8, 0.0], [0.8, 1.0, 0.0], [0.0, 0.0, 1.0]])
    z = np.zeros((3, 2), dtype=np.int64)
    obj = z.copy()
    obj[0, 1] = 10  # object collisions sampled in grasp 0, component 1
    s = mtg_node_scores(S3, z, obj, z, np.zeros(2, np.int64))
    assert s[0, 1] > s[1, 1] > 0.0
    assert s[2, 1] == 0.0 and np.all(s[:, 0] == 0.0)
    _, s_minus = mdp_node_scores(S3, z, obj, z, np.zeros(2, np.int64))
    p = mdp_edge_probabilities(np.zeros(6), s_minus.reshape(-1), np.array([[1, 3], [4, 5]]))
    assert p[0] < 0.5 and p[1] == 0.5


def test_the_beta_prior_by_hand_and_negative_evidence_never_raises_p() -> None:
    """BETA: ``(1 + s⁺) / (2 + s⁺ + s⁻)``: 0.5 untouched like the paper's form, but a little
    negative evidence lowers p (the paper's form jumps to ``1 / (1 + s⁻)`` ≈ 1)."""
    edges = np.array([[0, 1]])
    zero = np.zeros(2)
    beta = ProbabilityPrior.BETA
    assert mdp_edge_probabilities(zero, zero, edges, beta)[0] == 0.5
    s_plus, s_minus = np.array([10.0, 4.0]), np.array([6.5, 2.5])
    assert mdp_edge_probabilities(s_plus, s_minus, edges, beta)[0] == pytest.approx(
        (1 + 14) / (2 + 14 + 9))
    tiny = np.array([0.05, 0.0])
    assert mdp_edge_probabilities(zero, tiny, edges)[0] > 0.9  # the paper's jump
    assert mdp_edge_probabilities(zero, tiny, edges, beta)[0] < 0.5
    # monotone: more negative evidence, lower p; more positive, higher p
    minus = np.linspace(0.0, 5.0, 11)
    p = [mdp_edge_probabilities(zero, np.array([m, 0.0]), edges, beta)[0] for m in minus]
    assert np.all(np.diff(p) < 0)
    p = [mdp_edge_probabilities(np.array([m, 0.0]), zero, edges, beta)[0] for m in minus]
    assert np.all(np.diff(p) > 0) and p[-1] < 1.0


def test_the_monotone_prior_is_the_papers_form_except_without_positive_evidence() -> None:
    edges = np.array([[0, 1]])
    zero = np.zeros(2)
    mono = ProbabilityPrior.MONOTONE
    assert mdp_edge_probabilities(zero, zero, edges, mono)[0] == 0.5
    assert mdp_edge_probabilities(zero, np.array([0.05, 0.0]), edges, mono)[0] == (
        pytest.approx(1 / 2.05))
    assert mdp_edge_probabilities(zero, np.array([3.0, 0.0]), edges, mono)[0] == (
        pytest.approx(1 / 5))
    s_plus, s_minus = np.array([10.0, 4.0]), np.array([6.5, 2.5])
    for sp in (s_plus, np.array([0.01, 0.0])):
        np.testing.assert_allclose(mdp_edge_probabilities(sp, s_minus, edges, mono),
                                   mdp_edge_probabilities(sp, s_minus, edges))
    minus = np.linspace(0.0, 5.0, 11)
    p = [mdp_edge_probabilities(zero, np.array([m, 0.0]), edges, mono)[0] for m in minus]
    assert np.all(np.diff(p) < 0) and p[0] == 0.5
