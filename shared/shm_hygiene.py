"""Stale Zenoh shared-memory segments: find and remove the ``*.zenoh`` files in
``/dev/shm`` that no live process maps any more (left by killed processes; issue 14).

Shared memory is off in folifarm's own Zenoh configuration (:mod:`.zenoh_config`), so our
processes create none; a farm whose ``--config`` turns it on calls
:func:`clean_stale_segments` when its coordinator or workers stop. A segment is removed
only when it is ours (owned by this user), older than ``min_age`` s, and no readable
``/proc/<pid>/maps`` names it (a process whose maps cannot be read — a container's init —
is skipped: its files are not Zenoh segments of ours).
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

log = logging.getLogger("folifarm.shm")

SHM_ROOT = Path("/dev/shm")
SUFFIX = ".zenoh"


def mapped_files(proc: Path = Path("/proc")) -> set[str]:
    """Every file path mapped by a live process whose maps this process may read."""
    out: set[str] = set()
    for d in proc.iterdir():
        if not d.name.isdigit():
            continue
        try:
            text = (d / "maps").read_text()
        except OSError:  # exited meanwhile, or not readable by us
            continue
        for line in text.splitlines():
            parts = line.split(maxsplit=5)
            if len(parts) == 6:
                out.add(parts[5].removesuffix(" (deleted)"))
    return out


def stale_segments(root: Path = SHM_ROOT, min_age: float = 60.0,
                   mapped: set[str] | None = None) -> list[Path]:
    """Our ``*.zenoh`` segments under ``root`` older than ``min_age`` s that no process
    maps (``mapped``: the mapped paths, read from ``/proc`` when not given)."""
    if mapped is None:
        mapped = mapped_files()
    uid = os.getuid()
    now = time.time()
    out = []
    for f in sorted(root.glob(f"*{SUFFIX}")):
        try:
            st = f.stat()
        except FileNotFoundError:
            continue
        if st.st_uid == uid and now - st.st_mtime >= min_age and str(f) not in mapped:
            out.append(f)
    return out


def clean_stale_segments(root: Path = SHM_ROOT, min_age: float = 60.0,
                         mapped: set[str] | None = None) -> int:
    """Remove :func:`stale_segments`; returns how many were removed."""
    n = 0
    for f in stale_segments(root, min_age, mapped):
        try:
            os.unlink(f)
            n += 1
        except OSError as exc:
            log.debug("cannot remove %s: %s", f, exc)
    if n:
        log.info("removed %d stale shared-memory segments from %s", n, root)
    return n
