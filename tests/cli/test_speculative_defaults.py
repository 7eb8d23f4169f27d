"""Speculative dispatch is on by default where there are workers to use it (issue 14: "off
with a flag for the paper-faithful protocol"); the paper's experiment stays faithful."""

from __future__ import annotations

import pytest

from folifarm.cli import build_parser, main


@pytest.mark.parametrize(("argv", "expected"), [
    (["coordinator"], True), (["coordinator", "--no-speculative"], False),
    (["up"], True), (["up", "--no-speculative"], False),
    (["solve", "simple"], None), (["solve", "simple", "--no-speculative"], False),
    (["solve", "simple", "--speculative"], True),
])
def test_cli_defaults(argv: list[str], expected: bool | None) -> None:
    assert build_parser().parse_args(argv).speculative is expected


def test_bench_paper_stays_paper_faithful() -> None:
    args = build_parser().parse_args(["bench", "paper", "--out", "x"])
    assert args.speculative is False


def test_local_solve_refuses_an_explicit_speculative(capsys: pytest.CaptureFixture) -> None:
    assert main(["solve", "simple", "--local", "--speculative"]) == 2
    assert "--speculative needs the worker farm" in capsys.readouterr().err
