"""Informed initialisation of the RepMap counts from the scene (SPEC §7; paper Sec. V-D,
Table I).

The paper predicts each distribution's collision score from point clouds; here the scene
is known, so the estimate is direct: draw ``samples_per_component`` configurations from
every roadmap component's Gaussian, check them against the scene, and seed the counts with
what they hit — arm vs environment into ``C_robot[j]`` (shared by all manifolds), the
object (held at the grasp, or standing at the placement) into ``C_obj[i, θ, j]`` for a
spread of ``coparams_per_foliation`` co-parameters per foliation (similarity carries it to
the others). Components inside obstacles then score worse (MTG) / less likely (MDP) before
the first motion-planning call.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from folifarm.coordinator.foliated_repmap import FoliatedRepMap
from folifarm.shared.collision import PLANNING_CLEARANCE, CollisionWorld, ObjectState
from folifarm.shared.problem import ManifoldRef
from folifarm.shared.robot import load_robot
from folifarm.shared.tags import SampleTag


@dataclass(frozen=True)
class InformedInitOptions:
    samples_per_component: int = 4
    coparams_per_foliation: int = 6
    clearance: float = PLANNING_CLEARANCE
    seed: int = 0


@dataclass(frozen=True)
class InformedInitReport:
    """What was seeded: samples checked and hits per group, and the time it took (s)."""

    n_checked: int
    robot_hits: int
    object_hits: int
    seconds: float


def informed_init(repmap: FoliatedRepMap, options: InformedInitOptions = InformedInitOptions()
                  ) -> InformedInitReport:
    """Seed ``repmap``'s counts from collision checks of component samples (in place)."""
    t0 = time.perf_counter()
    problem = repmap.problem
    robot = load_robot(problem.robot)
    rng = np.random.default_rng(options.seed)
    comps = repmap.roadmap.components
    K, s = comps.n_components, options.samples_per_component
    L = comps.covariance_cholesky()
    z = rng.standard_normal((K, s, comps.dof))
    Q = comps.means[:, None, :] + np.einsum("kij,ksj->ksi", L, z)
    Q = np.clip(Q, robot.lower, robot.upper).reshape(-1, comps.dof)
    labels = np.repeat(np.arange(K), s)
    env = CollisionWorld(robot, problem.scene, ObjectState(), options.clearance)
    robot_free = np.array([not env.robot_in_collision(q) for q in Q])
    hit = ~robot_free
    repmap.add_counts(ManifoldRef(0, 0), labels[hit],
                      np.full(int(hit.sum()), SampleTag.ROBOT_ENV_COLLISION, np.uint8))
    object_hits = 0
    n_checked = len(Q)
    free_Q, free_labels = Q[robot_free], labels[robot_free]
    for i, fol in enumerate(problem.foliations):
        n = fol.n_manifolds
        picks = np.unique(np.linspace(0, n - 1, min(n, options.coparams_per_foliation)
                                      ).round().astype(int))
        for t in picks:
            ref = ManifoldRef(i, int(t))
            world = CollisionWorld(robot, problem.scene, problem.object_state(ref),
                                   options.clearance)
            obj = np.array([world.object_in_collision(q) for q in free_Q], dtype=bool)
            n_checked += len(free_Q)
            object_hits += int(obj.sum())
            repmap.add_counts(ref, free_labels[obj],
                              np.full(int(obj.sum()), SampleTag.OBJECT_COLLISION, np.uint8))
    return InformedInitReport(n_checked, int(hit.sum()), object_hits,
                              time.perf_counter() - t0)
