"""Compile (or load from numba's on-disk cache) the worker's kernels before it takes jobs.

The two-tier collision check (:mod:`folifarm.shared.sphere_kernel`) and the compiled
projection (:mod:`folifarm.workers.projection_kernel`) and the search tree's nearest-neighbour
scan (:mod:`folifarm.workers.tree`) are numba functions: their first call
in a process compiles them or loads them from the cache, which holds the GIL for up to
seconds. Done inside a job it would stall the worker's heartbeat thread and make the first
job slow, so a worker calls :func:`warm_up` once, before it announces itself. The scene is
a throw-away one: a box, a cylinder and a sphere around a held cup on a sliding grasp, so
that every obstacle kind, the held-object spheres and the projection are exercised.
"""

from __future__ import annotations

import numpy as np

from folifarm.shared.collision import PLANNING_CLEARANCE, ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.robot import Robot
from folifarm.shared.scene import scene_from_dict
from folifarm.shared.transforms import inverse, make_pose
from folifarm.workers.tree import Tree
from folifarm.workers.world import PlanningWorld

_SCENE = {"obstacles": [{"name": "table", "box": [1.2, 1.6, 0.05], "xyz": [0.4, 0.0, -0.025]},
                        {"name": "post", "cylinder": {"radius": 0.03, "length": 0.2},
                         "xyz": [0.3, 0.5, 0.1]},
                        {"name": "ball", "sphere": {"radius": 0.05}, "xyz": [-0.3, 0.4, 0.4]}],
          "supports": [{"name": "top", "top_of": "table"}],
          "object": {"radius": 0.035, "height": 0.1}}


def warm_up(robot: Robot, seed: int = 0) -> None:
    """Run every compiled kernel once on a few random configurations (a few ms once cached)."""
    # X_ObjectHand of a side grasp: approach along the object's +x, 5 cm above its base
    X_ObjectHand = make_pose([0.0, 0.0, 0.05], np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0],
                                                          [-1.0, 0.0, 0.0]]))
    constraint = ManifoldConstraint.for_grasp(X_ObjectHand, 0.1, slide_height=0.0,
                                              height_tolerance=0.02)
    world = PlanningWorld(robot, scene_from_dict(_SCENE),
                          ObjectState.held(inverse(X_ObjectHand)), constraint,
                          clearance=PLANNING_CLEARANCE)
    rng = np.random.default_rng(seed)
    Q = robot.random_configurations(rng, 8)
    for q in Q:
        world.is_valid(q)
    world.configurations_valid(Q)
    world.first_collision(Q)
    tree = Tree(Q[0])
    tree.nearest(Q[1])
    tree.remove_subtree(tree.add(Q[1], 0))
    if world.projector is not None:
        world.projector.project(Q[0])
