"""Every script in ``examples/`` runs to exit 0 as a user would run it (a subprocess, from
the repository root); this is how CI runs the examples."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name: str, *args: str, timeout: float = 600) -> str:
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=EXAMPLES.parent,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{name}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_every_example_is_tested() -> None:
    tested = {"solve_simple.py", "own_problem.py", "farm_client.py", "validate_and_view.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


@pytest.mark.slow
def test_solve_simple() -> None:
    assert "simple: solved" in _run("solve_simple.py")


@pytest.mark.slow
def test_own_problem() -> None:
    out = _run("own_problem.py")
    assert "past-the-box" in out and "mtg-repmap: solved" in out


@pytest.mark.slow
def test_farm_client() -> None:
    out = _run("farm_client.py")
    assert "simple: solved" in out and "simple-obstacles: solved" in out
    assert "in flight:" in out  # the client followed the two plans while they ran


@pytest.mark.slow
def test_validate_and_view(tmp_path: Path) -> None:
    out = _run("validate_and_view.py", str(tmp_path))
    assert "executes under physics: True" in out
    assert (tmp_path / "plan.html").stat().st_size > 100_000
