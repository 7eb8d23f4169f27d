"""The shared Zenoh command-line flags (``--connect``, ``--listen``, ``--mode``,
``--config FILE``, ``--prefix``) of the farm's sub-commands, turned into the library's
typed :class:`~folifarm.shared.zenoh_config.ZenohFlags`."""

from __future__ import annotations

import argparse

from folifarm.shared.keys import DEFAULT_PREFIX
from folifarm.shared.zenoh_config import DEFAULT_ENDPOINT, ZenohFlags, ZenohMode


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the shared Zenoh flags to a sub-command's parser."""
    g = parser.add_argument_group("zenoh")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help=f"endpoint to connect to, e.g. {DEFAULT_ENDPOINT} (repeatable)")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    g.add_argument("--mode", choices=[m.value for m in ZenohMode], default=None,
                   help="zenoh session mode (default depends on the command)")
    g.add_argument("--config", dest="zenoh_config", metavar="FILE", default=None,
                   help="zenoh json5 config file (flags override its entries)")
    g.add_argument("--prefix", default=DEFAULT_PREFIX,
                   help=f"key-expression prefix of the farm (default {DEFAULT_PREFIX})")


def flags_from_args(args: argparse.Namespace) -> ZenohFlags:
    """The :class:`ZenohFlags` of parsed arguments (see :func:`add_zenoh_arguments`)."""
    return ZenohFlags(connect=tuple(args.connect), listen=tuple(args.listen),
                      mode=None if args.mode is None else ZenohMode(args.mode),
                      config_file=args.zenoh_config, prefix=args.prefix)
