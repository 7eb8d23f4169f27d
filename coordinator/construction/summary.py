"""A plain-data summary of a built problem (what ``folifarm problems show`` prints)."""

from __future__ import annotations

from typing import Any

import numpy as np

from folifarm.shared.problem import Foliation, FoliationKind, Problem
from folifarm.shared.scene import ManipulatedObject, MeshGeometry


def object_summary(obj: ManipulatedObject) -> dict[str, Any]:
    """The object's ``kind`` and its scene entry (sizes in m); a mesh's counts instead of its
    arrays: ``vertices``, ``faces``, ``hull_vertices`` (its collision shape), ``height``,
    ``footprint_radius`` (m) and ``digest`` (the first 16 hex digits of its content's)."""
    g = obj.geometry
    if not isinstance(g, MeshGeometry):
        return {"kind": obj.kind.value, **obj.to_dict()}
    return {"kind": obj.kind.value, "name": obj.name, "vertices": len(g.vertices),
            "faces": len(g.faces), "hull_vertices": len(g.hull_vertices),
            "height": round(g.height, 6), "footprint_radius": round(g.footprint_radius, 6),
            "digest": g.digest[:16]}


def problem_summary(problem: Problem, build_seconds: float, cached: bool) -> dict[str, Any]:
    """JSON-ready summary. ``build_seconds``: wall time of this load (small when cached);
    ``construction_seconds``: time the uncached construction took. Placement foliations
    list their ``placements`` (object base ``xyz`` in the world frame, m, and ``yaw_rad``)
    with the ``support_height`` (world z of the support's top, m); grasp foliations their
    constraint; ``fixed_joints``: the robot's locked joints (the fingers' opening, m);
    ``object``: its ``kind`` (``cylinder``, ``box``, ``mesh``) and its scene entry (sizes in m;
see :func:`object_summary`)."""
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
        "robot": problem.robot.name,
        "robot_digest": problem.robot.digest,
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
        "object": object_summary(problem.scene.object),
        "support_heights": {s.name: round(s.height, 6) for s in problem.scene.supports},
        "fixed_joints": dict(robot.fixed_joints),
        "build_seconds": round(build_seconds, 3),
        "construction_seconds": round(problem.build_seconds, 3),
        "cached": cached,
        "cache_key": problem.cache_key,
    }
