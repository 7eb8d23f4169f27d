"""The ``folifarm`` command line: a thin composition of the command modules.

Each module in :mod:`folifarm.commands` exposes ``register(subparsers)``; no algorithm lives
here. :func:`main` imports only the module of the command it runs (``folifarm --help`` lists
the commands from :data:`COMMANDS` and imports none), so start-up costs what that command
needs. Errors a user can cause (:class:`FolifarmError`, bad arguments) become one line on
stderr and exit code 2; with ``--json`` also a JSON object on stdout (see :func:`_json_error`).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence

from folifarm import __version__
from folifarm.shared.errors import FolifarmError

COMMANDS = {
    "problems": "list the shipped problems or show what one builds",
    "solve": "plan a problem end to end (task planner + motion planner)",
    "bench": "benchmarks (motion planner, farm, the paper's experiment)",
    "roadmap": "build or describe a robot's repetition roadmap",
    "robots": "list the robot presets or show a description",
    "coordinator": "run the farm coordinator (Zenoh router) without local workers",
    "worker": "run motion-planning worker processes for a farm",
    "up": "start a farm: coordinator (Zenoh router) plus local workers",
    "client": "submit problems to a running farm or read its status",
    "validate": "execute a plan under physics (SAPIEN, CPU) and check it",
    "view": "an offline browser viewer (three.js) of a plan, and still images",
    "secure": "manage a secure farm's credentials",
}
"""Each command's one-line help, as its module registers it (a test checks they agree)."""
COMMAND_MODULES = tuple(COMMANDS)


def _command_of(argv: Sequence[str]) -> str | None:
    """The command ``argv`` runs (its first word that names one), if any."""
    return next((a for a in argv if a in COMMANDS), None)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole parser; ``only``: import and register that command's module alone (the
    others are listed by name and help)."""
    parser = _Parser(
        prog="folifarm",
        description=("Distributed task-and-motion planning for foliated manipulation problems "
                     "with the Foliated Repetition Roadmap (Hu, Iyer, Christensen)."),
    )
    parser.add_argument("--version", action="version", version=f"folifarm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        if only is not None and name != only:
            sub.add_parser(name, help=COMMANDS[name], add_help=False)
            continue
        try:
            module = importlib.import_module(f"folifarm.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"folifarm.commands.{name}":
                continue
            raise
        module.register(sub)
    return parser


class _UsageError(Exception):
    def __init__(self, parser: argparse.ArgumentParser, message: str) -> None:
        self.parser = parser
        super().__init__(message)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors reach :func:`main` (to be printed as JSON
    under ``--json``) instead of exiting from inside ``parse_args``."""

    def error(self, message: str):  # type: ignore[override]
        raise _UsageError(self, message)


def _json_error(code: str, message: str) -> None:
    """The error object a ``--json`` caller reads on stdout (the text line stays on stderr):
    ``{"success": false, "status": "error", "error": CODE, "message": ...}``."""
    print(json.dumps({"success": False, "status": "error", "error": code,
                      "message": message}), flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; returns the exit code (0 ok, 1 not solved, 2 bad input or a
    refusal, 3 no coordinator answered or it went away, 130 interrupted). With ``--json``,
    errors are also one JSON object on stdout."""
    argv = list(sys.argv[1:] if argv is None else argv)
    as_json = "--json" in argv
    parser = build_parser(only=_command_of(argv) or "")
    try:
        args = parser.parse_args(argv)
        as_json = getattr(args, "json", None) is True  # the flag, not `bench --json OUT`
        return int(args.func(args) or 0)
    except _UsageError as exc:  # also a command's own parser.error(...)
        exc.parser.print_usage(sys.stderr)
        print(f"{exc.parser.prog}: error: {exc}", file=sys.stderr)
        if as_json:
            _json_error("usage", f"{exc.parser.prog}: {exc}")
        raise SystemExit(2) from None  # as argparse itself exits on a usage error
    except FolifarmError as exc:
        print(f"folifarm: error: {exc}", file=sys.stderr)
        if as_json:
            code = getattr(exc, "code", "bad_input")  # a farm's refusal: its ErrorCode
            _json_error(str(getattr(code, "value", code or "no_answer")), str(exc))
        return int(getattr(exc, "exit_code", 2))
    except KeyboardInterrupt:
        print("folifarm: interrupted", file=sys.stderr)
        if as_json:
            _json_error("interrupted", "interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
