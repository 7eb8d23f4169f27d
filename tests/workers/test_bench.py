"""``folifarm bench motion`` end to end with a tiny number of tasks (CI)."""

from __future__ import annotations

import json

import pytest

from folifarm.cli import main

pytest.importorskip("folifarm.coordinator.construction")


@pytest.mark.slow
def test_bench_motion_writes_the_report(tmp_path, capsys):
    out = tmp_path / "motion.json"
    assert main(["bench", "motion", "--tasks", "2", "--time-limit", "1.0", "--json", str(out),
                 "--no-progress"]) == 0
    report = json.loads(out.read_text())
    assert set(report["planners"]) == {"folifarm", "folifarm-biased",
                                       "ompl-rrtconnect-projected"}
    for stats in report["planners"].values():
        assert stats["tasks"] == 2
        for key in ("success_rate", "median_seconds", "p90_seconds", "median_path_length",
                    "samples_per_second", "dense_valid_rate"):
            assert key in stats
    ours = report["planners"]["folifarm"]
    if ours["solved"]:
        assert ours["dense_valid_rate"] == 1.0
    assert report["collision_checks_per_second"] > 0 and report["cores"] >= 1
    assert "folifarm-biased" in capsys.readouterr().out


def test_bench_motion_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "motion", "--tasks", "0"])
    with pytest.raises(SystemExit):
        main(["bench", "motion", "--time-limit", "nan"])
