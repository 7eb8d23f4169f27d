"""CBiRRT: valid, continuous, dense-valid paths; typed failures; cancellation; determinism.

Paths are re-checked independently of the planner with a fresh :class:`CollisionWorld`
(no clearance) and the :class:`ManifoldConstraint` itself, by linear interpolation every
0.005 rad.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.motion_result import MotionStatus
from folifarm.shared.scene import scene_from_dict
from folifarm.shared.tags import SampleTag
from folifarm.workers.planner import MotionPlanner, PlannerOptions, SampleLog

from .conftest import CUP, TABLE, placement

DENSE = 0.005
WALL = {"name": "wall", "box": [1.4, 0.04, 0.12], "xyz": [0.8, 0.0, 0.06]}


def assert_dense_valid(task, path, step_size):
    """Independent re-check: continuity, limits, collisions and constraint."""
    robot = task.robot
    assert np.all(np.isfinite(path))
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps.max() <= step_size + 1e-9
    world = CollisionWorld(robot, task.scene, task.object_state, clearance=0.0)
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / DENSE)), 1)
        for t in np.linspace(0.0, 1.0, n + 1):
            q = a + t * (b - a)
            assert robot.within_limits(q)
            assert world.classify(q) is SampleTag.VALID
            if task.constraint is not None:
                assert task.constraint.satisfied_at(robot.fk(q))


def planner_for(task, **kw):
    return MotionPlanner(task.robot, task.scene, task.object_state, task.constraint,
                         PlannerOptions(**kw))


@pytest.mark.parametrize("name", ["slide_task", "pillar_task"])
def test_sliding_paths_are_continuous_and_dense_valid(request, name):
    task = request.getfixturevalue(name)
    for seed in (0, 1):
        r = planner_for(task, seed=seed, time_limit=20.0).plan(task.q_start, task.q_goal)
        assert r.status is MotionStatus.SOLVED, r.message
        np.testing.assert_array_equal(r.path[0], task.q_start)
        np.testing.assert_array_equal(r.path[-1], task.q_goal)
        assert r.path_length == pytest.approx(
            np.linalg.norm(np.diff(r.path, axis=0), axis=1).sum())
        assert_dense_valid(task, r.path, 0.1)


def test_unconstrained_mode_on_a_placement_manifold(pillar_task):
    """The free arm around the pillar with the cup standing at the start placement."""
    t = pillar_task
    robot = t.robot
    standing = ObjectState.standing(placement((0.35, 0.3)))
    q_a = np.array([-0.6, 0.4, 0.0, -2.0, 0.0, 2.4, 0.785])
    q_b = np.array([0.6, 0.4, 0.0, -2.0, 0.0, 2.4, 0.785])
    free = type(t)(robot, t.scene, standing, None, q_a, q_b)
    p = planner_for(free, seed=3, step_size=0.2, time_limit=20.0)
    assert p.world.projector is None
    r = p.plan(q_a, q_b)
    assert r.status is MotionStatus.SOLVED, r.message
    assert_dense_valid(free, r.path, 0.2)
    assert not np.any(r.tags == SampleTag.CONSTRAINT_VIOLATION)


def test_free_arm_samples_are_tagged_right_and_steps_are_the_sequential_ones(pillar_task):
    """The free arm's batched straight steps: every logged sample carries the tag a fresh
    Coal world gives it, and the steps are those of repeated :meth:`Search._step`."""
    t = pillar_task
    standing = ObjectState.standing(placement((0.35, 0.3)))
    q_a = np.array([-0.6, 0.4, 0.0, -2.0, 0.0, 2.4, 0.785])
    q_b = np.array([0.6, 0.4, 0.0, -2.0, 0.0, 2.4, 0.785])
    free = type(t)(t.robot, t.scene, standing, None, q_a, q_b)
    p = planner_for(free, seed=5, time_limit=20.0)
    r = p.plan(q_a, q_b)
    assert r.status is MotionStatus.SOLVED, r.message
    world = CollisionWorld(t.robot, t.scene, standing, clearance=0.003)
    tags = {SampleTag(x) for x in r.tags}
    assert SampleTag.VALID in tags and len(tags) >= 2  # some steps were stopped
    for k in np.random.default_rng(1).choice(r.n_samples, size=80, replace=False):
        assert world.classify(r.samples[k]) is SampleTag(r.tags[k])
    s = p.search(SampleLog(7), time.perf_counter() + 10.0)
    line, q = s._line(q_a, q_b), q_a
    for row in line:
        d = q_b - q
        q, _ = s._step(q, d, float(np.linalg.norm(d)), None)
        np.testing.assert_allclose(row, q, atol=1e-12)
    assert np.linalg.norm(q_b - line[-1]) <= p.options.step_size < np.linalg.norm(
        q_b - line[-2])


def test_samples_and_tags_are_recorded_and_correct(pillar_task):
    t = pillar_task
    r = planner_for(t, seed=4, time_limit=20.0).plan(t.q_start, t.q_goal)
    assert r.samples.dtype == np.float64 and r.samples.shape == (r.n_samples, 7)
    assert r.tags.dtype == np.uint8 and r.n_samples >= r.iterations
    # re-tag a sample of them with fresh models at the planner's clearance
    world = CollisionWorld(t.robot, t.scene, t.object_state, clearance=0.003)
    for k in np.random.default_rng(0).choice(r.n_samples, size=60, replace=False):
        q, tag = r.samples[k], SampleTag(r.tags[k])
        if tag is SampleTag.CONSTRAINT_VIOLATION:
            continue  # projection failed: the sample itself is kept
        assert t.constraint.satisfied_at(t.robot.fk(q))
        assert world.classify(q) is tag


def test_same_seed_same_path(pillar_task):
    t = pillar_task
    a = planner_for(t, seed=7, time_limit=20.0).plan(t.q_start, t.q_goal)
    b = planner_for(t, seed=7, time_limit=20.0).plan(t.q_start, t.q_goal)
    assert a.solved and b.solved
    np.testing.assert_array_equal(a.path, b.path)
    np.testing.assert_array_equal(a.tags, b.tags)


def test_biased_sampling_solves_with_gaussians_around_a_solution(pillar_task):
    t = pillar_task
    first = planner_for(t, seed=1, time_limit=20.0).plan(t.q_start, t.q_goal)
    assert first.solved
    chunks = np.array_split(first.path, 4)
    gaussians = [(c.mean(axis=0), np.cov(c.T) + 1e-3 * np.eye(7)) for c in chunks if len(c) > 8]
    r = planner_for(t, seed=2, rho=0.8, time_limit=20.0).plan(t.q_start, t.q_goal, gaussians)
    assert r.solved
    assert_dense_valid(t, r.path, 0.1)


def walled_task(task):
    """A wall across the whole table between start and goal: no sliding path exists."""
    scene = scene_from_dict({"obstacles": [TABLE, WALL], "supports": [], "object": CUP})
    return type(task)(task.robot, scene, task.object_state, task.constraint, task.q_start,
                      task.q_goal)


@pytest.mark.usefixtures("compiled_kernels")  # a first call's kernel loading is no search
def test_timeout_returns_the_samples(slide_task):
    """Under a 2-core CPU hog, a first planning call in the process spent 3.5 s of its
    0.3 s limit loading the compiled kernels (1 iteration, 2 samples): hence the warm-up."""
    t = walled_task(slide_task)
    r = planner_for(t, seed=0, time_limit=0.3).plan(t.q_start, t.q_goal)
    assert r.status is MotionStatus.TIMEOUT
    assert r.path.shape == (0, 7) and r.path_length == 0.0
    assert r.n_samples > 10 and len(set(r.tags.tolist())) >= 2
    assert r.planning_seconds < 0.3 + 0.05


def test_event_cancels_within_50_ms(slide_task):
    """An event set from another thread stops the search within 50 ms of the planning
    thread's own time. Both ends are read on that thread's CPU clock, so the bound is on
    the planner's work between two cancel checks, not on how much of a loaded machine the
    scheduler gave it; the event is set once the planner has run 0.3 s (past its set-up)."""
    t = walled_task(slide_task)
    p = planner_for(t, seed=0, time_limit=60.0)
    event = threading.Event()
    planner_clock = time.pthread_getcpuclockid(threading.get_ident())
    start = time.clock_gettime(planner_clock)
    set_at: list[float] = []

    def cancel_later() -> None:
        while time.clock_gettime(planner_clock) < start + 0.3:
            time.sleep(0.005)
        set_at.append(time.clock_gettime(planner_clock))
        event.set()

    thread = threading.Thread(target=cancel_later)
    thread.start()
    r = p.plan(t.q_start, t.q_goal, cancel=event)
    returned = time.thread_time()  # this thread's CPU clock, the one read as planner_clock
    thread.join()
    assert r.status is MotionStatus.CANCELLED
    assert returned - set_at[0] < 0.05
    assert r.n_samples > 0


def test_callable_cancel(slide_task):
    t = slide_task
    r = planner_for(t).plan(t.q_start, t.q_goal, cancel=lambda: True)
    assert r.status is MotionStatus.CANCELLED


@pytest.mark.parametrize("which", ["start", "goal"])
@pytest.mark.parametrize("bad", ["nan", "inf", "short", "tipped", "collision", "limits"])
def test_bad_endpoints_give_a_typed_status(slide_task, which, bad):
    t = slide_task
    q = (t.q_start if which == "start" else t.q_goal).copy()
    if bad == "nan":
        q[2] = np.nan
    elif bad == "inf":
        q[0] = np.inf
    elif bad == "short":
        q = q[:5]
    elif bad == "tipped":
        q[6] += 0.3  # off the manifold (tilt 0.3 rad)
    elif bad == "collision":
        q = np.array([0.0, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0])  # arm folded onto itself
    else:
        q[3] = t.robot.lower[3] - 0.2
    args = (q, t.q_goal) if which == "start" else (t.q_start, q)
    r = planner_for(t).plan(*args)
    expected = MotionStatus.INVALID_START if which == "start" else MotionStatus.INVALID_GOAL
    assert r.status is expected
    assert which in r.message
    assert r.path.shape == (0, 7)


def test_start_where_the_held_cup_collides(slide_task):
    block = {"name": "block", "box": [0.04, 0.04, 0.02], "xyz": [0.545, 0.22, 0.01]}
    scene = scene_from_dict({"obstacles": [TABLE, block], "supports": [], "object": CUP})
    t = type(slide_task)(slide_task.robot, scene, slide_task.object_state,
                         slide_task.constraint, slide_task.q_start, slide_task.q_goal)
    r = planner_for(t).plan(t.q_start, t.q_goal)
    assert r.status is MotionStatus.INVALID_START
    assert r.tags.tolist() == [int(SampleTag.OBJECT_COLLISION)]


@pytest.mark.parametrize("kwargs", [{"rho": 1.2}, {"rho": -0.5}, {"rho": float("nan")},
                                    {"step_size": 0.0}, {"time_limit": float("inf")},
                                    {"clearance": -0.01}, {"resolution": 0.5}])
def test_bad_options_raise(kwargs):
    with pytest.raises(ValueError):
        PlannerOptions(**kwargs)


def test_bad_gaussians_raise(slide_task):
    t = slide_task
    p = planner_for(t, rho=0.5)
    with pytest.raises(ValueError, match="at least one Gaussian"):
        p.plan(t.q_start, t.q_goal, [])
    with pytest.raises(ValueError, match="positive definite"):
        p.plan(t.q_start, t.q_goal, [(t.q_start, -np.eye(7))])
    with pytest.raises(ValueError, match="NaN"):
        p.plan(t.q_start, t.q_goal, [(np.full(7, np.nan), np.eye(7))])


def test_dense_shortcutting_of_a_checked_path_stays_dense_valid(pillar_task):
    """Without shortcut attempts the tree path itself comes back; shortcutting it with the
    end-of-loop dense check of the new segments keeps it valid, continuous and no longer."""
    t = pillar_task
    p = planner_for(t, seed=5, time_limit=20.0, lazy_shortcuts=0, dense_shortcuts=0)
    r = p.plan(t.q_start, t.q_goal)
    assert r.solved
    assert_dense_valid(t, r.path, 0.1)
    search = p.search(SampleLog(7), time.perf_counter() + 20.0)
    short = search._shortcut(r.path, dense=True, attempts=30)
    np.testing.assert_array_equal(short[0], t.q_start)
    np.testing.assert_array_equal(short[-1], t.q_goal)
    assert np.linalg.norm(np.diff(short, axis=0), axis=1).sum() <= r.path_length + 1e-9
    assert_dense_valid(t, short, 0.1)


def test_tree_nodes_carry_the_constraint_jacobian(slide_task):
    t = slide_task
    p = planner_for(t, seed=0, time_limit=20.0)
    r = p.plan(t.q_start, t.q_goal)
    assert r.solved
    from folifarm.workers.tree import Tree
    tree = Tree(t.q_start)
    i, _ = p.search(SampleLog(7), time.perf_counter() + 5.0)._extend(tree, t.q_goal,
                                                                     SampleTag.VALID)
    assert i > 0 and len(tree.jacobians) >= 1
    for k, J in tree.jacobians.items():
        np.testing.assert_allclose(J, p.world.projector.jacobian(tree.Q[k]), atol=1e-12)


def test_a_direct_connection_is_returned_without_repeated_waypoints(slide_task):
    """Free table: the first iteration's projected line from start to goal connects; it is
    checked densely and returned as is (no shortcut can gain on it), without the repeated
    waypoint where the two trees meet."""
    t = slide_task
    r = planner_for(t, seed=0, time_limit=20.0).plan(t.q_start, t.q_goal)
    assert r.solved and r.iterations == 1
    steps = np.linalg.norm(np.diff(r.path, axis=0), axis=1)
    assert steps.min() > 0.0
    assert_dense_valid(t, r.path, 0.1)
