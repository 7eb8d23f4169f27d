"""``folifarm solve`` end to end (--local), with the plan checked independently."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from folifarm.bench.plan_check import check_plan as independent_check
from folifarm.cli import main
from folifarm.coordinator.construction import load_problem
from folifarm.coordinator.planners import PLANNER_NAMES
from folifarm.shared.problem import Problem


def check_plan(plan: dict, problem: Problem) -> None:
    """The project's independent plan checker (:mod:`folifarm.bench.plan_check`) finds no
    defect: every waypoint collision-free and on its task's manifold, steps end to end."""
    assert independent_check(plan, problem) == ""


@pytest.mark.slow
@pytest.mark.parametrize("planner", PLANNER_NAMES)
def test_solve_simple_local(planner: str, tmp_path: Path, capsys, built_problems) -> None:
    problem = built_problems("simple")
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    rc = main(["solve", "simple", "--local", "--seed", "1", "--json", "--planner", planner,
               "--out", str(out), "--max-loops", "30", "--plot", str(png)])
    captured = capsys.readouterr()
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert rc == 0, captured.err
    assert summary["success"] is True and summary["loops"] >= 1
    assert set(summary) >= {"success", "loops", "wall_seconds", "task_planner_seconds",
                            "motion_planner_seconds", "path_length", "n_tasks"}
    assert "loop   1:" in captured.err  # a progress line per loop
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    plan = json.loads(out.read_text())
    assert plan["planner"] == planner and plan["problem"] == "simple"
    check_plan(plan, problem)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sequential-small", "crossing-small"])
def test_mtg_repmap_solves_four_of_five_seeds(name: str, tmp_path: Path, capsys,
                                              built_problems) -> None:
    problem = built_problems(name)
    solved = 0
    for seed in range(1, 6):
        out = tmp_path / f"plan{seed}.json"
        rc = main(["solve", name, "--local", "--seed", str(seed), "--json", "--out", str(out),
                   "--max-loops", "30"])
        capsys.readouterr()
        if rc == 0:
            solved += 1
            check_plan(json.loads(out.read_text()), problem)
    assert solved >= 4


@pytest.mark.slow
def test_finger_opening_of_a_problem_file(tmp_path: Path, capsys, built_problems) -> None:
    """``robot: {name: panda, finger_opening: 0.05}``: the problem is built, planned and
    checked with the fingers at 0.05 m, and the plan's ``fixed_joints`` say so."""
    import yaml

    from folifarm.coordinator.construction.builder import resolve_problem_file

    raw = yaml.safe_load(resolve_problem_file("simple").read_text())
    raw["name"] = "simple-wide"
    raw["robot"] = {"name": "panda", "finger_opening": 0.05}
    path = tmp_path / "simple-wide.yaml"
    path.write_text(yaml.safe_dump(raw))
    problem = load_problem(str(path), workers=1)
    assert problem.finger_opening == 0.05
    # the opening is part of the cache key: the same file at 0.04 is another problem
    raw["robot"] = {"name": "panda", "finger_opening": 0.04}
    narrow = tmp_path / "simple-narrow.yaml"
    narrow.write_text(yaml.safe_dump(raw))
    assert load_problem(str(narrow), workers=1).cache_key != problem.cache_key
    out = tmp_path / "plan.json"
    rc = main(["solve", str(path), "--local", "--seed", "1", "--json", "--out", str(out),
               "--max-loops", "30"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    plan = json.loads(out.read_text())
    assert plan["fixed_joints"] == {"panda_finger_joint1": 0.05, "panda_finger_joint2": 0.05}
    check_plan(plan, problem)


def test_bad_solve_input(capsys) -> None:
    assert main(["solve", "simple", "--local", "--max-loops", "0"]) == 2
    assert "--max-loops" in capsys.readouterr().err
    assert main(["solve", "nowhere", "--local"]) == 2
    assert "unknown problem" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["solve", "simple", "--planner", "astar"])
    assert "invalid choice" in capsys.readouterr().err


def test_plan_result_is_typed_on_failure(built_problems) -> None:
    """A problem that cannot be solved in one loop returns a typed status, not an error."""
    from folifarm.coordinator.loop import LoopOptions, solve_problem
    from folifarm.coordinator.plan_result import PlanStatus
    from folifarm.coordinator.planners import make_task_planner
    from folifarm.local_backend import LocalBackend

    problem = load_problem("simple")
    planner = make_task_planner("mtg-repmap", problem, informed_init=False)
    result = solve_problem(problem, planner, LocalBackend(),
                           LoopOptions(max_loops=1, time_limit=0.001))
    assert result.status in (PlanStatus.MAX_LOOPS, PlanStatus.SOLVED)
    if result.status is PlanStatus.MAX_LOOPS:
        assert not result.success and result.steps == () and result.loops == 1
