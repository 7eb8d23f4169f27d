"""``simple-mesh`` end to end (issue 24): the Panda slides a mesh bottle across the table
with ``folifarm solve --local``; the plan passes the independent plan check, executes under
physics (``folifarm validate``, SAPIEN on the CPU, the bottle a PhysX convex mesh cooked from
its hull's vertices) and draws the hull in the viewer page."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from folifarm.bench.plan_check import check_plan
from folifarm.cli import main


@pytest.fixture(scope="module")
def mesh_plan(tmp_path_factory: pytest.TempPathFactory, built_problems) -> tuple[Path, dict]:
    built_problems("simple-mesh")
    path = tmp_path_factory.mktemp("mesh") / "simple-mesh.json"
    assert main(["solve", "simple-mesh", "--local", "--seed", "0", "--json", "--out",
                 str(path)]) == 0
    return path, json.loads(path.read_text())


@pytest.mark.slow
def test_simple_mesh_solves_and_passes_the_plan_check(mesh_plan, built_problems) -> None:
    _, plan = mesh_plan
    assert plan["problem"] == "simple-mesh" and plan["planner"] == "mtg-repmap"
    assert check_plan(plan, built_problems("simple-mesh")) == ""
    assert [t["kind"] for t in plan["tasks"]].count("grasp") == 1  # one slide, no re-grasp


@pytest.mark.slow
def test_simple_mesh_plan_validates(mesh_plan, capsys) -> None:
    path, _ = mesh_plan
    capsys.readouterr()
    rc = main(["validate", str(path), "--json"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0, report["failures"]
    assert report["executed"] is True and report["object_final_position_error_m"] < 0.02
    assert report["unexpected_contacts"] == []


@pytest.mark.slow
def test_simple_mesh_view_draws_the_hull(mesh_plan, tmp_path: Path) -> None:
    path, _ = mesh_plan
    page = tmp_path / "mesh.html"
    assert main(["view", str(path), "--out", str(page)]) == 0
    assert '"cup":{"kind":"mesh","height":0.125,"positions":"' in page.read_text()
