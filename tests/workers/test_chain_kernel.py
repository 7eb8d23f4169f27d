"""The compiled constrained steps (issue 27): the same steps, nodes and tags as the
step-by-step Python loop they replace, and tags equal to Coal's.

The Python loop is kept in :class:`~folifarm.workers.search.Search` for models the compiled
projection does not cover; here it is the reference, reached by switching a planner's
compiled steps off (``world._chain = None``).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from folifarm.shared.collision import CollisionWorld
from folifarm.shared.tags import SampleTag
from folifarm.workers.chain_kernel import tangent_step
from folifarm.workers.planner import MotionPlanner, PlannerOptions, SampleLog
from folifarm.workers.tree import Tree


def _planner(task, compiled: bool, **kw) -> MotionPlanner:
    p = MotionPlanner(task.robot, task.scene, task.object_state, task.constraint,
                      PlannerOptions(**kw))
    if not compiled:
        p.world._chain = None
    assert p.world.compiled_steps is compiled
    return p


def _targets(task, n: int, seed: int) -> list[np.ndarray]:
    """Projected random configurations (on the manifold) and raw ones near the start."""
    rng = np.random.default_rng(seed)
    p = _planner(task, True)
    out = []
    while len(out) < n:
        q = task.q_start + rng.normal(0.0, 0.6, task.robot.dof)
        q = np.clip(q, task.robot.lower, task.robot.upper)
        q_proj, ok = p.world.project(q)
        out.append(q_proj if ok else q)
    return out


def test_tangent_step_is_the_projectors_tangent(slide_task):
    p = _planner(slide_task, True)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = slide_task.q_start + rng.normal(0.0, 0.3, 7)
        J = p.world.projector.jacobian(q)
        s = rng.normal(0.0, 0.05, 7)
        np.testing.assert_allclose(tangent_step(np.ascontiguousarray(J), s, 1e-6),
                                   p.world.projector.tangent(J, s), atol=1e-12)


@pytest.mark.parametrize("name", ["slide_task", "pillar_task"])
@pytest.mark.parametrize("broadphase", [True, False])
def test_compiled_extension_equals_the_python_loop(request, name, broadphase):
    """From the start toward random targets: the same tree nodes (to rounding), the same
    Jacobians, the same logged samples and tags, the same answer."""
    task = request.getfixturevalue(name)
    fast = _planner(task, True, broadphase=broadphase)
    ref = _planner(task, False, broadphase=broadphase)
    deadline = time.perf_counter() + 60.0
    tags_seen: set[int] = set()
    for target in _targets(task, 25, seed=1):
        out = []
        for p in (fast, ref):
            log = SampleLog(7)
            tree = Tree(task.q_start)
            tree.jacobians[0] = p.world.projector.jacobian(task.q_start)
            i, reached = p.search(log, deadline)._extend(tree, target, SampleTag.VALID)
            out.append((i, reached, tree, log.arrays()))
        (i_a, r_a, t_a, (s_a, g_a)), (i_b, r_b, t_b, (s_b, g_b)) = out
        assert (i_a, r_a) == (i_b, r_b)
        np.testing.assert_allclose(t_a.Q[:t_a.n], t_b.Q[:t_b.n], atol=1e-9)
        np.testing.assert_array_equal(t_a.parent[:t_a.n], t_b.parent[:t_b.n])
        assert sorted(t_a.jacobians) == sorted(t_b.jacobians)
        for k, J in t_a.jacobians.items():
            np.testing.assert_allclose(J, t_b.jacobians[k], atol=1e-9)
        np.testing.assert_allclose(s_a, s_b, atol=1e-9)
        np.testing.assert_array_equal(g_a, g_b)
        tags_seen.update(g_a.tolist())
    assert int(SampleTag.VALID) in tags_seen
    if name == "pillar_task":  # some chains were cut by a collision Coal confirmed
        assert len(tags_seen) > 1


def test_compiled_steer_equals_the_python_loop(pillar_task):
    task = pillar_task
    fast, ref = _planner(task, True), _planner(task, False)
    deadline = time.perf_counter() + 60.0
    targets = [q for q in _targets(task, 30, seed=2) if fast.world.is_valid(q)]
    assert len(targets) >= 5
    for q_b in targets:
        a = fast.search(SampleLog(7), deadline)._steer(task.q_start, q_b)
        b = ref.search(SampleLog(7), deadline)._steer(task.q_start, q_b)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(np.array(a), np.array(b), atol=1e-9)


def test_every_logged_tag_is_coals(pillar_task):
    """A whole plan around the pillar: each sample's tag is what a fresh Coal world (the
    planner's clearance) and the constraint give it."""
    task = pillar_task
    p = _planner(task, True, seed=4, time_limit=20.0)
    r = p.plan(task.q_start, task.q_goal)
    assert r.solved
    world = CollisionWorld(task.robot, task.scene, task.object_state,
                           clearance=p.options.clearance)
    rng = np.random.default_rng(0)
    idx = rng.choice(len(r.tags), size=min(400, len(r.tags)), replace=False)
    for k in idx.tolist():
        q, tag = r.samples[k], SampleTag(int(r.tags[k]))
        if tag is SampleTag.CONSTRAINT_VIOLATION:
            assert not p.world.satisfies_constraint(q)
            continue
        assert p.world.within_limits(q)
        assert world.classify(q) is tag


def test_chain_sphere_rows_equal_the_broadphase(pillar_task):
    """The sphere rows the compiled chain returns are the broadphase's own answer for its
    configurations (numba caches each file's kernels on their own: a stale cached chain
    compiled against an older sphere kernel would show here)."""
    task = pillar_task
    w = _planner(task, True).world
    rng = np.random.default_rng(3)
    rows = 0
    for _ in range(60):
        target = task.q_start + rng.normal(0.0, 0.5, 7)
        Q, _, U, _ = w.projected_chain(task.q_start, None, target, 0.1, 32, 1000)
        if len(Q):
            np.testing.assert_array_equal(U, w.two_tier.broadphase.uncertain(Q))
            rows += len(Q)
    assert rows > 100
