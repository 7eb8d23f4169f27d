"""``folifarm up [--workers N] [--listen ENDPOINT]``: coordinator + local workers."""

from __future__ import annotations

import argparse
import os

from folifarm.commands.coordinator import (
    add_dispatch_arguments,
    add_experience_argument,
    dispatch_options,
    experience_dir,
)
from folifarm.commands.zenoh_args import add_zenoh_arguments, flags_from_args
from folifarm.shared.errors import FolifarmError
from folifarm.shared.zenoh_config import DEFAULT_ENDPOINT


def _run(args: argparse.Namespace) -> int:
    from folifarm.farm import run_up

    if args.workers < 0:
        raise FolifarmError("--workers must not be negative")
    return run_up(flags_from_args(args), args.workers, dispatch_options(args), args.secure,
                  experience_dir(args), speculative=args.speculative)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "up", help="start a farm: coordinator (Zenoh router) plus local workers",
        description="Start the coordinator as a Zenoh router (default --listen "
        f"{DEFAULT_ENDPOINT}) and N local worker processes; print the endpoint and stay up "
        "until Ctrl-C. Clients: 'folifarm client solve PROBLEM --connect ENDPOINT'.")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: one per core)")
    p.add_argument("--secure", metavar="DIR", default=None,
                   help="TLS + user/password authentication + access control per role, "
                   "from the set-up in DIR (made there when DIR is empty: CA, certificate, "
                   "passwords, router/worker/client configs; default endpoint "
                   "tls/127.0.0.1:7447). Clients: --config DIR/client.json5. See "
                   "deploy/README.md")
    add_dispatch_arguments(p)
    add_experience_argument(p)
    p.add_argument("--speculative", action=argparse.BooleanOptionalAction, default=True,
                   help="the coordinator plans requests that do not say otherwise with "
                   "speculative dispatch (beyond the paper); on by default, "
                   "--no-speculative: the paper's loop")
    add_zenoh_arguments(p)
    p.set_defaults(func=_run)
