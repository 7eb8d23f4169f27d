"""``folifarm bench motion`` (:mod:`folifarm.bench.motion`) end to end with a tiny number of
tasks (CI): the report's numbers are checked for sense, not only for presence."""

from __future__ import annotations

import json

import pytest

from folifarm.cli import main


@pytest.mark.slow
def test_bench_motion_writes_the_report(tmp_path, capsys):
    out = tmp_path / "motion.json"
    assert main(["bench", "motion", "--tasks", "2", "--time-limit", "1.0", "--json", str(out),
                 "--no-progress"]) == 0
    report = json.loads(out.read_text())
    assert set(report["planners"]) == {"folifarm", "folifarm-biased",
                                       "ompl-rrtconnect-projected", "folifarm-coal"}
    assert report["task_selection"] and "targets" in report and "sliding" in report
    for stats in report["planners"].values():
        assert stats["tasks"] == 2
        assert 0.0 <= stats["success_rate"] <= 1.0
        assert stats["solved"] == round(stats["success_rate"] * 2)
        if stats["solved"]:
            assert 0.0 < stats["median_seconds"] <= stats["p90_seconds"]
            assert stats["median_path_length"] > 0.0
            assert 0.0 <= stats["dense_valid_rate"] <= 1.0
        assert stats["samples_per_second"] >= 0.0
    ours = report["planners"]["folifarm"]
    if ours["solved"]:
        assert ours["dense_valid_rate"] == 1.0
    assert report["collision_checks_per_second"] > 0 and report["cores"] >= 1
    # two-tier and Coal-only checkers side by side: same tasks, same answers
    coal = report["planners"]["folifarm-coal"]
    assert coal["coal_fraction"] == 1.0 and 0.0 <= ours["coal_fraction"] < 1.0
    assert report["coal_checks_per_second"] > 0
    for rates in report["collision_rates_by_scene"].values():
        assert 0.0 < rates["coal_fraction"] < 1.0
    runs = {(r["planner"], r["task"]): r for r in report["runs"]}
    for (name, task), r in runs.items():
        coal_run = runs.get(("folifarm-coal", task))
        # same seed, same answers: the same search and path, where both searches ended by
        # themselves; each has a 1 s wall-clock limit, and on a loaded machine (load 6 on
        # 2 cores) the slower Coal-only one timed out where the two-tier one solved
        if name == "folifarm" and r["solved"] and coal_run["solved"]:
            assert coal_run["path_length"] == r["path_length"]
    assert "folifarm-biased" in capsys.readouterr().out


def test_bench_motion_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "motion", "--tasks", "0"])
    with pytest.raises(SystemExit):
        main(["bench", "motion", "--time-limit", "nan"])


@pytest.mark.slow
def test_sliding_tasks_keep_both_ends_in_one_shoulder_branch():
    from folifarm.bench.motion import PROBLEMS
    from folifarm.bench.motion_tasks import build_tasks, shoulder_branch
    from folifarm.coordinator.construction import load_problem

    problems = {name: load_problem(name) for name in PROBLEMS}
    tasks, training = build_tasks(problems, 30, 0, 0.003, 3)
    sliding = [t for t in tasks + training if t.family != "placement"]
    assert len(tasks) == 30 and len(sliding) == 24 + 6
    for t in sliding:
        assert shoulder_branch(t.q_start) == shoulder_branch(t.q_goal), t.label


def test_shoulder_branch_is_the_sign_of_joint_2():
    from folifarm.bench.motion_tasks import shoulder_branch

    assert shoulder_branch([0.0, 0.3, 0, -2, 0, 2, 0.8])
    assert not shoulder_branch([2.6, -0.7, -2.9, -2.3, -2.1, 1.5, -2.6])
