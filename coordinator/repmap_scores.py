"""Node scores, edge weights and edge probabilities of the FoliatedRepMap (paper Sec. IV-D,
SPEC §5), vectorised over a foliation's ``[n_coparams, n_components]`` count arrays.

MTG: ``s(n(i,θ,j)) = v⁺·C_robot[j] + Σ_θ' S[θ,θ'] (v⁻·C_valid + v⁺·(C_obj + C_const))[θ',j]``,
one matrix product ``S @ (…)`` per foliation; edge weight ``s_m + s_n``.

MDP: ``s⁺ = S @ C_valid``, ``s⁻ = C_robot + S @ (C_obj + C_const)`` (the valid samples of
failed tasks moved from ``s⁺`` to ``s⁻``, see :func:`mdp_node_scores`); edge probability,
with ``s⁺ = s⁺_m + s⁺_n`` and ``s⁻ = s⁻_m + s⁻_n`` (:class:`ProbabilityPrior`):

* ``PAPER`` (SPEC §5; the default): ``(1 + s⁺) / (1 + s⁺ + s⁻)``, or 0.5 where both are 0.
  It jumps from 0.5 (nothing counted) to ``1 / (1 + s⁻) ≈ 1`` for an edge that only a
  little similarity-weighted *negative* evidence reaches: informed initialisation's
  object-collision seeds, spread by similarity, make 3 159 edges of the hard ``crossing``
  more likely (up to p = 0.98) than untouched ones, and the first plan of ``mdp-repmap``
  takes two of them (p = 0.89);
* ``MONOTONE``: the paper's form, except that an edge with no positive evidence
  (``s⁺ = 0``) gets ``1 / (2 + s⁻)``: negative evidence alone never raises p above 0.5;
* ``BETA``: ``(1 + s⁺) / (2 + s⁺ + s⁻)``, the mean of a Beta(1, 1) prior updated by the
  counts, continuous everywhere; it also weakens positive evidence (a few valid samples
  give p ≈ 0.6–0.9 where the paper's form gives 1).

Neither alternative measured better (2026-12-20, ``crossing``, seeds 0-9, 2 s per task, 60
s cap, 2 workers; solved, median s with unsolved runs last, median loops): informed
``PAPER`` 8/10, 20.2 s, 9 loops; ``BETA`` 10/10, 32.0 s, 13.5; ``MONOTONE`` 7/10, 30.4 s,
14; uniform initialisation ``PAPER`` 9/10, 13.4 s, 6; ``BETA`` 8/10, 37.1 s, 17;
``MONOTONE`` 10/10, 28.4 s, 12.5 (no difference significant: Mann–Whitney p ≥ 0.18). So the
paper's form stays; the jump also draws the planner to the neighbourhood of what was
explored, which may be what it is good for.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

#: SPEC §5 (authors' values)
V_MINUS = 0.01
V_PLUS = 1.0


def similarity_sum(similarity: NDArray[np.float64], counts: NDArray) -> NDArray[np.float64]:
    """``similarity @ counts`` (``[n, n] @ [n, K]``) without BLAS: these products are small
    (≤ a few million multiply-adds), and a multi-threaded BLAS on a busy 2-core machine
    took 28 ms for one 99 × 99 @ 99 × 329 product that takes 0.6 ms here (0.1 ms
    single-threaded BLAS), which made ``plan()`` of the RepMap planners 5–10× slower."""
    return np.einsum("ij,jk->ik", similarity, np.asarray(counts, dtype=float))


@dataclass(frozen=True)
class MTGScoreOptions:
    """Penalties of the MTG node score: ``v_minus`` per valid sample (small, so that
    explored regions are not free), ``v_plus`` per invalid one."""

    v_minus: float = V_MINUS
    v_plus: float = V_PLUS


def mtg_node_scores(similarity: NDArray[np.float64], c_valid: NDArray[np.int64],
                    c_obj: NDArray[np.int64], c_const: NDArray[np.int64],
                    c_robot: NDArray[np.int64],
                    options: MTGScoreOptions = MTGScoreOptions()) -> NDArray[np.float64]:
    """MTG scores ``[n_coparams, K]`` of every node of one foliation."""
    local = options.v_minus * c_valid + options.v_plus * (c_obj + c_const)
    return options.v_plus * np.asarray(c_robot, float)[None, :] + similarity_sum(
        similarity, local)


def mdp_node_scores(similarity: NDArray[np.float64], c_valid: NDArray[np.int64],
                    c_obj: NDArray[np.int64], c_const: NDArray[np.int64],
                    c_robot: NDArray[np.int64], c_fail_valid: NDArray | None = None,
                    failed_valid_weight: float = 1.0
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(s⁺, s⁻)``, each ``[n_coparams, K]``, of every node of one foliation.

    ``c_fail_valid`` (``[n_coparams, K]``, a part of ``c_valid``): valid samples streamed by
    tasks that failed; they are taken out of ``s⁺`` and count ``failed_valid_weight`` each
    in ``s⁻`` (a departure from the paper's formula, which counts tags only: a timed-out
    search reports mostly valid samples, and counted as success they made the region it
    failed in look better than an untried one).
    """
    if c_fail_valid is None:
        good, bad = c_valid, c_obj + c_const
    else:
        good = np.maximum(c_valid - c_fail_valid, 0.0)
        bad = c_obj + c_const + failed_valid_weight * np.asarray(c_fail_valid, float)
    s_plus = similarity_sum(similarity, good)
    s_minus = np.asarray(c_robot, float)[None, :] + similarity_sum(similarity, bad)
    return s_plus, s_minus


class ProbabilityPrior(StrEnum):
    """How ``mdp-repmap`` turns the counts of an edge into its success probability (module
    docstring)."""

    PAPER = "paper"
    MONOTONE = "monotone"
    BETA = "beta"


def mtg_edge_weights(scores: NDArray[np.float64], edges: NDArray[np.int64]
                     ) -> NDArray[np.float64]:
    """Weights ``s_m + s_n`` of ``edges`` ``[E, 2]`` (node ids into the flat ``scores``)."""
    return scores[edges[:, 0]] + scores[edges[:, 1]]


def prior_count(plus: NDArray[np.float64], prior: ProbabilityPrior
                ) -> float | NDArray[np.float64]:
    """``a`` in ``p = (1 + s⁺) / (a + s⁺ + s⁻)`` (``plus``: ``s⁺`` of each edge): 1 for
    ``PAPER`` (whose 0.5 where ``s⁺ + s⁻ = 0`` the caller sets), 2 for ``BETA``, 2 where
    ``s⁺ = 0`` and 1 elsewhere for ``MONOTONE``; the one definition of the three formulas,
    used in probability space (:func:`mdp_edge_probabilities`) and in cost space
    (``MDPRepMapPlanner.edge_costs``)."""
    if prior is ProbabilityPrior.BETA:
        return 2.0
    if prior is ProbabilityPrior.MONOTONE:
        return np.where(plus == 0.0, 2.0, 1.0)
    return 1.0


def mdp_edge_probabilities(s_plus: NDArray[np.float64], s_minus: NDArray[np.float64],
                           edges: NDArray[np.int64],
                           prior: ProbabilityPrior = ProbabilityPrior.PAPER
                           ) -> NDArray[np.float64]:
    """Success probabilities of ``edges`` ``[E, 2]`` from flat ``s⁺``/``s⁻`` node arrays
    (``prior``: the formula, see the module docstring)."""
    plus = s_plus[edges[:, 0]] + s_plus[edges[:, 1]]
    minus = s_minus[edges[:, 0]] + s_minus[edges[:, 1]]
    p = (1.0 + plus) / (prior_count(plus, prior) + plus + minus)
    if prior is ProbabilityPrior.PAPER:
        p = np.where(plus + minus == 0.0, 0.5, p)
    return p
