"""Planning tasks of the motion benchmark, drawn from the shipped problems.

* ``slide``: inside one sliding grasp manifold of ``simple``, from the grasp configuration
  of its intersection with one placement to that with another (free table); of the IK
  solutions at the two placements, the closest pair in joint space **in the same shoulder
  branch** (sign of joint 2, see :func:`shoulder_branch`); a placement pair without such a
  pair of IK solutions gives no task.
* ``slide-obstacle``: the same in ``simple-obstacles`` (a pillar between start and goal) and
  in ``crossing-small`` between two cells whose straight cup path crosses a wall.
* ``placement``: unconstrained, inside a placement manifold (the cup standing as an
  obstacle), between the pre-grasp configurations of two intersections.

The shoulder-branch rule keeps tasks solvable: the Panda reaches a grasp either with
joint 2 forward (q2 > 0) or with the shoulder flipped (q1 and q3 turned by about π, q2 < 0),
and with the cup held upright at table height the two families do not connect in
practice — in the earlier benchmark run (seed 0, 30 tasks) none of the three planners
solved any of the three cross-branch sliding tasks within 2 s, nor did ``folifarm`` in
30 s offline, while every same-branch task was solved by at least one planner. The same
tasks go to every planner.

Only tasks whose start and goal are valid in the benchmark's planning world (its clearance)
are kept, so every planner gets well-posed tasks.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.collision import ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.problem import FoliationKind, Intersection, ManifoldRef, Problem
from folifarm.shared.robot import load_robot
from folifarm.workers.world import PlanningWorld

FAMILIES = ("slide", "slide-obstacle", "placement")
# Share of the tasks per family (the obstacle share is at least a third).
SHARES = {"slide": 0.4, "slide-obstacle": 0.4, "placement": 0.2}


@dataclass(frozen=True)
class MotionTask:
    """One task: plan inside ``manifold`` of ``problem`` from ``q_start`` to ``q_goal``."""

    family: str
    problem: str
    manifold: ManifoldRef
    object_state: ObjectState
    constraint: ManifoldConstraint | None
    q_start: NDArray[np.float64]
    q_goal: NDArray[np.float64]

    @property
    def label(self) -> str:
        return f"{self.family}:{self.problem}:{self.manifold.foliation}/{self.manifold.coparam}"


def _crosses_wall(problem: Problem, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    """Whether the straight xy path of the cup from ``a`` to ``b`` (object poses) meets a
    box obstacle other than the support, inflated by the cup radius."""
    radius = problem.scene.object.footprint_radius
    pts = np.linspace(a[:2, 3], b[:2, 3], 60)
    for o in problem.scene.obstacles:
        if o.shape.kind != "box" or o.name == "table":
            continue
        local = (pts - o.X_WorldShape[:2, 3]) @ o.X_WorldShape[:2, :2]
        half = np.asarray(o.shape.size[:2]) / 2 + radius
        if np.any(np.all(np.abs(local) <= half, axis=1)):
            return True
    return False


TASK_SELECTION = (
    "sliding tasks: of the IK solutions at the two placements, the closest pair in joint "
    "space with the same shoulder branch (sign of joint 2); cross-branch pairs (not "
    "connected in practice on the upright-cup manifold) are not drawn. Same tasks, "
    "collision and constraint checks for every planner.")


def shoulder_branch(q: NDArray[np.float64]) -> bool:
    """The Panda's shoulder branch of ``q``: ``True`` for joint 2 ≥ 0 (upper arm leaning
    forward), ``False`` for the flipped shoulder (q2 < 0, q1 and q3 turned by about π)."""
    return bool(q[1] >= 0.0)


def _pairs(problem: Problem, kind: FoliationKind
           ) -> dict[ManifoldRef, list[Intersection]]:
    """Intersections grouped by their manifold of the given kind."""
    out: dict[ManifoldRef, list[Intersection]] = defaultdict(list)
    for it in problem.intersections:
        out[it.grasp if kind is FoliationKind.GRASP else it.placement].append(it)
    return out


def candidate_tasks(problem: Problem, family: str, rng: np.random.Generator,
                    per_manifold: int = 2) -> list[MotionTask]:
    """Tasks of ``family`` in ``problem`` (a few per manifold, in random order)."""
    out: list[MotionTask] = []
    if family == "placement":
        groups = _pairs(problem, FoliationKind.PLACEMENT)
    else:
        groups = _pairs(problem, FoliationKind.GRASP)
    for ref, its in groups.items():
        if len(its) < 2:
            continue
        state, constraint = problem.object_state(ref), problem.constraint(ref)
        for _ in range(per_manifold):
            i, j = rng.choice(len(its), size=2, replace=False)
            a, b = its[i], its[j]
            if family == "placement":
                if a.grasp == b.grasp:
                    continue
                q_a, q_b = a.q_placement, b.q_placement
            else:
                if a.placement == b.placement:
                    continue
                pa, pb = problem.coparam(a.placement), problem.coparam(b.placement)
                if problem.name == "crossing-small" and not _crosses_wall(problem, pa, pb):
                    continue
                # Of the IK solutions at these two placements, the closest pair in the same
                # shoulder branch: ends in different branches are not connected in practice.
                ends_a = [x.q_grasp for x in its if x.placement == a.placement]
                ends_b = [x.q_grasp for x in its if x.placement == b.placement]
                same = [(x, y) for x in ends_a for y in ends_b
                        if shoulder_branch(x) == shoulder_branch(y)]
                if not same:
                    continue
                q_a, q_b = min(same, key=lambda xy: float(np.linalg.norm(xy[0] - xy[1])))
            out.append(MotionTask(family, problem.name, ref, state, constraint,
                                  np.array(q_a), np.array(q_b)))
    order = rng.permutation(len(out))
    return [out[k] for k in order]


def world_for(problem: Problem, task: MotionTask, clearance: float,
              broadphase: bool = True) -> PlanningWorld:
    return PlanningWorld(load_robot(problem.robot), problem.scene, task.object_state,
                         task.constraint, clearance=clearance, broadphase=broadphase)


def build_tasks(problems: dict[str, Problem], n: int, seed: int, clearance: float,
                training_per_family: int = 0
                ) -> tuple[list[MotionTask], list[MotionTask]]:
    """``n`` benchmark tasks in the proportions of :data:`SHARES`, and
    ``training_per_family`` further tasks of each family (disjoint from them), all valid at
    both ends in a planning world of ``clearance`` (m)."""
    rng = np.random.default_rng(seed)
    sources = {"slide": ["simple"], "slide-obstacle": ["simple-obstacles", "crossing-small"],
               "placement": ["simple-obstacles", "crossing-small"]}
    counts = {f: int(round(SHARES[f] * n)) for f in FAMILIES}
    counts["slide"] += n - sum(counts.values())
    tasks: list[MotionTask] = []
    training: list[MotionTask] = []
    for family in FAMILIES:
        pools = [candidate_tasks(problems[name], family, rng) for name in sources[family]]
        shortest = min(len(pool) for pool in pools)
        merged = [t for group in zip(*pools, strict=False) for t in group]
        merged += [t for pool in pools for t in pool[shortest:]]
        picked: list[MotionTask] = []
        for t in merged:
            if len(picked) == counts[family] + training_per_family:
                break
            w = world_for(problems[t.problem], t, clearance)
            if w.is_valid(t.q_start) and w.is_valid(t.q_goal):
                picked.append(t)
        training += picked[:training_per_family]
        tasks += picked[training_per_family:]
    return tasks, training
