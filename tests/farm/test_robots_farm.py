"""Other robots on a farm (issue 24): the ``ur5`` preset and a description file of an arm
that is not a preset (the xArm7 with a parametric jaw), solved through the embedded farm
as ``folifarm solve`` runs it: the robot travels to the workers with the problem (a preset
by name, any other robot as its files' bytes), and the returned plan passes the
independent plan check."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from folifarm.bench.plan_check import check_plan
from folifarm.coordinator.construction import load_problem
from folifarm.coordinator.construction.builder import resolve_problem_file
from tests.shared.test_robot_description import xarm_description


def _solve(problem: str, out: Path, cwd: Path | None = None) -> dict:
    r = subprocess.run([sys.executable, "-m", "folifarm.cli", "solve", problem, "--planner",
                        "mtg", "--json", "--out", str(out)], capture_output=True, text=True,
                       timeout=300, env=os.environ.copy(), cwd=cwd)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert json.loads(r.stdout.strip().splitlines()[-1])["success"]
    return json.loads(out.read_text())


@pytest.mark.slow
def test_ur5_preset_solves_on_the_embedded_farm(tmp_path: Path) -> None:
    plan = _solve("simple-ur5", tmp_path / "plan.json")
    assert plan["robot"] == "ur5" and len(plan["joint_names"]) == 6
    assert check_plan(plan, load_problem("simple-ur5")) == ""


@pytest.mark.slow
def test_a_description_file_robot_solves_on_the_embedded_farm(tmp_path: Path) -> None:
    """The robot of a problem file in the user's own folder, described in a file of its own
    (``robot: {file: xarm7.yaml}``), no code change."""
    xarm_description(tmp_path)
    raw = yaml.safe_load(resolve_problem_file("simple").read_text())
    raw["name"], raw["robot"] = "simple-xarm7", {"file": "xarm7.yaml"}
    (tmp_path / "simple-xarm7.yaml").write_text(yaml.safe_dump(raw))
    plan = _solve("simple-xarm7.yaml", tmp_path / "plan.json", cwd=tmp_path)
    assert plan["robot"] == "xarm7" and len(plan["joint_names"]) == 7
    problem = load_problem(str(tmp_path / "simple-xarm7.yaml"))
    assert plan["robot_digest"] == problem.robot.digest
    assert check_plan(plan, problem) == ""
