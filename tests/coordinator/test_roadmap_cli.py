"""``folifarm roadmap build|info`` through the real CLI entry point."""

from __future__ import annotations

import json

import pytest

from folifarm.cli import main
from folifarm.coordinator.roadmap import Roadmap


@pytest.mark.slow  # plans a dataset and fits a mixture
def test_build_small_roadmap_then_info(tmp_path, capsys) -> None:
    out = tmp_path / "rm.npz"
    rc = main(["roadmap", "build", "--paths", "30", "--max-components", "8", "--subsample",
               "1200", "--max-iter", "30", "--workers", "2", "--seed", "4", "--out", str(out),
               "--quiet"])
    assert rc == 0
    assert out.is_file() and not (tmp_path / "rm.npz.parts").exists()
    rm = Roadmap.load(out)
    assert rm.metadata.n_paths == 30
    # 30 paths allow at most 3 components (10 paths each): no needle-thin per-path Gaussians
    assert rm.metadata.max_components == 3 and rm.metadata.gmm["requested_max_components"] == 8
    assert 1 <= rm.n_components <= 3 and rm.graph.largest_connected_fraction() == 1.0
    capsys.readouterr()
    assert main(["roadmap", "info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_paths"] == 30 and info["n_components"] == rm.n_components
    assert info["file_bytes"] == out.stat().st_size
    assert info["build_time_split"]["paths"] > 0 and info["build_seconds"] > 0
    assert main(["roadmap", "info", str(out)]) == 0
    assert "components" in capsys.readouterr().out


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    assert main(["roadmap", "info", str(tmp_path / "missing.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not found" in err[0]
    assert main(["roadmap", "build", "--paths", "1", "--out", str(tmp_path / "x.npz")]) == 2
    assert main(["roadmap", "build", "--paths", "10", "--workers", "0",
                 "--out", str(tmp_path / "x.npz")]) == 2
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["roadmap", "build", "--paths", "10", "--out", str(blocker / "x.npz")]) == 2
