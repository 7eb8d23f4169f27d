"""Hand-made scenes for the worker tests: a table, an optional pillar, a side-grasped cup.

Frames: the Panda's base is the world frame, standing on the table top (z = 0). The cup's
frame is the centre of its base; the side grasp puts the tool origin on the cup axis 5 cm
above the base, tool z horizontal toward the axis, tool y horizontal (tangent).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray

from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.ik import solve_ik
from folifarm.shared.robot import Robot, load_panda
from folifarm.shared.scene import Scene, scene_from_dict
from folifarm.shared.transforms import make_pose

TABLE = {"name": "table", "box": [1.2, 1.4, 0.04], "xyz": [0.3, 0.0, -0.02]}
PILLAR = {"name": "pillar", "box": [0.06, 0.06, 0.4], "xyz": [0.5, 0.0, 0.2]}
CUP = {"name": "cup", "radius": 0.037, "height": 0.106}
START_XY = (0.5, 0.22)
GOAL_XY = (0.5, -0.22)


def side_grasp(height: float = 0.05) -> NDArray[np.float64]:
    """``X_ObjectHand``: approach along the object's +x, fingers closing along its y."""
    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    return make_pose([0.0, 0.0, height], R)


def placement(xy: tuple[float, float]) -> NDArray[np.float64]:
    return make_pose([xy[0], xy[1], 0.0])


def make_scene(pillar: bool) -> Scene:
    obstacles = [TABLE, PILLAR] if pillar else [TABLE]
    return scene_from_dict({"obstacles": obstacles, "supports": [],
                            "object": CUP})


@dataclass(frozen=True)
class SlideTask:
    """A sliding task: the cup held by ``X_ObjectHand`` from ``q_start`` to ``q_goal``."""

    robot: Robot
    scene: Scene
    object_state: ObjectState
    constraint: ManifoldConstraint
    q_start: NDArray[np.float64]
    q_goal: NDArray[np.float64]


def grasp_configuration(robot: Robot, world: CollisionWorld, xy: tuple[float, float],
                        seed: int) -> NDArray[np.float64]:
    X = placement(xy) @ side_grasp()
    sols = solve_ik(robot, X, np.random.default_rng(seed), accept=world.is_free,
                    q_seed=np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785]))
    assert sols, f"no IK solution at {xy}"
    return sols[0]


def make_slide_task(pillar: bool) -> SlideTask:
    robot = load_panda()
    scene = make_scene(pillar)
    state = ObjectState.held(np.linalg.inv(side_grasp()), ignore_obstacles=("table",))
    constraint = ManifoldConstraint.for_grasp(side_grasp(), 0.1, slide_height=0.0,
                                              height_tolerance=0.005)
    world = CollisionWorld(robot, scene, state, clearance=0.003)
    return SlideTask(robot, scene, state, constraint,
                     grasp_configuration(robot, world, START_XY, 1),
                     grasp_configuration(robot, world, GOAL_XY, 2))


@pytest.fixture(scope="session")
def robot() -> Robot:
    return load_panda()


@pytest.fixture(scope="session")
def slide_task() -> SlideTask:
    return make_slide_task(pillar=False)


@pytest.fixture(scope="session")
def pillar_task() -> SlideTask:
    return make_slide_task(pillar=True)
