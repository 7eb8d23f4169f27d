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


def _solve(problem: str, out: Path, cwd: Path | None = None, planner: str = "mtg") -> dict:
    r = subprocess.run([sys.executable, "-m", "folifarm.cli", "solve", problem, "--planner",
                        planner, "--json", "--out", str(out)], capture_output=True, text=True,
                       timeout=300, env=os.environ.copy(), cwd=cwd)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert json.loads(r.stdout.strip().splitlines()[-1])["success"]
    return json.loads(out.read_text())


@pytest.mark.slow
def test_ur5_preset_solves_on_the_embedded_farm(tmp_path: Path, ur5_roadmap) -> None:
    """With the default planner (mtg-repmap) and the UR5's own roadmap."""
    plan = _solve("simple-ur5", tmp_path / "plan.json", planner="mtg-repmap")
    assert plan["robot"] == "ur5" and len(plan["joint_names"]) == 6
    assert plan["planner"] == "mtg-repmap"
    assert check_plan(plan, load_problem("simple-ur5")) == ""


@pytest.mark.slow
def test_a_description_file_robot_solves_on_the_embedded_farm(tmp_path: Path, capsys) -> None:
    """The robot of a problem file in the user's own folder, described in a file of its own
    (``robot: {file: xarm7.yaml}``), no code change: it solves on a farm, and its plan,
    moved to another folder, validates under physics and views without ``--problem``."""
    from folifarm.cli import main

    xarm_description(tmp_path)
    raw = yaml.safe_load(resolve_problem_file("simple").read_text())
    raw["name"], raw["robot"] = "simple-xarm7", {"file": "xarm7.yaml"}
    (tmp_path / "simple-xarm7.yaml").write_text(yaml.safe_dump(raw))
    plan = _solve("simple-xarm7.yaml", tmp_path / "plan.json", cwd=tmp_path)
    assert plan["robot"] == "xarm7" and len(plan["joint_names"]) == 7
    problem = load_problem(str(tmp_path / "simple-xarm7.yaml"))
    assert plan["robot_digest"] == problem.robot.digest
    assert check_plan(plan, problem) == ""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    moved = elsewhere / "plan.json"
    moved.write_text((tmp_path / "plan.json").read_text())
    capsys.readouterr()
    rc = main(["validate", str(moved), "--json"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and report["executed"], report["failures"]
    page = elsewhere / "plan.html"
    assert main(["view", str(moved), "--out", str(page)]) == 0
    assert "link_base" in page.read_text()  # the xArm's own links are drawn
