"""The public API (:mod:`folifarm`, :mod:`folifarm.api`): its names, a cheap import, the
options validated once, and bad input as one line through the CLI."""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time

import pytest

import folifarm
from folifarm.cli import COMMANDS, build_parser, main
from folifarm.shared.errors import FolifarmError, OptionError

HEAVY = ("pinocchio", "coal", "numba", "zenoh", "sapien")


def _imported_after(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", f"{code}\nimport sys\n"
                          f"print([m for m in {HEAVY!r} if m in sys.modules])"],
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().replace("'", '"'))


def test_import_folifarm_loads_nothing_heavy() -> None:
    assert _imported_after("import folifarm") == []


def test_help_imports_no_command_module() -> None:
    code = ("import sys, contextlib, io\nfrom folifarm.cli import main\n"
            "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
            "    main(['--help'])")
    assert _imported_after(code) == []


def test_every_public_name_resolves() -> None:
    assert len(set(folifarm.__all__)) == len(folifarm.__all__)
    for name in folifarm.__all__:
        assert getattr(folifarm, name) is not None, name
    with pytest.raises(AttributeError):
        folifarm.make_task_planner  # noqa: B018 (internal: not in __all__)


def test_command_help_lines_match_their_modules() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in sub._choices_actions}
    assert {k: v for k, v in helps.items() if k in COMMANDS} == {
        k: v for k, v in COMMANDS.items() if k in helps}


def test_cli_planner_names_are_the_planners() -> None:
    from folifarm.commands import solve
    from folifarm.coordinator import planners

    assert solve.PLANNER_NAMES == planners.PLANNER_NAMES
    assert solve.DEFAULT_PLANNER == planners.DEFAULT_PLANNER


@pytest.mark.parametrize(("field", "value"), [
    ("seed", -5), ("seed", 1.5), ("seed", True), ("time_limit", 0), ("time_limit", float("nan")),
    ("wall_limit", -1.0), ("max_loops", 0), ("rho", 1.5), ("speculative_workers", 0),
    ("speculative", "yes"), ("informed_init", 1),
])
def test_solve_options_refuse_bad_values_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(OptionError) as exc:
        folifarm.SolveOptions(**{field: value})
    assert exc.value.field == field and str(exc.value).startswith(field)
    assert isinstance(exc.value, FolifarmError)


def test_solve_options_are_frozen_and_make_the_loop_options() -> None:
    o = folifarm.SolveOptions(seed=3, time_limit=1.5, wall_limit=9.0, max_loops=7)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.seed = 4  # type: ignore[misc]
    lo = o.loop_options()
    assert (lo.seed, lo.time_limit, lo.wall_limit, lo.max_loops, lo.rho) == (3, 1.5, 9.0, 7, 0.8)


@pytest.mark.parametrize("as_json", [False, True])
def test_negative_seed_is_one_line_and_exit_2(as_json: bool, capsys) -> None:
    argv = ["solve", "simple", "--local", "--seed", "-5"] + (["--json"] if as_json else [])
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert err.strip().count("\n") == 0 and "--seed" in err and "Traceback" not in err
    if as_json:
        reply = json.loads(out.strip().splitlines()[-1])
        assert reply["status"] == "error" and "--seed" in reply["message"]
    else:
        assert out == ""


def test_a_corrupt_experience_file_names_what_it_is_not(tmp_path) -> None:
    from folifarm.coordinator.experience import ExperienceError, _read

    path = tmp_path / "simple.experience.npz"
    for content in (b"not an archive at all", b"PK\x03\x04 truncated"):
        path.write_bytes(content)
        with pytest.raises(ExperienceError) as exc:
            _read(path, {})
        message = str(exc.value)
        assert "not a NumPy .npz archive" in message and "left in place" in message
        assert "pickle" not in message.lower()
        assert path.read_bytes() == content  # never touched


def test_solver_refuses_an_unknown_backend() -> None:
    with pytest.raises(FolifarmError, match="backend must be"):
        folifarm.Solver(backend="cloud")
    with pytest.raises(OptionError, match="workers"):
        folifarm.Solver(backend="local", workers=0)


@pytest.mark.slow
def test_total_seconds_is_the_process_wall_time(built_problems) -> None:
    built_problems("simple")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "folifarm.cli", "solve", "simple", "--local",
                           "--json", "--max-loops", "1"], capture_output=True, text=True,
                          timeout=300)
    outer = time.perf_counter() - t0
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    total = summary["total_seconds"]
    # from the process's start (/proc: 10 ms ticks) to the summary; what is left is
    # printing and the interpreter's exit
    assert total <= outer + 0.02
    assert outer - total < 1.0, (outer, total)


@pytest.mark.slow
def test_solve_through_the_api(built_problems) -> None:
    built_problems("simple")
    with folifarm.Solver(options=folifarm.SolveOptions(seed=1, max_loops=30)) as solver:
        first = solver.solve("simple")
        assert first.success and solver.problem("simple") is solver.problem("simple")
        assert solver.cache.roadmap() is solver.cache.roadmap()
