"""One tag per configuration, cheap constraint first; dense edge checks."""

from __future__ import annotations

import numpy as np

from folifarm.shared.collision import ObjectState
from folifarm.shared.scene import scene_from_dict
from folifarm.shared.tags import SampleTag
from folifarm.workers.world import NO_OBJECT, PlanningWorld, bisection_order

from .conftest import CUP, TABLE

# Hand-made configurations (rad): the hand pushed into the table; the arm folded onto itself.
Q_HAND_IN_TABLE = np.array([0.0, 1.7, 0.0, -0.2, 0.0, 1.0, 0.785])
Q_SELF_COLLISION = np.array([0.0, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0])
# A low block behind the start placement of the cup: it hits the held cup, not the hand.
BLOCK = {"name": "block", "box": [0.04, 0.04, 0.02], "xyz": [0.545, 0.22, 0.01]}


def world_for(task, obstacles=None, constraint=True):
    scene = task.scene if obstacles is None else scene_from_dict(
        {"obstacles": obstacles, "supports": [], "object": CUP})
    return PlanningWorld(task.robot, scene, task.object_state,
                         task.constraint if constraint else None, clearance=0.003)


def tipped(q, angle=0.2):
    out = q.copy()
    out[6] += angle  # joint 7 turns about the horizontal approach axis: tilts the cup
    return out


def test_tags_of_hand_made_configurations(slide_task):
    w = world_for(slide_task)
    assert w.classify(slide_task.q_start) is SampleTag.VALID
    assert w.classify(tipped(slide_task.q_start)) is SampleTag.CONSTRAINT_VIOLATION
    free = world_for(slide_task, constraint=False)
    assert free.classify(Q_HAND_IN_TABLE) is SampleTag.ROBOT_ENV_COLLISION
    assert free.classify(Q_SELF_COLLISION) is SampleTag.ROBOT_ENV_COLLISION
    out = slide_task.q_start.copy()
    out[0] = slide_task.robot.upper[0] + 0.1
    assert w.classify(out) is SampleTag.ROBOT_ENV_COLLISION
    blocked = world_for(slide_task, [TABLE, BLOCK])
    assert blocked.classify(slide_task.q_start) is SampleTag.OBJECT_COLLISION


def test_constraint_is_checked_before_collisions(slide_task):
    blocked = world_for(slide_task, [TABLE, BLOCK])
    before = blocked.collision_checks
    assert blocked.classify(tipped(slide_task.q_start)) is SampleTag.CONSTRAINT_VIOLATION
    assert blocked.collision_checks == before  # no collision query was needed


def test_without_constraint_never_constraint_violation(slide_task):
    free = world_for(slide_task, constraint=False)
    assert free.classify(tipped(slide_task.q_start)) is SampleTag.VALID
    assert free.project(tipped(slide_task.q_start))[1]


def test_standing_object_collides_with_the_arm(slide_task):
    robot = slide_task.robot
    X_WorldCup = robot.fk(Q_HAND_IN_TABLE)  # the cup stands where the hand is
    X_WorldCup[:3, :3] = np.eye(3)
    scene = scene_from_dict({"obstacles": [], "supports": [], "object": CUP})
    w = PlanningWorld(robot, scene, ObjectState.standing(X_WorldCup))
    assert w.classify(Q_HAND_IN_TABLE) is SampleTag.OBJECT_COLLISION


def test_edge_check_finds_an_obstacle_between_valid_ends(pillar_task):
    w = world_for(pillar_task)
    a, b = pillar_task.q_start, pillar_task.q_goal
    assert w.is_valid(a) and w.is_valid(b)
    assert not w.edge_valid(a, b)  # straight through the pillar (or off the manifold)
    assert not w.path_valid(np.array([a, b]))
    assert w.path_valid(np.array([a]))


def test_bisection_order_covers_every_interior_point_once():
    for n in (1, 2, 3, 8, 13):
        t = bisection_order(n)
        assert sorted(np.round(t * n).astype(int).tolist()) == list(range(1, n))
    assert bisection_order(8)[0] == 0.5


def test_collision_tag_and_batched_edge_checks_agree_with_classify(pillar_task):
    """The planner's fast paths give the same answers as :meth:`classify`, point by point:
    ``collision_tag`` on projected configurations and the batched interior checks of
    ``edge_valid`` on segments (free and blocked ones)."""
    w = world_for(pillar_task)
    rng = np.random.default_rng(7)
    projected = []
    for _ in range(200):
        q, ok = w.project(pillar_task.q_start + rng.normal(0.0, 0.4, 7))
        if ok:
            projected.append(q)
            assert w.collision_tag(q) is w.classify(q)
    tags = {w.classify(q) for q in projected}
    assert SampleTag.VALID in tags and len(tags) >= 2
    valid = [q for q in projected if w.classify(q) is SampleTag.VALID]
    outcomes = set()
    for a, b in zip(valid[:-1], valid[1:], strict=True):
        d = b - a
        n = int(np.ceil(np.linalg.norm(d) / w.resolution))
        expected = all(w.classify(a + t * d) is SampleTag.VALID for t in bisection_order(n))
        assert w.edge_valid(a, b) is expected
        outcomes.add(expected)
    assert outcomes == {True, False}


def test_the_cached_bisection_order_is_read_only() -> None:
    import pytest

    from folifarm.workers.world import bisection_order

    order = bisection_order(8)
    assert order[0] == 0.5
    with pytest.raises(ValueError):
        order[0] = 0.0


def test_first_collision_agrees_with_collision_tag_row_by_row(pillar_task):
    """The batched free-arm tagging (one broadphase call, Coal in order) stops at the row
    and with the tag that :meth:`collision_tag` gives row by row, two-tier and Coal alone."""
    scene = pillar_task.scene
    rng = np.random.default_rng(11)
    for broadphase in (True, False):
        w = PlanningWorld(pillar_task.robot, scene, NO_OBJECT, None, clearance=0.003,
                          broadphase=broadphase)
        stops = set()
        for _ in range(40):
            Q = pillar_task.robot.random_configurations(rng, 12)
            tags = [w.collision_tag(q) for q in Q]
            k = next((i for i, t in enumerate(tags) if t is not SampleTag.VALID), len(Q))
            before = w.collision_checks
            assert w.first_collision(Q) == (k, tags[k] if k < len(Q) else SampleTag.VALID)
            assert w.collision_checks - before == min(k + 1, len(Q))
            stops.add(k == len(Q))
        assert stops == {True, False}
