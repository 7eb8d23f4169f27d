"""Solve the shipped ``simple`` problem (slide a cup across a table) in this process.

    python examples/solve_simple.py [--farm]

``--farm``: plan on an embedded worker farm (a coordinator and one worker process per core
on loopback) instead of in this process.
"""

from __future__ import annotations

import sys

from folifarm import SolveOptions, load_problem, solve


def main() -> int:
    problem = load_problem("simple")
    options = SolveOptions(seed=1, time_limit=2.0, wall_limit=60.0)
    result = solve(problem, "mtg-repmap", backend="farm" if "--farm" in sys.argv else "local",
                   options=options,
                   progress=lambda p: print(f"round {p.loop}: {p.n_tasks} tasks, "
                                            f"{p.n_failed} failed", flush=True))
    print(f"{problem.name}: {result.status.value} after {result.loops} rounds, "
          f"{len(result.steps)} steps, path length {result.path_length:.2f} rad, "
          f"{result.wall_seconds:.2f} s of planning")
    return 0 if result.success else 1


if __name__ == "__main__":  # the farm's worker processes are spawned: keep this guard
    sys.exit(main())
