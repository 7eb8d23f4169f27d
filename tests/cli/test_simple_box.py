"""``simple-box`` end to end (issue 24): the Panda slides a box across the table with
``folifarm solve --local``; the plan passes the independent plan check, executes under
physics (``folifarm validate``, SAPIEN on the CPU) and draws the box in the viewer page."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from folifarm.bench.plan_check import check_plan
from folifarm.cli import main


@pytest.fixture(scope="module")
def box_plan(tmp_path_factory: pytest.TempPathFactory, built_problems) -> tuple[Path, dict]:
    built_problems("simple-box")
    path = tmp_path_factory.mktemp("box") / "simple-box.json"
    assert main(["solve", "simple-box", "--local", "--seed", "0", "--json", "--out",
                 str(path)]) == 0
    return path, json.loads(path.read_text())


@pytest.mark.slow
def test_simple_box_solves_and_passes_the_plan_check(box_plan, built_problems) -> None:
    _, plan = box_plan
    assert plan["problem"] == "simple-box" and plan["planner"] == "mtg-repmap"
    assert check_plan(plan, built_problems("simple-box")) == ""
    assert [t["kind"] for t in plan["tasks"]].count("grasp") == 1  # one slide, no re-grasp


@pytest.mark.slow
def test_simple_box_plan_validates(box_plan, capsys) -> None:
    path, _ = box_plan
    capsys.readouterr()
    rc = main(["validate", str(path), "--json"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0, report["failures"]
    assert report["executed"] is True and report["object_final_position_error_m"] < 0.02


@pytest.mark.slow
def test_simple_box_view_draws_a_box(box_plan, tmp_path: Path) -> None:
    path, _ = box_plan
    page = tmp_path / "box.html"
    assert main(["view", str(path), "--out", str(page)]) == 0
    assert '"cup":{"kind":"box","height":0.12,"size":[0.05,0.05,0.12]' in page.read_text()
