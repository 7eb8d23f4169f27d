"""A roadmap per robot (issue 24, item 3): ``folifarm roadmap build --robot``, the roadmap
of the problem's robot chosen for the RepMap planners, the one-line error of a robot
without one, and the cache hit of a second build. Real models and real builds; the
suite's small UR5 roadmap is the session fixture ``ur5_roadmap`` (tests/conftest.py)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from folifarm.cli import main
from folifarm.coordinator.roadmap import (
    MissingRoadmapError,
    Roadmap,
    default_roadmap_path,
    roadmap_cache_path,
    roadmap_for,
)
from folifarm.coordinator.solving import SolveCache
from folifarm.roadmaps import ensure_roadmap, robot_from_source
from folifarm.shared.errors import FolifarmError
from folifarm.shared.robot_presets import panda, ur5

SMALL = ["--paths", "60", "--workers", "2", "--subsample", "3000", "--max-iter", "30",
         "--seed", "2"]


def _fixture_flags() -> list[str]:
    from tests.conftest import ur5_roadmap_options

    o = ur5_roadmap_options()
    return ["--paths", str(o.n_paths), "--workers", "1", "--subsample", str(o.subsample),
            "--max-iter", str(o.max_iter), "--seed", str(o.seed)]


def test_missing_roadmap_is_one_line_and_exit_2(cache_without_roadmaps, built_problems,
                                                capsys) -> None:
    built_problems("simple-ur5")  # built before: only the roadmap is missing
    capsys.readouterr()
    assert main(["solve", "simple-ur5", "--local"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert f"no roadmap for robot 'ur5' (digest {ur5().digest})" in line
    assert "`folifarm roadmap build --robot ur5` (about " in line and " min on " in line
    assert "--build-roadmap" in line
    # the same for the API and the farm's coordinator (both plan through a SolveCache)
    with pytest.raises(MissingRoadmapError, match="roadmap build --robot ur5"):
        SolveCache().roadmap(ur5())


def test_panda_uses_the_shipped_roadmap_whatever_its_opening(cache_without_roadmaps) -> None:
    shipped = default_roadmap_path()
    for robot in (panda(), panda(0.03)):
        rm = SolveCache().roadmap(robot)
        assert rm.metadata.robot == "panda" and rm.dof == 7
    assert roadmap_for(panda(0.03)).metadata.n_paths == Roadmap.load(shipped).metadata.n_paths
    assert not (cache_without_roadmaps / "roadmaps").exists()


def test_building_the_panda_is_a_cache_hit_on_the_shipped_file(capsys) -> None:
    t0 = time.perf_counter()
    assert main(["roadmap", "build", "--robot", "panda"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and out[0].startswith(f"cache hit: {default_roadmap_path()}")
    assert time.perf_counter() - t0 < 10


def test_robot_from_a_preset_a_problem_file_or_a_description_file(tmp_path: Path) -> None:
    from folifarm.coordinator.construction.builder import resolve_problem_file

    assert robot_from_source("ur5").digest == ur5().digest
    assert robot_from_source(str(resolve_problem_file("simple-ur5"))).digest == ur5().digest
    assert robot_from_source("simple").digest == panda().digest
    u = ur5()
    desc = tmp_path / "arm.yaml"
    desc.write_text(json.dumps({
        "name": "my_ur5", "urdf": str(u.urdf), "srdf": str(u.srdf),
        "package_dirs": [str(p) for p in u.package_dirs], "base_link": u.base_link,
        "tool_frame": {"frame": u.tool_frame.frame, "xyz": list(u.tool_frame.xyz)},
        "arm_joints": list(u.arm_joints), "home": list(u.home),
        "gripper": {"parallel_jaw": {"mount_frame": "tool0", "palm": [0.04, 0.11, 0.03],
                                     "finger": [0.02, 0.01, 0.05], "max_opening_m": 0.085,
                                     "opening_m": 0.08}}}))
    mine = robot_from_source(str(desc))
    assert mine.name == "my_ur5" and mine.preset is None and mine.digest != u.digest
    path = roadmap_cache_path(mine)
    assert path.name == f"my_ur5-{mine.digest}.npz" and path.parent.name == "roadmaps"
    with pytest.raises(FolifarmError, match="neither a preset"):
        robot_from_source(str(tmp_path / "nothing.yaml"))


def test_a_described_robot_without_roadmap_is_told_to_pass_its_file(cache_without_roadmaps,
                                                                     tmp_path) -> None:
    desc = tmp_path / "arm.yaml"
    desc.write_text("preset: ur5\n")
    robot = robot_from_source(str(desc))
    with pytest.raises(MissingRoadmapError) as err:
        roadmap_for(robot)
    assert "\n" not in str(err.value) and "roadmap build --robot ur5" in str(err.value)


def test_build_roadmap_and_roadmap_are_exclusive(capsys, tmp_path) -> None:
    assert main(["solve", "simple-ur5", "--local", "--build-roadmap",
                 "--roadmap", str(tmp_path / "x.npz")]) == 2
    assert "--build-roadmap" in capsys.readouterr().err


def test_second_build_is_a_cache_hit_and_info_describes_it(ur5_roadmap, capsys) -> None:
    assert ur5_roadmap == roadmap_cache_path(ur5())
    capsys.readouterr()
    t0 = time.perf_counter()
    assert main(["roadmap", "build", "--robot", "ur5", *_fixture_flags()]) == 0
    assert time.perf_counter() - t0 < 10
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and out[0].startswith(f"cache hit: {ur5_roadmap}"), out
    assert "60 paths" in out[0] and "--force" in out[0]
    assert main(["roadmap", "info", str(ur5_roadmap), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["robot"] == "ur5" and info["dof"] == 6 and info["n_paths"] == 60
    assert info["robot_digest"] == ur5().digest
    assert main(["roadmap", "info", str(ur5_roadmap)]) == 0
    assert f"robot ur5 (6 dof, digest {ur5().digest})" in capsys.readouterr().out
    # --build-roadmap's check: any roadmap of the robot serves, nothing is built
    done = ensure_roadmap(ur5(), progress=False, say=None)
    assert done.cached and done.path == ur5_roadmap


@pytest.mark.slow  # plans a 60-path UR5 dataset and fits a mixture (~15 s)
def test_build_for_ur5_into_the_cache_then_a_cache_hit(cache_without_roadmaps, capsys) -> None:
    assert main(["roadmap", "build", "--robot", "ur5", *SMALL, "--quiet"]) == 0
    path = roadmap_cache_path(ur5())
    assert path == cache_without_roadmaps / "roadmaps" / f"ur5-{ur5().digest}.npz"
    assert path.is_file() and not path.with_name(path.name + ".parts").exists()
    wrote = capsys.readouterr().out.strip().splitlines()
    assert len(wrote) == 1 and wrote[0].startswith(f"wrote {path}") and "paths " in wrote[0]
    rm = roadmap_for(ur5())
    assert rm.dof == 6 and rm.metadata.robot_digest == ur5().digest
    assert rm.metadata.n_paths == 60 and rm.metadata.joint_names == ur5().arm_joints
    t0 = time.perf_counter()
    assert main(["roadmap", "build", "--robot", "ur5", *SMALL]) == 0
    assert time.perf_counter() - t0 < 10
    hit = capsys.readouterr()
    assert hit.out.startswith("cache hit:") and len(hit.out.strip().splitlines()) == 1
    assert "building" not in hit.err


@pytest.mark.slow  # a local mtg-repmap solve of simple-ur5 (~40 s on 2 busy cores)
def test_simple_ur5_solves_with_mtg_repmap_on_its_roadmap(ur5_roadmap, built_problems,
                                                          capsys) -> None:
    built_problems("simple-ur5")
    capsys.readouterr()
    # --build-roadmap: the roadmap is there, so nothing is built
    rc = main(["solve", "simple-ur5", "--local", "--build-roadmap", "--json"])
    captured = capsys.readouterr()
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert rc == 0 and summary["success"] and summary["planner"] == "mtg-repmap", summary
    assert "building the roadmap" not in captured.err
