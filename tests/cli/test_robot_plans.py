"""``folifarm validate`` and ``folifarm view`` of plans of robots other than the Panda, and of
plans made from one's own problem file (issue 24, items 2 and 6).

Plans come from ``folifarm solve --local --planner mtg`` (seeded): ``simple-ur5`` (the UR5
preset with its parametric jaw), and a copy of it in a temporary folder under another name
whose robot is a description file beside it (``robot: {file: arm.yaml}``), which no shipped
problem name finds: the plan file carries its problem.
"""

from __future__ import annotations

import base64
import copy
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from folifarm.cli import main
from folifarm.coordinator.construction.builder import resolve_problem_file
from folifarm.plan_problem import problem_for_plan, source_record
from folifarm.shared.plan_file import PlanError, plan_from_dict
from folifarm.shared.robot import load_robot
from folifarm.shared.robot_presets import ur5
from folifarm.viewer.browser import find_browser, run_headless

UR5_LINKS = ("base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
             "wrist_2_link", "wrist_3_link")


def _solve(problem: str, out: Path) -> dict:
    assert main(["solve", problem, "--local", "--planner", "mtg", "--seed", "1",
                 "--max-loops", "40", "--json", "--out", str(out)]) == 0, f"{problem} unsolved"
    return json.loads(out.read_text())


def _validate(path: Path, capsys, *extra: str) -> tuple[int, dict]:
    capsys.readouterr()
    rc = main(["validate", str(path), "--json", *extra])
    return rc, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def _page_data(page: Path) -> dict:
    m = re.search(r'<script id="plan-data" type="application/json">(.*?)</script>',
                  page.read_text(), re.S)
    assert m, "no plan data in the page"
    return json.loads(m.group(1).replace("<\\/", "</"))


@pytest.fixture(scope="module")
def ur5_plan(tmp_path_factory: pytest.TempPathFactory, built_problems) -> tuple[Path, dict]:
    built_problems("simple-ur5")
    path = tmp_path_factory.mktemp("ur5") / "simple-ur5.json"
    return path, _solve("simple-ur5", path)


@pytest.fixture(scope="module")
def own_problem(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``wall.yaml``: simple-ur5 renamed, its robot the UR5 preset written out in full in
    ``arm.yaml`` beside it (so its relative paths resolve from that folder only)."""
    folder = tmp_path_factory.mktemp("own")
    raw = yaml.safe_load(resolve_problem_file("simple-ur5").read_text())
    d = ur5()
    jaw = d.gripper.jaw
    (folder / "robot").mkdir()
    shutil.copy(d.urdf, folder / "robot" / "ur5.urdf")
    shutil.copy(d.srdf, folder / "robot" / "ur5.srdf")
    (folder / "arm.yaml").write_text(yaml.safe_dump({
        "name": "my-ur5", "urdf": "robot/ur5.urdf", "srdf": "robot/ur5.srdf",
        "package_dirs": [str(d.package_dirs[0])], "base_link": d.base_link,
        "tool_frame": {"frame": d.tool_frame.frame, "xyz": list(d.tool_frame.xyz)},
        "arm_joints": list(d.arm_joints), "home": list(d.home),
        "acceleration_limits": list(d.acceleration_limits),
        "gripper": {"parallel_jaw": {"mount_frame": jaw.mount_frame, "palm": list(jaw.palm),
                                     "finger": list(jaw.finger),
                                     "max_opening_m": jaw.max_opening_m,
                                     "opening_m": jaw.opening_m}}}))
    raw.update(name="wall", robot={"file": "arm.yaml"})
    (folder / "wall.yaml").write_text(yaml.safe_dump(raw))
    return folder / "wall.yaml"


@pytest.fixture(scope="module")
def own_plan(own_problem: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A plan of ``wall.yaml``, moved to a folder of its own."""
    plan = own_problem.parent / "plan.json"
    raw = _solve(str(own_problem), plan)
    assert raw["problem"] == "wall" and raw["robot"] == "my-ur5"
    moved = tmp_path_factory.mktemp("elsewhere") / "plan.json"
    shutil.move(plan, moved)
    return moved


@pytest.mark.slow
def test_ur5_plan_executes_under_physics(ur5_plan, capsys) -> None:
    path, raw = ur5_plan
    assert raw["robot"] == "ur5" and raw["robot_digest"] == ur5().digest
    assert len(raw["joint_names"]) == 6
    rc, report = _validate(path, capsys)
    assert rc == 0, report["failures"]
    assert report["executed"] is True
    assert report["max_tracking_error_rad"] < 0.05
    assert report["max_object_tilt_deg"] < np.degrees(0.1) + 2.0
    assert report["object_final_position_error_m"] <= 0.02
    assert report["unexpected_contacts"] == []
    assert report["trajectory_seconds"] > 0


@pytest.mark.slow
def test_ur5_plan_with_a_pushed_waypoint_fails_on_contacts(ur5_plan, built_problems) -> None:
    """The check can fail for the UR5 too: a placement waypoint driven 5 cm into the table."""
    from folifarm.shared.ik import solve_ik
    from folifarm.workers.sim.execute import Check, execute_plan

    _, raw = ur5_plan
    robot = load_robot(ur5())
    bad = copy.deepcopy(raw)
    i = next(i for i, t in enumerate(bad["tasks"]) if t["kind"] == "placement")
    path = np.asarray(bad["tasks"][i]["path"])
    k = (len(path) - 1) // 2
    X = robot.fk(path[k])
    X[2, 3] = -0.05  # the tool frame 5 cm below the table top
    sols = solve_ik(robot, X, np.random.default_rng(0), q_seed=path[k])
    assert sols, "no IK solution below the table"
    q_in = robot.nearest_equivalent(sols[0], path[k])
    bad["tasks"][i]["path"] = np.vstack([path[:k + 1], q_in, path[k + 1:]]).tolist()
    report = execute_plan(built_problems("simple-ur5"), plan_from_dict(bad))
    assert not report.executed
    assert any(f.check is Check.CONTACTS for f in report.failures)
    assert any(e.obstacle == "table" and e.task == i for e in report.unexpected_contacts)


@pytest.mark.slow
def test_ur5_plan_view_draws_the_ur5_meshes(ur5_plan, tmp_path: Path) -> None:
    path, raw = ur5_plan
    page = tmp_path / "ur5.html"
    assert main(["view", str(path), "--out", str(page)]) == 0
    data = _page_data(page)
    assert data["robot"] == {"name": "ur5", "digest": ur5().digest}
    names = [m["name"] for m in data["meshes"]]
    assert names == [f"{n}_0" for n in UR5_LINKS] + [
        "gripper_palm_0", "gripper_left_finger_0", "gripper_right_finger_0"]
    # the URDF's visual DAE meshes, vertex for vertex as Coal loads them, not placeholders
    robot = load_robot(ur5())
    by_name = {g.name: g for g in robot.visual.geometryObjects}
    for m in data["meshes"]:
        V = np.frombuffer(base64.b64decode(m["positions"]), "<f4").reshape(-1, 3)
        g = by_name[m["name"]]
        if m["name"].startswith("gripper_"):
            np.testing.assert_allclose(np.ptp(V, axis=0), 2 * np.asarray(g.geometry.halfSide),
                                       atol=1e-6)
        else:
            assert g.meshPath.endswith(".dae") and len(V) == g.geometry.num_vertices > 500
    # frame 0: every mesh at Pinocchio's placement of its geometry at the plan's first q
    import pinocchio as pin

    poses = np.frombuffer(base64.b64decode(data["robot_poses"]), "<f4").reshape(
        data["n_frames"], len(names), 7)
    q0 = np.asarray(raw["tasks"][0]["path"][0])
    mdata = robot.model.createData()
    vdata = pin.GeometryData(robot.visual)
    pin.updateGeometryPlacements(robot.model, mdata, robot.visual, vdata, q0)
    for j, name in enumerate(names):
        k = robot.visual.getGeometryId(name)
        np.testing.assert_allclose(poses[0, j, :3], vdata.oMg[k].translation, atol=1e-5)
    if find_browser() is None:
        pytest.skip("no Chromium browser installed: the page's data is checked, not its "
                    "drawing")
    dom = run_headless(page.resolve().as_uri(), dump_dom=True)
    assert 'data-ready="1"' in dom, "the page did not render (WebGL or script error)"
    assert dom.count('<li class="task ') == len(raw["tasks"])


@pytest.mark.slow
def test_own_problem_file_validates_and_views_without_problem(own_plan: Path, own_problem,
                                                              tmp_path: Path, capsys) -> None:
    raw = json.loads(own_plan.read_text())
    src = raw["problem_source"]
    assert src["file"] == str(own_problem.resolve()) and src["spec"]["name"] == "wall"
    rc, report = _validate(own_plan, capsys)
    assert rc == 0, report["failures"]
    assert report["object_final_position_error_m"] <= 0.02
    page = tmp_path / "wall.html"
    assert main(["view", str(own_plan), "--out", str(page)]) == 0
    data = _page_data(page)
    assert data["title"].startswith("wall ·") and data["robot"]["name"] == "my-ur5"
    assert "gripper_palm_0" in [m["name"] for m in data["meshes"]]


@pytest.mark.slow
def test_own_problem_file_rebuilt_from_the_plan_after_the_file_changed(
        own_plan: Path, own_problem: Path, tmp_path: Path) -> None:
    """The plan carries the description itself: editing the problem file afterwards does
    not change the problem validate rebuilds."""
    edited = tmp_path / "plan.json"
    shutil.copy(own_plan, edited)
    text = own_problem.read_text()
    try:
        own_problem.write_text(text.replace("name: wall", "name: other"))
        plan = plan_from_dict(json.loads(edited.read_text()))
        assert problem_for_plan(plan).name == "wall"
    finally:
        own_problem.write_text(text)


@pytest.mark.slow
def test_an_older_plan_without_its_problem_is_read_by_name(ur5_plan, own_plan: Path,
                                                          own_problem: Path, tmp_path: Path,
                                                          capsys) -> None:
    path, raw = ur5_plan
    old = dict(raw)
    del old["problem_source"]
    (tmp_path / "old.json").write_text(json.dumps(old))
    rc, report = _validate(tmp_path / "old.json", capsys)
    assert rc == 0, report["failures"]
    # an older plan of one's own file: named, not carried, so --problem is needed (as before)
    own = json.loads(own_plan.read_text())
    del own["problem_source"]
    (tmp_path / "old-own.json").write_text(json.dumps(own))
    capsys.readouterr()
    assert main(["validate", str(tmp_path / "old-own.json")]) == 2
    assert "unknown problem 'wall'" in capsys.readouterr().err
    rc, report = _validate(tmp_path / "old-own.json", capsys, "--problem", str(own_problem))
    assert rc == 0, report["failures"]


def _simple_plan(**changes) -> dict:
    q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    raw = {"success": True, "problem": "simple", "robot": "panda",
           "tasks": [{"kind": "placement", "foliation": "start_placement",
                      "manifold": "start_placement[0]", "X_WorldObject": np.eye(4).tolist(),
                      "path": [q, q]}], "problem_source": source_record("simple")}
    raw.update(changes)
    return raw


def test_an_edited_carried_problem_fails_its_digest(built_problems) -> None:
    built_problems("simple")
    raw = _simple_plan()
    assert problem_for_plan(plan_from_dict(raw)).name == "simple"
    raw["problem_source"]["spec"]["description"] = "edited after the solve"
    with pytest.raises(PlanError, match="problem_source.digest"):
        problem_for_plan(plan_from_dict(raw))


def test_a_plan_of_another_robot_is_refused(built_problems, tmp_path: Path, capsys) -> None:
    built_problems("simple")
    raw = _simple_plan(robot_digest="0123456789abcdef")
    with pytest.raises(PlanError, match="robot_digest"):
        problem_for_plan(plan_from_dict(raw))
    (tmp_path / "p.json").write_text(json.dumps(raw))
    assert main(["validate", str(tmp_path / "p.json")]) == 2
    assert "robot_digest" in capsys.readouterr().err


@pytest.mark.parametrize("bad, field", [
    ("not a record", "problem_source"),
    ({"spec": [], "file": None, "digest": "0" * 16}, "problem_source.spec"),
    ({"spec": {}, "file": 3, "digest": "0" * 16}, "problem_source.file"),
    ({"spec": {}, "file": None, "digest": "xyz"}, "problem_source.digest")])
def test_a_malformed_problem_source_names_the_field(bad: object, field: str) -> None:
    with pytest.raises(PlanError, match=re.escape(field)):
        plan_from_dict(_simple_plan(problem_source=bad))
