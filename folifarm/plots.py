"""Pictures a person would rather look at than read: the scene from above with its
placements and, for a plan, the paths of the tool and the object (top view and side view).

Matplotlib with the Agg backend (no display needed); everything in world-frame metres.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.problem import FoliationKind, Problem
from folifarm.shared.robot import load_robot
from folifarm.shared.scene import ManipulatedObject, Scene, footprint_polygon

_KIND_COLOURS = {"placement": "tab:blue", "grasp": "tab:orange", "intersection": "tab:green"}


def _axes(n: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, n, figsize=(6.5 * n, 6))
    return plt, fig, np.atleast_1d(axes)


def _draw_scene_top(ax, scene: Scene) -> None:
    from matplotlib.patches import Circle, Polygon

    for o in scene.obstacles:
        X = o.X_WorldShape
        s = o.shape
        if s.kind == "box":
            hx, hy, _ = np.asarray(s.size) / 2
            corners = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]])
            xy = (corners @ X[:3, :3].T + X[:3, 3])[:, :2]
            ax.add_patch(Polygon(xy, closed=True, fc="0.85", ec="0.4", lw=1, zorder=1))
        elif s.kind in ("cylinder", "sphere"):
            ax.add_patch(Circle(X[:2, 3], s.radius, fc="0.75", ec="0.3", zorder=2))
        ax.annotate(o.name, X[:2, 3], fontsize=7, color="0.3", ha="center", zorder=5)
    ax.plot([0], [0], marker="s", color="k", ms=8, zorder=6)
    ax.annotate("robot base", (0, 0), xytext=(0.02, 0.02), fontsize=7)


def _footprint(obj: ManipulatedObject, X_WorldObject: NDArray[np.float64], **style: Any):
    """The top-view patch of the standing object at ``X_WorldObject``: a circle of the
    cylinder's radius, or the outline of the box or of a mesh's convex hull (its collision
    shape) turned by the placement's yaw (m, world xy)."""
    from matplotlib.patches import Circle, Polygon

    s = obj.shape
    if s.kind not in ("box", "convex"):
        return Circle(X_WorldObject[:2, 3], s.radius, **style)
    outline = footprint_polygon(obj)
    corners = np.column_stack([outline, np.zeros(len(outline))])
    return Polygon((corners @ X_WorldObject[:3, :3].T + X_WorldObject[:3, 3])[:, :2],
                   closed=True, **style)


def _finish(ax, title: str) -> None:
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)


def plot_problem(problem: Problem, path: Path | str) -> Path:
    """Top view of the scene, every placement (start and goal marked) and the approach
    direction of each kept grasp at the start placement."""
    return _plot_problem(problem, path,
                         f"{problem.name}: scene, placements, grasp approaches (top view)")


def plot_unsolved(problem: Problem, summary: dict[str, Any], path: Path | str) -> Path:
    """What a failed solve can show (it has no plan): the problem's top view as
    :func:`plot_problem` draws it, plus the tool positions of the start and goal
    configurations, titled with the status and the reason."""
    why = summary.get("message") or summary.get("status", "")
    title = (f"{problem.name} with {summary.get('planner', '?')}: NOT SOLVED "
             f"({summary.get('status')}, {summary.get('loops')} loops)\n{why}")
    return _plot_problem(problem, path, title, tool_ends=True)


def _plot_problem(problem: Problem, path: Path | str, title: str,
                  tool_ends: bool = False) -> Path:
    plt, fig, (ax,) = _axes(1)
    _draw_scene_top(ax, problem.scene)
    if tool_ends:
        robot = load_robot(problem.robot)
        for ep, colour, label in ((problem.start, "tab:green", "start tool position"),
                                  (problem.goal, "tab:red", "goal tool position")):
            xy = robot.fk(ep.q)[:2, 3]
            ax.plot([xy[0]], [xy[1]], marker="x", ms=10, mew=2, color=colour, zorder=7,
                    ls="none", label=label)
    obj = problem.scene.object
    r = obj.footprint_radius
    for fol in problem.foliations:
        if fol.kind is FoliationKind.PLACEMENT:
            for k, X in enumerate(fol.coparams):
                ax.add_patch(_footprint(obj, X, fc="none", ec="tab:blue", lw=1, zorder=3))
                ax.annotate(f"{fol.name}[{k}]", X[:2, 3] + r, fontsize=6, color="tab:blue")
    for ep, colour, label in ((problem.start, "tab:green", "start"),
                              (problem.goal, "tab:red", "goal")):
        X = problem.coparam(ep.manifold)
        ax.add_patch(_footprint(obj, X, fc=colour, alpha=0.5, zorder=4, label=label))
    X_start = problem.coparam(problem.start.manifold)
    for fol in problem.foliations:
        if fol.kind is FoliationKind.GRASP:
            P = X_start[:3, :3] @ fol.coparams[:, :3, 3].T  # hand positions around the cup
            D = X_start[:3, :3] @ fol.coparams[:, :3, 2].T  # approach axes
            ax.quiver(X_start[0, 3] + P[0] - 0.06 * D[0], X_start[1, 3] + P[1] - 0.06 * D[1],
                      D[0], D[1], angles="xy", scale_units="xy", scale=25, width=0.002,
                      color="tab:orange", alpha=0.6, zorder=4)
    ax.legend(loc="upper right", fontsize=8)
    ax.autoscale_view()
    _finish(ax, title)
    out = Path(path)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out


def plot_plan(problem: Problem, plan: dict[str, Any], path: Path | str) -> Path:
    """Top and side views of the tool path of a plan, coloured by step kind, over the
    scene; the object's path while held is dashed."""
    from matplotlib.patches import Rectangle

    from folifarm.shared.transforms import inverse

    robot = load_robot(problem.robot)
    plt, fig, (top, side) = _axes(2)
    _draw_scene_top(top, problem.scene)
    for o in problem.scene.obstacles:
        if o.shape.kind == "box":
            X, (sx, _, sz) = o.X_WorldShape, o.shape.size
            side.add_patch(Rectangle((X[0, 3] - sx / 2, X[2, 3] - sz / 2), sx, sz, fc="0.85",
                                     ec="0.4", zorder=1))
    seen: set[str] = set()
    for step in plan["tasks"]:
        Q = np.asarray(step["path"])
        tool = np.array([robot.fk(q)[:3, 3] for q in Q])
        kind = step["kind"]
        label = kind if kind not in seen else None
        seen.add(kind)
        for ax, (a, b) in ((top, (0, 1)), (side, (0, 2))):
            ax.plot(tool[:, a], tool[:, b], color=_KIND_COLOURS[kind], lw=1.5, label=label)
        if kind == "grasp":
            X_ToolObject = inverse(np.asarray(step["X_ObjectHand"]))
            obj = np.array([(robot.fk(q) @ X_ToolObject)[:3, 3] for q in Q])
            for ax, (a, b) in ((top, (0, 1)), (side, (0, 2))):
                ax.plot(obj[:, a], obj[:, b], "--", color="tab:purple", lw=1,
                        label="object (held)" if ax is top and "obj" not in seen else None)
            seen.add("obj")
    top.legend(fontsize=8)
    _finish(top, f"{plan['problem']} with {plan['planner']}: tool path (top view)")
    side.set_xlabel("x (m)")
    side.set_ylabel("z (m)")
    side.set_aspect("equal")
    side.grid(alpha=0.3)
    side.set_title("side view")
    side.autoscale_view()
    out = Path(path)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out
