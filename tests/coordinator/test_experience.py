"""Experience files (issue 10 item 4): round trip, merge of concurrent runs, and refusal of
files that do not fit — each refused file left exactly as it was."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from folifarm.coordinator import experience as xp
from folifarm.coordinator.experience import (
    ExperienceError,
    experience_path,
    load_experience,
    save_experience,
)
from folifarm.coordinator.foliated_repmap import FoliatedRepMap
from folifarm.coordinator.planner_mtg import MTGPlanner
from folifarm.coordinator.planner_repmap import MDPRepMapPlanner, MTGRepMapPlanner
from folifarm.coordinator.tasks import TaskFeedback
from folifarm.shared.problem import ManifoldRef
from folifarm.shared.tags import SampleTag

from .test_repmap_planners import EDGES, MEANS, problem, tiny_roadmap


def _run(planner, n_valid: int, n_obj: int, fail: bool = True) -> None:
    """One 'motion task' in the planned grasp manifold: samples at components 2 and 3."""
    task = planner.plan().tasks[1]
    q = np.concatenate([np.repeat(MEANS[[2]], n_valid, 0), np.repeat(MEANS[[3]], n_obj, 0)])
    tags = np.concatenate([np.full(n_valid, SampleTag.VALID, np.uint8),
                           np.full(n_obj, SampleTag.OBJECT_COLLISION, np.uint8)])
    planner.observe(task, q, tags)
    planner.update(task, TaskFeedback(not fail, q, tags))


def _arrays(planner) -> dict[str, np.ndarray]:
    return xp._counts(planner)


@pytest.mark.parametrize("cls", [MTGRepMapPlanner, MDPRepMapPlanner])
def test_round_trip_keeps_what_motion_planning_counted(cls, tmp_path: Path) -> None:
    prob = problem()
    first = cls(FoliatedRepMap(prob, tiny_roadmap()))
    # stands for informed initialisation: seeds before load are not experience
    first.repmap.add_counts(ManifoldRef(0, 0), np.array([4]),
                            np.array([SampleTag.ROBOT_ENV_COLLISION], np.uint8))
    assert load_experience(first, tmp_path, prob) is False
    _run(first, 30, 7)
    _run(first, 4, 0, fail=False)  # a solved task: its section becomes proven
    assert first.repmap.solved_nodes().any()
    path = save_experience(first, tmp_path, prob)
    assert path == experience_path(tmp_path, prob) and path.is_file()
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary left behind

    second = cls(FoliatedRepMap(prob, tiny_roadmap()))
    assert load_experience(second, tmp_path, prob) is True
    got, want = _arrays(second), _arrays(first)
    want["c_robot"][4] -= 1  # the seed stayed with the first planner
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    assert second.repmap.total_counts()[SampleTag.VALID] == 34
    np.testing.assert_array_equal(second.proven_edges(), first.proven_edges())
    assert second.repmap.total_counts()[SampleTag.OBJECT_COLLISION] == 7
    if cls is MDPRepMapPlanner:
        assert second.c_fail[1].sum() > 0  # failure evidence kept too
        # and the failed task's end intersections (per intersection, not per node)
        assert second.end_failures.sum() > 0
        np.testing.assert_array_equal(second.end_failures, first.end_failures)
    # the failed task's 30 valid samples stay failure evidence after loading
    assert second.c_fail_valid[1].sum() == 30
    header = xp.experience_summary(tmp_path, prob)
    assert header["runs"] == 1 and header["samples"] == 41 and header["version"] == 1

    # the second run adds its own counts only (not the loaded ones again)
    _run(second, 5, 0)
    save_experience(second, tmp_path, prob)
    third = cls(FoliatedRepMap(prob, tiny_roadmap()))
    load_experience(third, tmp_path, prob)
    assert third.repmap.total_counts()[SampleTag.VALID] == 39
    assert xp.experience_summary(tmp_path, prob)["runs"] == 2


def test_experience_is_shared_by_the_repmap_planners(tmp_path: Path) -> None:
    prob = problem()
    mdp = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    load_experience(mdp, tmp_path, prob)
    _run(mdp, 10, 10)
    save_experience(mdp, tmp_path, prob)
    mtg = MTGRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    assert load_experience(mtg, tmp_path, prob)
    assert mtg.repmap.total_counts()[SampleTag.OBJECT_COLLISION] == 10


def test_concurrent_runs_merge(tmp_path: Path) -> None:
    prob = problem()
    planners = [MTGRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap())) for _ in range(4)]
    for p in planners:
        load_experience(p, tmp_path, prob)
        _run(p, 10, 1)
    threads = [threading.Thread(target=save_experience, args=(p, tmp_path, prob))
               for p in planners]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    fresh = MTGRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    load_experience(fresh, tmp_path, prob)
    assert fresh.repmap.total_counts()[SampleTag.VALID] == 40
    assert xp.experience_summary(tmp_path, prob)["runs"] == 4


def _saved(tmp_path: Path) -> Path:
    prob = problem()
    p = MTGRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    load_experience(p, tmp_path, prob)
    _run(p, 3, 3)
    return save_experience(p, tmp_path, prob)


def _refused(tmp_path: Path, path: Path, match: str, prob=None, roadmap=None) -> str:
    before = path.read_bytes()
    prob = prob or problem()
    planner = MTGRepMapPlanner(FoliatedRepMap(prob, roadmap or tiny_roadmap()))
    with pytest.raises(ExperienceError, match=match) as err:
        load_experience(planner, tmp_path, prob)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and "left in place" in msg
    assert path.read_bytes() == before
    # saving into the refused file is refused too, and leaves it alone
    planner._experience_baseline = xp._counts(planner)
    with pytest.raises(ExperienceError):
        save_experience(planner, tmp_path, prob)
    assert path.read_bytes() == before
    assert planner.repmap.total_counts()[SampleTag.VALID] == 0
    return msg


def _rewrite_header(path: Path, **changes) -> None:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays.pop("header")))
    header.update(changes)
    with open(path, "wb") as f:
        np.savez(f, header=np.array(json.dumps(header)), **arrays)


def test_refuses_another_version(tmp_path: Path) -> None:
    path = _saved(tmp_path)
    _rewrite_header(path, version=99)
    _refused(tmp_path, path, "format version 99")


def test_refuses_another_problem_with_the_same_name(tmp_path: Path) -> None:
    path = _saved(tmp_path)
    other = problem({"obstacles": [{"name": "box", "box": [0.1, 0.1, 0.1],
                                    "xyz": [0.6, 0.6, 0.6]}], "supports": [],
                     "object": {"radius": 0.035, "height": 0.1}})
    assert other.name == problem().name
    _refused(tmp_path, path, "different problem", prob=other)


def test_refuses_another_roadmap(tmp_path: Path) -> None:
    path = _saved(tmp_path)
    _refused(tmp_path, path, "different roadmap",
             roadmap=tiny_roadmap(np.vstack([EDGES, [[1, 4]]])))


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "bad-array"])
def test_refuses_a_corrupt_file(damage: str, tmp_path: Path) -> None:
    path = _saved(tmp_path)
    raw = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not an npz at all\x00" * 10)
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["c_valid_1"] = -arrays["c_valid_1"] - 1
        with open(path, "wb") as f:
            np.savez(f, **arrays)
    _refused(tmp_path, path, "cannot be read|corrupt|no valid header")


def test_refuses_planners_without_counts(tmp_path: Path) -> None:
    prob = problem()
    with pytest.raises(ExperienceError, match="keeps no RepMap counts"):
        load_experience(MTGPlanner(prob), tmp_path, prob)
    with pytest.raises(ExperienceError, match="before load_experience"):
        save_experience(MTGRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap())), tmp_path, prob)
    assert not any(tmp_path.iterdir())


def test_a_file_from_before_c_fail_valid_loads_as_no_failed_valid_samples(tmp_path: Path
                                                                         ) -> None:
    prob = problem()
    first = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    load_experience(first, tmp_path, prob)
    _run(first, 30, 7)
    path = save_experience(first, tmp_path, prob)
    with np.load(path, allow_pickle=False) as z:
        old = {k: z[k] for k in z.files
               if not k.startswith("c_fail_valid") and k != "end_failures"}
    np.savez(path, **old)  # as written before the array existed
    second = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    assert load_experience(second, tmp_path, prob) is True
    assert second.repmap.total_counts()[SampleTag.VALID] == 30
    assert all(c.sum() == 0 for c in second.c_fail_valid)
    assert not second.end_failures.any()
