"""``folifarm bench mbm`` end to end on two copied MotionBenchMaker requests (CI).

The files come from ``tests/data/mbm/`` (MotionBenchMaker, Apache License 2.0)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from folifarm.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "mbm"


def _layout(root: Path) -> None:
    for scenario, k in (("cage", 1), ("table_under_pick", 3)):
        d = root / f"{scenario}_panda"
        d.mkdir(parents=True)
        for kind in ("scene", "request"):
            shutil.copy(DATA / f"{scenario}_{kind}{k:04d}.yaml", d / f"{kind}0001.yaml")


@pytest.mark.slow
def test_bench_mbm_writes_the_report(tmp_path, capsys):
    _layout(tmp_path / "mbm")
    out = tmp_path / "mbm.json"
    assert main(["bench", "mbm", str(tmp_path / "mbm"), "--scenarios", "cage",
                 "table_under_pick", "--requests", "1", "--time-limit", "10", "--json",
                 str(out), "--no-progress", "--no-mplib", "--markdown",
                 str(tmp_path / "mbm.md")]) == 0
    report = json.loads(out.read_text())
    md = (tmp_path / "mbm.md").read_text().splitlines()
    assert md[0].startswith("| scenario | planner | solved |")
    assert any(line.startswith("| **total** | folifarm | 1/2 | 1 |") for line in md)
    assert set(report) >= {"planners", "by_scenario", "time_limit", "requests"}
    assert report["time_limit"] == 10.0 and report["requests"] == [1]
    assert report["finger_openings"] == [0.065]
    for name in ("folifarm", "ompl-rrtconnect"):
        st = report["planners"][name]
        assert set(st) == {"attempted", "solved", "dense_valid", "median_seconds",
                           "p90_seconds", "median_path_length"}
        assert st["attempted"] == 2 and st["solved"] <= 1  # the refused one is not solved
        assert st["dense_valid"] <= st["solved"]
        assert report["by_scenario"]["table_under_pick"][name]["solved"] == 0
    # cage 1 is easy for folifarm (well under 1 s idle; the 10 s limit is for a loaded
    # 2-core machine: at load 6 it missed a 3 s one)
    assert report["planners"]["folifarm"]["solved"] == 1
    assert report["planners"]["folifarm"]["dense_valid"] == 1
    (refused,) = report["refused"]
    assert "panda_joint4" in refused["reason"] and refused["scenario"] == "table_under_pick"
    assert "refused table_under_pick" in capsys.readouterr().out


def test_bench_mbm_bad_arguments(tmp_path, capsys):
    assert main(["bench", "mbm", str(tmp_path / "nowhere")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["bench", "mbm", str(tmp_path), "--scenarios", "kitchen"]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert main(["bench", "mbm", str(tmp_path), "--requests", "5-2"]) == 2
    assert "bad request range" in capsys.readouterr().err
    assert main(["bench", "mbm", str(tmp_path), "--scenarios", "box"]) == 2
    assert "box_panda" in capsys.readouterr().err
