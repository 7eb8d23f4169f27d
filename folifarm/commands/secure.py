"""``folifarm secure add-worker DIR NAME``: credentials for one worker machine."""

from __future__ import annotations

import argparse


def _add_worker(args: argparse.Namespace) -> int:
    from folifarm.secure import add_worker

    path = add_worker(args.directory, args.name)
    print(f"worker {args.name}: {path} (keep it private; copy it to that machine and run "
          f"'folifarm worker --config {path.name}'); restart the coordinator to load its "
          "access-control rules")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "secure", help="manage a secure farm's credentials",
        description="Manage the secure set-up made by 'folifarm up --secure DIR' (or "
        "'python -m folifarm.secure DIR'); see deploy/README.md.")
    s = p.add_subparsers(dest="secure_command", metavar="ACTION")
    s.required = True
    a = s.add_parser(
        "add-worker", help="credentials for one worker alone",
        description="Give worker NAME a user and password of its own (DIR/users.txt), "
        "access-control rules that let it speak only for worker ids NAME-... (its "
        "heartbeats, liveliness tokens and execution checks; the router's DIR/router.json5) "
        "and DIR/worker-NAME.json5 for 'folifarm worker --config'. Restart the coordinator "
        "afterwards (it reads its rules at start).")
    a.add_argument("directory", metavar="DIR", help="the secure set-up")
    a.add_argument("name", metavar="NAME", help="letters, digits and _ (e.g. the host name)")
    a.set_defaults(func=_add_worker)
