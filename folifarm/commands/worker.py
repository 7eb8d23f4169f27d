"""``folifarm worker [--count N]``: worker processes joining a farm's coordinator."""

from __future__ import annotations

import argparse
import os

from folifarm.commands.zenoh_args import add_zenoh_arguments, flags_from_args
from folifarm.shared.errors import FolifarmError
from folifarm.shared.zenoh_config import DEFAULT_ENDPOINT


def _run(args: argparse.Namespace) -> int:
    from folifarm.farm import run_workers

    if args.count < 1:
        raise FolifarmError("--count must be at least 1")
    return run_workers(flags_from_args(args), args.count)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "worker", help="run motion-planning worker processes for a farm",
        description="Start N worker processes (Zenoh clients of the coordinator, default "
        f"--connect {DEFAULT_ENDPOINT}). They wait for the coordinator if it is not up yet "
        "and reconnect after it restarts. Ctrl-C stops them.")
    p.add_argument("--count", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: one per core)")
    add_zenoh_arguments(p)
    p.set_defaults(func=_run)
