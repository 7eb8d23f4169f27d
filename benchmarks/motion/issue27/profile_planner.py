"""cProfile of the uniform folifarm planner on the ``bench motion --tasks 24 --seed 7`` tasks.

Usage: ``python benchmarks/motion/issue27/profile_planner.py [tottime|cumulative]``. Prints
per task (family, solved, planning seconds, configurations checked, of them reaching Coal),
then the 40 heaviest functions. One task planned first, outside the profile, loads the
compiled kernels.
"""

from __future__ import annotations

import cProfile
import pstats
import sys

import numpy as np

from folifarm.bench.motion import PROBLEMS, TRAINING_PER_FAMILY
from folifarm.bench.motion_tasks import build_tasks
from folifarm.coordinator.construction import load_problem
from folifarm.shared.collision import PLANNING_CLEARANCE
from folifarm.shared.robot import load_panda
from folifarm.workers.planner import MotionPlanner, PlannerOptions

SEED = 7


def main() -> None:
    problems = {n: load_problem(n) for n in PROBLEMS}
    tasks, _ = build_tasks(problems, 24, SEED, PLANNING_CLEARANCE, TRAINING_PER_FAMILY)
    planners = []
    for k, t in enumerate(tasks):
        p = problems[t.problem]
        opts = PlannerOptions(rho=0.0, time_limit=2.0, clearance=PLANNING_CLEARANCE,
                              seed=SEED + k)
        planners.append((t, MotionPlanner(load_panda(p.finger_opening), p.scene,
                                          t.object_state, t.constraint, opts)))
    t0, p0 = planners[0]
    p0.plan(t0.q_start, t0.q_goal)
    p0.reset(p0.options)
    p0.world.collision_checks = 0
    if p0.world.two_tier is not None:
        p0.world.two_tier.coal_configurations = 0
    prof = cProfile.Profile()
    rows = []
    prof.enable()
    for t, pl in planners:
        r = pl.plan(t.q_start, t.q_goal)
        rows.append((t.family, r.solved, r.planning_seconds, pl.world.collision_checks,
                     pl.world.coal_checks))
    prof.disable()
    for row in rows:
        print(row)
    print("median", np.median([r[2] for r in rows]), "total", sum(r[2] for r in rows))
    key = sys.argv[1] if len(sys.argv) > 1 else "tottime"
    pstats.Stats(prof).sort_stats(key).print_stats(40)


if __name__ == "__main__":
    main()
