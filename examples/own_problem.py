"""A problem of your own, described in Python instead of a file (the same fields as a
problem file: docs/problem-format.md): carry the cup across a table, past a box standing
between the start and the goal, without re-grasping it.

    python examples/own_problem.py
"""

from __future__ import annotations

import sys

from folifarm import SolveOptions, Solver

PROBLEM = {
    "name": "past-the-box",
    "description": "Slide the cup 0.4 m across a table, around a box, no re-grasp.",
    "robot": "panda",
    "scene": {
        "obstacles": [
            {"name": "table", "box": [1.2, 1.6, 0.05], "xyz": [0.4, 0.0, -0.025]},
            {"name": "box", "box": [0.08, 0.08, 0.06], "xyz": [0.72, 0.0, 0.03]},
        ],
        "supports": [{"name": "table_top", "top_of": "table"}],
        "object": {"name": "cup", "radius": 0.035, "height": 0.10},
    },
    "foliations": [
        {"name": "start_placement", "kind": "placement", "support": "table_top",
         "poses": [{"xy": [0.5, -0.2], "yaw": 0.0}]},
        {"name": "slide", "kind": "grasp",
         "grasps": {"count": 24, "heights": [0.07], "pitches_deg": [0.0],
                    "yaw_range_deg": [60.0, 300.0]},
         "constraint": {"tilt_tolerance": 0.1, "slide_on": "table_top",
                        "height_tolerance": 0.005}},
        {"name": "goal_placement", "kind": "placement", "support": "table_top",
         "poses": [{"xy": [0.5, 0.2], "yaw": 0.0}]},
    ],
    "intersect": [["start_placement", "slide"], ["slide", "goal_placement"]],
    "start": {"foliation": "start_placement", "index": 0, "q": "home"},
    "goal": {"foliation": "goal_placement", "index": 0, "q": "home"},
}


def main() -> int:
    with Solver(backend="local", options=SolveOptions(seed=0, wall_limit=90.0)) as solver:
        problem = solver.problem(PROBLEM)  # built (grasps, IK, intersections), cached on disk
        print(f"{problem.name}: {len(problem.foliations)} foliations, "
              f"{len(problem.intersections)} intersections")
        for planner in ("mtg", "mtg-repmap"):
            result = solver.solve(problem, planner)
            print(f"  {planner}: {result.status.value}, {result.loops} rounds, "
                  f"{result.wall_seconds:.2f} s")
            if not result.success:
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
