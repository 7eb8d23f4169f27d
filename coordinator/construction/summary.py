"""A plain-data summary of a built problem (what ``folifarm problems show`` prints)."""

from __future__ import annotations

from typing import Any

import numpy as np

from folifarm.shared.problem import Foliation, FoliationKind, Problem


def problem_summary(problem: Problem, build_seconds: float, cached: bool) -> dict[str, Any]:
    """JSON-ready summary. ``build_seconds``: wall time of this load (small when cached);
    ``construction_seconds``: time the uncached construction took. Placement foliations
    list their ``placements`` (object base ``xyz`` in the world frame, m, and ``yaw_rad``)
    with the ``support_height`` (world z of the support's top, m); grasp foliations their
    constraint; ``fixed_joints``: the robot's locked joints (the fingers' opening, m);
    ``object``: its ``kind`` (``cylinder``, ``box``) and its scene entry (sizes in m)."""
    from folifarm.shared.robot import load_robot

    robot = load_robot(problem.robot)

    def endpoint(ep: Any) -> dict[str, Any]:
        fol = problem.foliations[ep.manifold.foliation]
        return {"manifold": {"foliation": fol.name, "index": ep.manifold.coparam,
                             "name": problem.manifold_name(ep.manifold)},
                "q": [round(float(x), 6) for x in ep.q]}

    def foliation(f: Foliation) -> dict[str, Any]:
        out: dict[str, Any] = {"name": f.name, "kind": f.kind.value,
                               "n_manifolds": f.n_manifolds,
                               "n_coparams_generated": f.n_generated}
        if f.kind is FoliationKind.PLACEMENT:
            sup = next((s for s in problem.scene.supports if s.name == f.support), None)
            out["support"] = f.support
            out["support_height"] = None if sup is None else round(sup.height, 6)
            out["placements"] = [
                {"index": k, "xyz": [round(float(v), 6) for v in X[:3, 3]],
                 "yaw_rad": round(float(np.arctan2(X[1, 0], X[0, 0])), 6)}
                for k, X in enumerate(f.coparams)]
        elif f.constraint is not None:
            c = f.constraint
            out["constraint"] = {"tilt_tolerance_rad": c.tilt_tolerance,
                                 "slide_support": c.slide_support,
                                 "slide_height": c.slide_height,
                                 "height_tolerance": c.height_tolerance,
                                 "yaw_tolerance_rad": c.yaw_tolerance}
        return out

    return {
        "name": problem.name,
        "robot": problem.robot,
        "dof": robot.dof,
        "joint_names": robot.joint_names,
        "tool_frame": robot.tool_frame,
        "seed": problem.seed,
        "foliations": [foliation(f) for f in problem.foliations],
        "n_intersections": len(problem.intersections),
        "intersections_by_pair": problem.intersections_by_pair(),
        "start": endpoint(problem.start),
        "goal": endpoint(problem.goal),
        "obstacles": [o.name for o in problem.scene.obstacles],
        "supports": [s.name for s in problem.scene.supports],
        "object": {"kind": problem.scene.object.kind.value, **problem.scene.object.to_dict()},
        "support_heights": {s.name: round(s.height, 6) for s in problem.scene.supports},
        "fixed_joints": dict(robot.fixed_joints),
        "build_seconds": round(build_seconds, 3),
        "construction_seconds": round(problem.build_seconds, 3),
        "cached": cached,
        "cache_key": problem.cache_key,
    }
