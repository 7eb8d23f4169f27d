"""The ``folifarm`` command line: a thin composition of the command modules.

Each module in :mod:`folifarm.commands` exposes ``register(subparsers)``; no algorithm lives
here. Errors a user can cause (:class:`FolifarmError`) become one line on stderr and exit
code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from folifarm import __version__
from folifarm.shared.errors import FolifarmError

COMMAND_MODULES = ("problems", "solve", "bench", "roadmap", "coordinator", "worker", "up", "client",
                   "validate", "view")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="folifarm",
        description=("Distributed task-and-motion planning for foliated manipulation problems "
                     "with the Foliated Repetition Roadmap (Hu, Iyer, Christensen)."),
    )
    parser.add_argument("--version", action="version", version=f"folifarm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"folifarm.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"folifarm.commands.{name}":
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FolifarmError as exc:
        print(f"folifarm: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("folifarm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
