"""The coordinator's verification of solved results, on real problems, real planned paths
and real collision worlds: honest results pass, each forged property is refused."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from folifarm.coordinator.dispatch.verify import ResultVerifier, VerifyOptions
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionResult, MotionStatus, path_length
from folifarm.shared.robot import load_panda
from folifarm.workers.job_planner import JobPlanners


@pytest.fixture(scope="module")
def robot():
    return load_panda()


@pytest.fixture(scope="module")
def simple(built_problems):
    return built_problems("simple")


@pytest.fixture(scope="module")
def planned(simple, robot):
    """(job, solved result) pairs: two free-arm jobs and one grasp-manifold job."""
    p = simple
    m = p.start.manifold
    its = [i for i, it in enumerate(p.intersections) if it.placement == m][:2]
    jobs = [MotionJob(f"q{i}", p.cache_key, m, p.start.q, p.intersections[i].q_placement,
                      np.zeros((0, 7)), np.zeros((0, 7, 7)), 0.0, 2.0, i) for i in its]
    by_grasp: dict = {}
    for it in p.intersections:
        by_grasp.setdefault(it.grasp, []).append(it)
    planners = JobPlanners(robot)
    out = [(j, planners.plan(p.cache_key, p, j)) for j in jobs]
    for g, its_g in by_grasp.items():
        if len(its_g) < 2:
            continue
        j = MotionJob(f"g{g.coparam}", p.cache_key, g, its_g[0].q_grasp, its_g[1].q_grasp,
                      np.zeros((0, 7)), np.zeros((0, 7, 7)), 0.0, 2.0, 0)
        r = planners.plan(p.cache_key, p, j)
        if r.solved:
            out.append((j, r))
            break
    assert all(r.solved for _, r in out) and len(out) == 3
    assert simple.constraint(out[-1][0].manifold) is not None
    return out


def forged(result: MotionResult, path: np.ndarray) -> MotionResult:
    return replace(result, path=path, path_length=path_length(path))


def test_honest_results_pass_and_their_cost_is_small(simple, planned, robot) -> None:
    v = ResultVerifier(VerifyOptions(check_all_below=10_000), robot)
    sampled = ResultVerifier(VerifyOptions(), robot)
    for job, res in planned:
        assert v.verify(simple.cache_key, simple, job, res).ok
        assert sampled.verify(simple.cache_key, simple, job, res).ok
    for name, ver in (("every waypoint", v), ("sampled (default)", sampled)):
        t0 = time.perf_counter()
        n = 0
        for _ in range(5):
            for job, res in planned:
                ver.verify(simple.cache_key, simple, job, res)
                n += 1
        per = (time.perf_counter() - t0) / n
        plan = np.mean([r.planning_seconds for _, r in planned])
        print(f"verification, {name}: {per * 1e3:.2f} ms per result "
              f"(planning {plan * 1e3:.0f} ms per result, waypoints "
              f"{[len(r.path) for _, r in planned]})")


def test_the_forged_path_of_the_issue_is_refused(simple, planned, robot) -> None:
    v = ResultVerifier(robot=robot)
    for job, res in planned:
        fake = forged(res, np.array([job.start, [1.2345] * 7, job.goal]))
        verdict = v.verify(simple.cache_key, simple, job, fake)
        assert not verdict.ok and "step" in verdict.reason
    assert v.refused == len(planned)


def test_each_property_is_checked(simple, planned, robot) -> None:
    v = ResultVerifier(VerifyOptions(check_all_below=10_000), robot)
    key = simple.cache_key
    job, res = planned[0]
    path = res.path

    def reason(p: np.ndarray, **kw) -> str:
        verdict = v.verify(key, simple, job, replace(forged(res, p), **kw))
        assert not verdict.ok
        return verdict.reason

    assert "start" in reason(np.vstack([path[:1] + 1e-3, path[1:]]))
    assert "goal" in reason(np.vstack([path[:-1], path[-1:] + 1e-3]))
    assert "shape" in reason(path[:1])
    assert "NaN" in reason(np.where(np.arange(len(path))[:, None] == 3, np.nan, path))
    assert "path_length" in reason(path, path_length=res.path_length + 1.0)
    # a step longer than the job's step size: the same path under a smaller step size
    small = replace(job, step_size=0.01)
    verdict = v.verify(key, simple, small, res)
    assert not verdict.ok and "step size 0.01" in verdict.reason
    # under a step size that lets any path through: a waypoint in collision, and one
    # outside the joint limits
    far = replace(job, step_size=10.0)
    from folifarm.shared.collision import CollisionWorld

    world = CollisionWorld(robot, simple.scene, simple.object_state(job.manifold))
    rng = np.random.default_rng(0)
    hit = next(q for q in robot.random_configurations(rng, 1000) if not world.is_free(q))
    verdict = v.verify(key, simple, far, forged(res, np.array([job.start, hit, job.goal])))
    assert not verdict.ok and verdict.reason == "waypoint 1 is in collision"
    out = robot.upper + 0.01
    verdict = v.verify(key, simple, far, forged(res, np.array([job.start, out, job.goal])))
    assert not verdict.ok and verdict.reason == "waypoint 1 outside the joint limits"


def test_a_waypoint_off_the_manifold_is_refused(simple, planned, robot) -> None:
    job, res = planned[-1]  # a grasp manifold: the held object must stay upright
    v = ResultVerifier(robot=robot)
    path = res.path.copy()
    mid = len(path) // 2
    c = simple.constraint(job.manifold)
    for d in np.linspace(0.01, 0.09, 9):  # tilt the wrist within one step
        q = path[mid].copy()
        q[5] += d
        if not c.satisfied_at(robot.fk(q)):
            break
    path[mid] = q
    free = replace(job, step_size=1.0)
    verdict = v.verify(simple.cache_key, simple, free, forged(res, path))
    assert not verdict.ok and verdict.reason == f"waypoint {mid} violates the manifold's constraint"


def test_unsolved_results_and_a_disabled_verifier_pass(simple, planned, robot) -> None:
    job, res = planned[0]
    fake = forged(res, np.array([job.start, [1.2345] * 7, job.goal]))
    assert ResultVerifier(VerifyOptions(enabled=False), robot).verify(
        simple.cache_key, simple, job, fake).ok
    timeout = replace(fake, status=MotionStatus.TIMEOUT)
    assert ResultVerifier(robot=robot).verify(simple.cache_key, simple, job, timeout).ok


def test_long_paths_are_sampled(simple, planned, robot) -> None:
    job, res = planned[0]
    v = ResultVerifier(VerifyOptions(check_all_below=10, sample_rate=0.5), robot)
    verdict = v.verify(simple.cache_key, simple, job, res)
    n = len(res.path)
    assert verdict.ok and verdict.checked == 2 + int(np.ceil(0.5 * (n - 2)))
    with pytest.raises(ValueError):
        VerifyOptions(sample_rate=1.5)


def test_verifier_uses_the_problems_finger_opening(robot, simple) -> None:
    """The coordinator re-checks a problem's results with its fingers' opening."""
    from dataclasses import replace

    from folifarm.shared.robot_presets import panda as panda_preset

    v = ResultVerifier(robot=robot)
    assert v._world("a", simple, simple.start.manifold).robot is robot
    wide = replace(simple, robot=panda_preset(0.05))
    assert v._world("b", wide, wide.start.manifold).robot.finger_gap == pytest.approx(0.10)
