"""The shipped problems, checked with fresh models (not by trusting the builder)."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.coordinator.construction import shipped_problems
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.problem import FoliationKind, Problem
from folifarm.shared.robot import load_robot
from folifarm.shared.transforms import inverse

NAMES = ["simple", "simple-box", "simple-mesh", "simple-obstacles", "simple-ur5",
         "sequential-small", "crossing-small", "sequential", "crossing"]
# the benchmark problems take minutes to build on 2 cores (crossing: 40 cells x 100 grasps)
HARD = {"sequential", "crossing"}
# kept grasps per grasp foliation: in the hard sequential only some drag grasps fit under
# the upper board (17 of 100 at seed 0), and fewer deliver grasps clear its front edge (35)
# (the bottle's antipodal grasps: 27 of 60 at seed 0, the others put the palm or a finger
# into the bottle or are out of reach)
MIN_GRASPS = {"sequential": 15, "simple-box": 6, "simple-mesh": 15}
# grasps generated per grasp foliation (100; a box has 3 sides x 2 heights x 2 pitches;
# simple-mesh asks for 60)
GENERATED = {"simple-box": 12, "simple-mesh": 60}


def test_shipped_names() -> None:
    assert shipped_problems() == sorted(NAMES)


def _worlds(problem: Problem):
    robot = load_robot(problem.robot)
    scene = problem.scene
    cache: dict = {}

    def get(kind: str, ref):
        key = (kind, ref)
        if key not in cache:
            X = problem.coparam(ref)
            if kind == "standing":
                st = ObjectState.standing(X)
            elif kind == "contact":
                st = ObjectState.standing(X, allow_hand_contact=True)
            else:
                fol = problem.foliations[ref.foliation]
                ignore = (fol.constraint.slide_obstacle,) if fol.constraint.slide_obstacle else ()
                st = ObjectState.held(inverse(X), ignore)
            cache[key] = CollisionWorld(robot, scene, st, clearance=0.0)
        return cache[key]

    return get


# the hard ones: slow, and the first test to build them on a clean clone (minutes on 2
# cores) gets longer than the suite's 300 s limit
@pytest.mark.parametrize("name", [pytest.param(n, marks=[pytest.mark.slow,
                                                         pytest.mark.timeout(900)])
                                  if n in HARD else n for n in NAMES])
def test_problem_is_sound(name: str, built_problems) -> None:
    problem: Problem = built_problems(name)
    robot = load_robot(problem.robot)
    worlds = _worlds(problem)
    # enough kept grasps per grasp foliation (50, fewer where the problem says why)
    for fol in problem.foliations:
        if fol.kind is FoliationKind.GRASP:
            assert fol.n_generated == GENERATED.get(name, 100)
            assert fol.n_manifolds >= MIN_GRASPS.get(name, 50), fol.name
    # every foliation pair the task must cross has intersections
    pairs = problem.intersections_by_pair()
    names = [f.name for f in problem.foliations]
    grasp_names = [f.name for f in problem.foliations if f.kind is FoliationKind.GRASP]
    for g in grasp_names:
        assert any(k.endswith(f"|{g}") and v > 0 for k, v in pairs.items())
    assert sum(pairs.values()) == len(problem.intersections)
    # start and goal are collision-free in their manifolds
    for ep in (problem.start, problem.goal):
        assert names[ep.manifold.foliation] in names
        assert worlds("standing", ep.manifold).is_free(ep.q)
        assert robot.within_limits(ep.q)
    # every intersection configuration lies in both manifolds
    rng = np.random.default_rng(0)
    its = problem.intersections
    sample = [its[i] for i in rng.choice(len(its), size=min(len(its), 150), replace=False)]
    for it in sample:
        m = it.motion
        assert m.shape[1] == robot.dof and len(m) >= 2
        assert np.abs(np.diff(m, axis=0)).max() <= 0.05 + 1e-9  # continuous approach
        constraint = problem.constraint(it.grasp)
        q_grasp, q_pre = it.q_grasp, it.q_placement
        # grasp config: valid when held, and with the object standing (hand contact allowed)
        assert worlds("held", it.grasp).is_free(q_grasp)
        assert worlds("contact", it.placement).is_free(q_grasp)
        X_WorldTool = robot.fk(q_grasp)
        assert constraint.satisfied_at(X_WorldTool)
        np.testing.assert_allclose(X_WorldTool, problem.coparam(it.placement)
                                   @ problem.coparam(it.grasp), atol=2e-3)
        # pre-grasp and the approach: no contact with the standing object
        for q in m[:-1]:
            assert worlds("standing", it.placement).is_free(q)
        back = np.linalg.norm(robot.fk(q_pre)[:3, 3] - X_WorldTool[:3, 3])
        assert back == pytest.approx(0.09, abs=2e-3)


@pytest.mark.slow  # two builds of simple
def test_construction_is_deterministic_and_cached(built_problems, tmp_path, monkeypatch
                                                  ) -> None:
    """The one test that builds a problem from scratch into an empty cache folder (the rest
    read the tests' cache, kept across runs): built, written, read back without a build;
    the same as the tests' cached copy (built by another run, process pool or not); another
    seed is another problem."""
    from folifarm.coordinator.construction import build_problem, builder, load_problem
    from folifarm.coordinator.construction.builder import resolve_problem_file
    from folifarm.coordinator.construction.spec import load_spec

    cached = built_problems("simple")
    monkeypatch.setenv("FOLIFARM_CACHE_DIR", str(tmp_path))
    fresh = load_problem("simple", seed=0, workers=1)  # nothing cached there: a build
    (entry,) = (tmp_path / "problems").iterdir()
    assert entry.name.startswith("simple-") and fresh.cache_key in entry.name

    def no_build(*args, **kwargs):
        raise AssertionError("built again instead of read from the cache")

    monkeypatch.setattr(builder, "build_problem", no_build)
    again = load_problem("simple", seed=0)  # from the new cache entry
    monkeypatch.undo()
    assert again.cache_key == fresh.cache_key == cached.cache_key
    for problem in (again, cached):
        assert len(fresh.intersections) == len(problem.intersections)
        for a, b in zip(fresh.intersections, problem.intersections, strict=True):
            np.testing.assert_array_equal(a.motion, b.motion)
    other = build_problem(load_spec(resolve_problem_file("simple")), seed=1, workers=2)
    assert other.cache_key != cached.cache_key


@pytest.mark.slow  # three builds
def test_serial_builds_of_different_scenes_do_not_share_worlds(tmp_path) -> None:
    """Two problems with the same grasps built one after the other in one process must not
    share collision worlds: a post where the hand goes blocks the start intersections of
    the first problem only; the second, built serially after it, matches its construction
    in a fresh process pool."""
    import yaml

    from folifarm.coordinator.construction import build_problem
    from folifarm.coordinator.construction.builder import resolve_problem_file
    from folifarm.coordinator.construction.spec import load_spec

    raw = yaml.safe_load(resolve_problem_file("simple").read_text())
    raw["foliations"][1]["grasps"].update(count=8, yaw_range_deg=[160.0, 200.0])
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump(raw))
    raw["name"] = "posted"
    raw["scene"]["obstacles"].append({"name": "post", "box": [0.02, 0.02, 0.3],
                                      "xyz": [0.38, -0.23, 0.15]})
    posted = tmp_path / "posted.yaml"
    posted.write_text(yaml.safe_dump(raw))
    blocked = build_problem(load_spec(posted), seed=0, workers=1)
    serial = build_problem(load_spec(base), seed=0, workers=1)
    pooled = build_problem(load_spec(base), seed=0, workers=2)
    assert serial.intersections_by_pair() == pooled.intersections_by_pair()
    assert pooled.intersections_by_pair()["start_placement|slide"] > \
        blocked.intersections_by_pair().get("start_placement|slide", 0)
