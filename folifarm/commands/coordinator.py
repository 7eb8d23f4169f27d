"""``folifarm coordinator``: the farm's coordinator (a Zenoh router by default)."""

from __future__ import annotations

import argparse

from folifarm.commands.zenoh_args import add_zenoh_arguments, flags_from_args
from folifarm.shared.errors import FolifarmError
from folifarm.shared.zenoh_config import DEFAULT_ENDPOINT


def dispatch_options(args: argparse.Namespace):  # -> DispatchOptions
    from folifarm.coordinator.dispatch import DispatchOptions

    if not args.heartbeat_timeout > 0:
        raise FolifarmError("--heartbeat-timeout must be positive")
    return DispatchOptions(heartbeat_timeout=args.heartbeat_timeout)


def add_dispatch_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--heartbeat-timeout", type=float, default=3.0, metavar="SECONDS",
                   help="a worker silent this long counts as hung; its job is requeued "
                   "(default 3)")


def add_experience_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--experience", metavar="DIR", default=None,
                   help="keep the RepMap planners' counts between plan requests and runs: "
                   "each request loads what earlier runs of its problem learned from DIR and "
                   "adds its own counts after planning (concurrent requests merge)")


def experience_dir(args: argparse.Namespace) -> str | None:
    from pathlib import Path

    d = getattr(args, "experience", None)
    if d is not None and Path(d).exists() and not Path(d).is_dir():
        raise FolifarmError(f"--experience {d} is not a directory")
    return d


def _run(args: argparse.Namespace) -> int:
    from folifarm.farm import run_coordinator

    return run_coordinator(flags_from_args(args), dispatch_options(args), args.state,
                           experience_dir(args), speculative=args.speculative)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "coordinator", help="run the farm coordinator (Zenoh router) without local workers",
        description="Serve the farm's job queue and query API (<prefix>/plan, "
        f"<prefix>/status). Default: router mode, --listen {DEFAULT_ENDPOINT}. Workers join "
        "with 'folifarm worker --connect ENDPOINT'. Ctrl-C stops.")
    add_dispatch_arguments(p)
    p.add_argument("--state", metavar="DIR", default=None,
                   help="keep the plans in flight in DIR: after a crash and restart with the "
                   "same DIR, a client sending the same request again is told (error "
                   "'interrupted') that it was not resumed; sending it once more plans it")
    add_experience_argument(p)
    p.add_argument("--speculative", action=argparse.BooleanOptionalAction, default=True,
                   help="plan requests that do not say otherwise with speculative dispatch "
                   "(beyond the paper: idle workers also plan the next-best task sequences, "
                   "the first complete one wins); on by default, --no-speculative: the "
                   "paper's loop. A client chooses per request with "
                   "`client solve --speculative/--no-speculative`")
    add_zenoh_arguments(p)
    p.set_defaults(func=_run)
