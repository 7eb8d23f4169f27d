"""A plain-data summary of a built problem (what ``folifarm problems show`` prints)."""

from __future__ import annotations

from typing import Any

from folifarm.shared.problem import Problem


def problem_summary(problem: Problem, build_seconds: float, cached: bool) -> dict[str, Any]:
    """JSON-ready summary. ``build_seconds``: wall time of this load (small when cached);
    ``construction_seconds``: time the uncached construction took."""
    from folifarm.shared.robot import load_panda

    robot = load_panda()

    def endpoint(ep: Any) -> dict[str, Any]:
        fol = problem.foliations[ep.manifold.foliation]
        return {"manifold": {"foliation": fol.name, "index": ep.manifold.coparam,
                             "name": problem.manifold_name(ep.manifold)},
                "q": [round(float(x), 6) for x in ep.q]}

    return {
        "name": problem.name,
        "robot": problem.robot,
        "dof": robot.dof,
        "joint_names": robot.joint_names,
        "tool_frame": robot.tool_frame,
        "seed": problem.seed,
        "foliations": [{"name": f.name, "kind": f.kind.value, "n_manifolds": f.n_manifolds,
                        "n_coparams_generated": f.n_generated} for f in problem.foliations],
        "n_intersections": len(problem.intersections),
        "intersections_by_pair": problem.intersections_by_pair(),
        "start": endpoint(problem.start),
        "goal": endpoint(problem.goal),
        "obstacles": [o.name for o in problem.scene.obstacles],
        "supports": [s.name for s in problem.scene.supports],
        "build_seconds": round(build_seconds, 3),
        "construction_seconds": round(problem.build_seconds, 3),
        "cached": cached,
        "cache_key": problem.cache_key,
    }
