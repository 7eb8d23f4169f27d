"""One helper building a :class:`zenoh.Config` from the typed :class:`ZenohFlags` (what the
shared command-line flags ``--connect``, ``--listen``, ``--mode``, ``--config FILE``,
``--prefix`` give; the argparse side is :mod:`folifarm.commands.zenoh_args`).

Defaults: multicast scouting **off** (endpoints are explicit), and — for sessions that need
a router (``wait_for_router``) — ``connect/timeout_ms = -1`` so that a worker or client
started before the coordinator blocks in ``open()`` until it appears, and reconnects by
itself after a coordinator restart. A ``--config`` file is loaded first; the flags override
its entries; multicast scouting stays as the file says when a file is given.

Shared memory is **off** (``transport/shared_memory/enabled = false``) unless a
``--config`` file sets ``transport/shared_memory`` itself: with Zenoh 1.10's implicit
shared-memory transport (payloads over 3 KB on loopback), a loaded receiver sometimes gets
a payload partly overwritten by the sender's next messages (``docs/shm.md``: the
reproduction), and the pools of killed processes stay in ``/dev/shm``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from folifarm.shared.errors import FolifarmError
from folifarm.shared.keys import DEFAULT_PREFIX

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


class ZenohMode(StrEnum):
    PEER = "peer"
    CLIENT = "client"
    ROUTER = "router"


@dataclass(frozen=True)
class ZenohFlags:
    """The shared Zenoh flags, picklable (worker processes rebuild their config from it).

    ``lease_ms``: transport lease (a hung peer is dropped after it); ``None`` keeps Zenoh's
    default (10 s).
    """

    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    mode: ZenohMode | None = None
    config_file: str | None = None
    prefix: str = DEFAULT_PREFIX
    lease_ms: int | None = None

    def with_defaults(self, *, mode: ZenohMode | None = None, connect: tuple[str, ...] = (),
                      listen: tuple[str, ...] = ()) -> ZenohFlags:
        """These flags, with ``mode``/``connect``/``listen`` filled in where unset."""
        return ZenohFlags(connect=self.connect or connect, listen=self.listen or listen,
                          mode=self.mode or mode, config_file=self.config_file,
                          prefix=self.prefix, lease_ms=self.lease_ms)


def build_config(flags: ZenohFlags, *, wait_for_router: bool = False):  # -> zenoh.Config
    """A :class:`zenoh.Config` for ``flags`` (see the module docstring)."""
    import zenoh

    if flags.config_file:
        path = Path(flags.config_file)
        if not path.is_file():
            raise FolifarmError(f"zenoh config file {path} not found")
        try:
            config = zenoh.Config.from_file(str(path))
        except Exception as exc:  # zenoh raises its own ZError
            raise FolifarmError(f"zenoh config file {path}: {exc}") from exc
    else:
        config = zenoh.Config()
        config.insert_json5("scouting/multicast/enabled", "false")
    try:
        if not shm_configured(flags):
            config.insert_json5("transport/shared_memory/enabled", "false")
        if flags.mode is not None:
            config.insert_json5("mode", json.dumps(flags.mode.value))
        if flags.connect:
            config.insert_json5("connect/endpoints", json.dumps(list(flags.connect)))
        if flags.listen:
            config.insert_json5("listen/endpoints", json.dumps(list(flags.listen)))
        if wait_for_router:
            config.insert_json5("connect/timeout_ms", "-1")
        if flags.lease_ms is not None:
            config.insert_json5("transport/link/tx/lease", str(int(flags.lease_ms)))
            config.insert_json5("transport/link/tx/keep_alive", "4")
    except Exception as exc:
        raise FolifarmError(f"invalid zenoh setting: {exc}") from exc
    return config


def shm_configured(flags: ZenohFlags) -> bool:
    """Whether the ``--config`` file sets ``transport/shared_memory`` (then it decides)."""
    if not flags.config_file:
        return False
    try:
        text = Path(flags.config_file).read_text()
    except OSError:
        return False
    return "shared_memory" in text




def worker_id_prefix(flags: ZenohFlags) -> str | None:
    """The worker identity of a secure set-up's ``--config`` file (``worker.json5``: the
    shared ``worker``; ``worker-NAME.json5`` from ``folifarm secure add-worker NAME``):
    its user name, which starts every worker id of the processes using it (the router's
    access control lets that user speak only for ids ``NAME-…``). ``None``: no such
    identity (no config, no user, or the ``client`` role's)."""
    user = session_user(flags)
    return user if user is not None and user != "client" else None


def session_user(flags: ZenohFlags) -> str | None:
    """The user name the ``--config`` file authenticates as (``transport/auth/usrpwd``),
    or ``None`` (no config, or no authentication: a plain farm)."""
    if not flags.config_file:
        return None
    try:
        import zenoh

        user = json.loads(zenoh.Config.from_file(flags.config_file)
                          .get_json("transport/auth/usrpwd/user"))
    except Exception:  # noqa: BLE001 - unreadable here: open_session reports it
        return None
    return user if isinstance(user, str) and user else None


def open_session(flags: ZenohFlags, *, wait_for_router: bool = False):  # -> zenoh.Session
    """Open a Zenoh session for ``flags``; a failure becomes a :class:`FolifarmError`."""
    import zenoh

    config = build_config(flags, wait_for_router=wait_for_router)
    try:
        return zenoh.open(config)
    except Exception as exc:
        raise FolifarmError(f"cannot open zenoh session ({flags.mode or 'default mode'}, "
                            f"connect={list(flags.connect)}, listen={list(flags.listen)}): "
                            f"{exc}") from exc
