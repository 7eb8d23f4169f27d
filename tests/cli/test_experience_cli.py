"""``folifarm solve … --experience DIR`` end to end on ``simple`` (--local): the counts are
saved after a run and loaded by the next; bad experience is refused with exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from folifarm.cli import main
from folifarm.coordinator.experience import experience_summary


def _solve(capsys, *extra: str) -> tuple[int, dict | None, str]:
    rc = main(["solve", "simple", "--local", "--seed", "1", "--json", "--max-loops", "30",
               *extra])
    out = capsys.readouterr()
    lines = out.out.strip().splitlines()
    return rc, (json.loads(lines[-1]) if lines else None), out.err


@pytest.mark.slow  # two local solves of simple
def test_solve_saves_and_loads_experience(tmp_path: Path, capsys, built_problems) -> None:
    problem = built_problems("simple")
    d = tmp_path / "xp"
    rc, first, err = _solve(capsys, "--experience", str(d))
    assert rc == 0 and first["success"], err
    assert "loaded" not in err and "counts saved" in err
    header = experience_summary(d, problem)
    assert header["runs"] == 1 and header["samples"] > 0
    rc, second, err = _solve(capsys, "--experience", str(d), "--planner", "mdp-repmap")
    assert rc == 0 and second["success"], err
    assert "experience: loaded" in err
    assert experience_summary(d, problem)["runs"] == 2
    assert experience_summary(d, problem)["samples"] > header["samples"]


def test_solve_refuses_bad_experience(tmp_path: Path, capsys) -> None:
    d = tmp_path / "xp"
    d.mkdir()
    rc, out, err = _solve(capsys, "--experience", str(d), "--planner", "mtg")
    # --json: the error as a JSON object on stdout, the text line on stderr
    assert rc == 2 and out is not None and out["error"] == "bad_input" and not out["success"]
    assert "keeps no RepMap counts" in out["message"]
    assert err.count("\n") == 1 and "keeps no RepMap counts" in err
    corrupt = d / "simple.experience.npz"
    corrupt.write_bytes(b"PK\x03\x04 truncated")
    rc, out, err = _solve(capsys, "--experience", str(d))
    assert rc == 2 and out is not None and "left in place" in out["message"]
    assert err.startswith("folifarm: error: experience file") and "left in place" in err
    assert "Traceback" not in err and err.count("\n") == 1
    assert corrupt.read_bytes() == b"PK\x03\x04 truncated"
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    rc, _, err = _solve(capsys, "--experience", str(not_a_dir))
    assert rc == 2 and "not a directory" in err
