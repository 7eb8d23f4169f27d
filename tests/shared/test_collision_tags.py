"""Collision world: one tag per hand-made configuration."""

from __future__ import annotations

import numpy as np

from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.robot import home_configuration, load_panda
from folifarm.shared.scene import scene_from_dict
from folifarm.shared.tags import SampleTag
from folifarm.shared.transforms import inverse, make_pose

SCENE = {"obstacles": [{"name": "table", "box": [1.2, 1.6, 0.05], "xyz": [0.4, 0.0, -0.025]},
                       {"name": "post", "box": [0.05, 0.05, 0.6], "xyz": [0.0, 0.45, 0.3]}],
         "supports": [{"name": "top", "top_of": "table"}],
         "object": {"radius": 0.035, "height": 0.1}}


def test_home_is_valid_and_arm_in_table_is_robot_env() -> None:
    robot = load_panda()
    world = CollisionWorld(robot, scene_from_dict(SCENE))
    assert world.classify(home_configuration()) is SampleTag.VALID
    q_down = np.array([0.0, 1.7, 0.0, -0.5, 0.0, 1.0, 0.0])  # reaches below the table top
    assert world.classify(q_down) is SampleTag.ROBOT_ENV_COLLISION
    assert any("env/table" in pair for pair in world.colliding_pairs(q_down))


def test_out_of_limits_is_robot_env() -> None:
    world = CollisionWorld(load_panda(), scene_from_dict(SCENE))
    q = home_configuration()
    q[0] = 3.5
    assert world.classify(q) is SampleTag.ROBOT_ENV_COLLISION


def test_self_collision_is_robot_env() -> None:
    robot = load_panda()
    world = CollisionWorld(robot, scene_from_dict({**SCENE, "obstacles": [], "supports": []}))
    q = np.array([0.0, 0.0, 0.0, -3.0, 0.0, 0.2, 0.0])  # wrist folded onto the upper arm
    assert world.classify(q) is SampleTag.ROBOT_ENV_COLLISION
    assert world.colliding_pairs(q)


def test_held_object_hitting_the_post_is_object_collision() -> None:
    robot = load_panda()
    scene = scene_from_dict(SCENE)
    q = home_configuration()
    X_WorldTool = robot.fk(q)
    # hold the cup 0.3 m out along the hand's y axis, where nothing but the cup can be
    X_ToolObject = make_pose((0.0, 0.3, 0.0))
    X_WorldObject = X_WorldTool @ X_ToolObject
    post = np.eye(4)
    post[:3, 3] = X_WorldObject[:3, 3]
    raw = dict(SCENE)
    raw["obstacles"] = [SCENE["obstacles"][0], {"name": "post", "box": [0.05, 0.05, 0.05],
                                               "pose": post.tolist()}]
    world = CollisionWorld(robot, scene_from_dict(raw), ObjectState.held(X_ToolObject))
    assert world.classify(q) is SampleTag.OBJECT_COLLISION
    free = CollisionWorld(robot, scene, ObjectState.held(X_ToolObject))
    assert free.classify(q) is SampleTag.VALID
    # the support the cup slides on can be ignored
    X_low = inverse(X_WorldTool) @ make_pose((X_WorldTool[0, 3], X_WorldTool[1, 3], -0.01))
    assert CollisionWorld(robot, scene, ObjectState.held(X_low)).classify(q) \
        is SampleTag.OBJECT_COLLISION
    assert CollisionWorld(robot, scene, ObjectState.held(X_low, ("table",))).classify(q) \
        is SampleTag.VALID


def test_standing_object_hit_by_the_hand() -> None:
    robot = load_panda()
    scene = scene_from_dict(SCENE)
    q = home_configuration()
    X_cup = make_pose(robot.fk(q)[:3, 3] - np.array([0.0, 0.0, 0.05]))
    world = CollisionWorld(robot, scene, ObjectState.standing(X_cup))
    assert world.classify(q) is SampleTag.OBJECT_COLLISION
    contact_ok = CollisionWorld(robot, scene, ObjectState.standing(X_cup, allow_hand_contact=True))
    assert contact_ok.classify(q) is SampleTag.VALID


def test_clearance_margin_makes_near_misses_collide() -> None:
    robot = load_panda()
    q = home_configuration()
    X_WorldTool = robot.fk(q)
    # a 2 cm cube 4 cm beyond the tool point along the approach axis: ~2 cm from the fingertips
    centre = X_WorldTool[:3, 3] + 0.04 * X_WorldTool[:3, 2]
    raw = {"obstacles": [{"name": "cube", "box": [0.02, 0.02, 0.02], "xyz": centre.tolist()}],
           "supports": [], "object": {"radius": 0.035, "height": 0.1}}
    scene = scene_from_dict(raw)
    assert CollisionWorld(robot, scene, clearance=0.0).classify(q) is SampleTag.VALID
    assert CollisionWorld(robot, scene, clearance=0.05).classify(q) \
        is SampleTag.ROBOT_ENV_COLLISION
