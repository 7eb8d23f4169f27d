"""A worker process exits when the process that started it dies (no orphans).

:func:`watch_parent` polls the parent pid every ``period`` s from a daemon thread; when
the parent is gone (the process was re-parented: ``os.getppid()`` changed, e.g. after a
``kill -9`` of ``folifarm up``) it asks the worker to stop and, if it has not exited
``grace`` s later, ends the process. Polling the pid (not Linux's
``prctl(PR_SET_PDEATHSIG)``) because the death signal fires when the *thread* that
spawned the child exits, not its process, and it is portable. A parent that died before
the watch started is detected too (the expected parent pid is the spawning process's).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable

log = logging.getLogger("folifarm.worker")

ORPHANED_EXIT_CODE = 70
"""Exit status of a worker ended because its parent died and it did not stop in time."""


def expected_parent() -> int:
    """The pid of the process that spawned this one (``multiprocessing`` parent, else the
    current parent)."""
    parent = multiprocessing.parent_process()
    return parent.pid if parent is not None and parent.pid else os.getppid()


def watch_parent(on_orphaned: Callable[[], None], period: float = 0.5,
                 grace: float = 10.0, parent: int | None = None) -> threading.Thread:
    """Start the watch (see the module docstring); returns its daemon thread."""
    ppid = expected_parent() if parent is None else parent

    def loop() -> None:
        while os.getppid() == ppid:
            time.sleep(period)
        log.warning("parent process %d is gone: stopping", ppid)
        try:
            on_orphaned()
        finally:
            time.sleep(grace)
            os._exit(ORPHANED_EXIT_CODE)

    t = threading.Thread(target=loop, daemon=True, name="lifeline")
    t.start()
    return t
