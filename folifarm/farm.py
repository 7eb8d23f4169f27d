"""Composition of the farm: a coordinator (Zenoh router) plus local worker processes.

* :class:`Farm` — the coordinator on a router session plus ``N`` spawned workers connected
  to it (what ``folifarm up`` runs, and the embedded farm of ``folifarm solve``).
* :func:`embedded_farm` — the farm of ``folifarm solve PROBLEM`` without ``--local``
  (:func:`folifarm.solve` with ``backend="farm"``): loopback only, one worker per core,
  for the one solve.
* :func:`run_coordinator`, :func:`run_workers`, :func:`run_up` — the blocking launchers of
  ``folifarm coordinator``, ``folifarm worker`` and ``folifarm up`` (until Ctrl-C/SIGTERM).
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from folifarm.coordinator.dispatch import DispatchOptions
from folifarm.coordinator.service import Coordinator
from folifarm.coordinator.solving import SolveOptions
from folifarm.shared.errors import FolifarmError
from folifarm.shared.keys import Keys
from folifarm.shared.zenoh_config import (
    DEFAULT_ENDPOINT,
    ZenohFlags,
    ZenohMode,
    open_session,
    shm_configured,
)
from folifarm.supervise import Supervisor
from folifarm.workers.process import WorkerOptions, start_workers, stop_workers


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def connect_endpoint(listen: str) -> str:
    """The endpoint a local process connects to for a listen endpoint (``0.0.0.0`` →
    ``127.0.0.1``, ``[::]`` → ``[::1]``)."""
    return listen.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")


class Farm:
    """A coordinator listening on ``flags.listen`` (router mode by default) and ``workers``
    local worker processes connected to its first endpoint. ``defaults`` (frozen; default
    :class:`SolveOptions`) and ``experience`` are the coordinator's
    (:class:`~folifarm.coordinator.service.Coordinator`): the default of requests that do
    not choose speculative dispatch, and the experience directory of RepMap counts."""

    def __init__(self, flags: ZenohFlags, workers: int,
                 dispatch: DispatchOptions | None = None,
                 worker: WorkerOptions | None = None, state_dir: str | None = None,
                 worker_config: str | None = None, *, defaults: SolveOptions | None = None,
                 experience: str | os.PathLike | None = None,
                 supervise: bool = False) -> None:
        flags = flags.with_defaults(mode=ZenohMode.ROUTER,
                                    listen=() if flags.connect else (DEFAULT_ENDPOINT,))
        self.flags = flags
        self.endpoint = flags.listen[0] if flags.listen else flags.connect[0]
        self.workers = workers
        wopts = worker or WorkerOptions()
        wopts = replace(wopts, flags=replace(
            wopts.flags, prefix=flags.prefix, connect=(connect_endpoint(self.endpoint),),
            config_file=worker_config or wopts.flags.config_file))
        self.worker_options = wopts
        # the workers first: they import and warm their kernels while the coordinator
        # starts (and, in one solve, while the problem and planner are loaded)
        self.processes = start_workers(wopts, workers) if workers > 0 else []
        try:
            session = open_session(flags)
            self.coordinator = Coordinator(session, Keys(flags.prefix), dispatch,
                                           owns_session=True, state_dir=state_dir,
                                           defaults=defaults, experience=experience)
        except BaseException:
            stop_workers(self.processes)
            raise
        #: ``supervise``: a thread restarts a worker process that dies (back-off as ``up``:
        #: :class:`~folifarm.supervise.Supervisor`), so an embedded farm keeps its workers
        self._stop_supervising = threading.Event()
        self._supervisor_thread: threading.Thread | None = None
        if supervise and self.processes:
            sup = Supervisor(lambda: start_workers(self.worker_options, 1)[0],
                             self.processes, echo=False)
            self._supervisor_thread = threading.Thread(
                target=self._supervise, args=(sup,), name="farm-supervisor", daemon=True)
            self._supervisor_thread.start()

    def _supervise(self, sup: Supervisor) -> None:
        while not self._stop_supervising.wait(0.25):
            sup.poll()
            self.processes = sup.processes

    @classmethod
    def local(cls, workers: int | None = None, *, defaults: SolveOptions | None = None,
              experience: str | os.PathLike | None = None) -> Farm:
        """A loopback-only farm of ``workers`` workers (default: one per core) on a free
        port, under a prefix of its own (:func:`embedded_farm`)."""
        return embedded_farm(workers, defaults=defaults, experience=experience)

    def client(self) -> Any:
        """A :class:`~folifarm.client.FarmClient` connected to this farm (close it)."""
        from folifarm.client import FarmClient

        return FarmClient.connect(connect_endpoint(self.endpoint),
                                  flags=ZenohFlags(prefix=self.flags.prefix))

    @property
    def backend(self) -> Any:
        """The coordinator's motion backend (what a :class:`~folifarm.api.Solver` plans on)."""
        return self.coordinator.backend

    def wait_for_workers(self, n: int, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while len(self.coordinator.status().alive_workers) < n:
            if time.monotonic() > deadline:
                raise FolifarmError(f"fewer than {n} workers joined within {timeout:g} s")
            if (self._supervisor_thread is None and self.processes
                    and not any(p.is_alive() for p in self.processes)):
                raise FolifarmError("every worker process exited")
            time.sleep(0.05)

    def close(self) -> None:
        if self._supervisor_thread is not None:  # no restart while stopping
            self._stop_supervising.set()
            self._supervisor_thread.join()
            self._supervisor_thread = None
        for p in self.processes:  # SIGTERM first: then the coordinator answers their held
            if p.is_alive():      # job requests as it closes, so none waits hold_seconds
                p.terminate()
        self.coordinator.close()
        stop_workers(self.processes)
        if shm_configured(self.flags):  # a --config turned shared memory on
            from folifarm.shared.shm_hygiene import clean_stale_segments

            clean_stale_segments()

    def __enter__(self) -> Farm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def embedded_farm(workers: int | None = None, *, defaults: SolveOptions | None = None,
                  experience: str | os.PathLike | None = None) -> Farm:
    """A loopback-only farm of ``workers`` workers (default: one per core) on a free port
    and a prefix of its own; close it (or use it as a context manager) when done. Nothing
    waits for the workers: jobs queue until they join. A worker process that dies is
    restarted (back-off as ``folifarm up``'s), so a one-shot solve keeps its workers."""
    n = workers or os.cpu_count() or 1
    flags = ZenohFlags(listen=(f"tcp/127.0.0.1:{free_port()}",), mode=ZenohMode.ROUTER,
                       prefix=f"folifarm-embedded-{os.getpid()}-{next(_EMBEDDED)}")
    return Farm(flags, n, defaults=defaults, experience=experience, supervise=True)


_EMBEDDED = itertools.count()


def _wait_for_signal(every: Callable[[], None] | None = None) -> None:
    """Block until SIGTERM/SIGINT, calling ``every()`` each 0.5 s (in this thread)."""
    stop = threading.Event()

    def _stop(signum: int, frame: Any) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        while not stop.wait(0.5):
            if every is not None:
                every()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def secure_flags(flags: ZenohFlags, directory: str) -> tuple[ZenohFlags, str]:
    """``folifarm up --secure DIR``: the router's flags and the workers' config file,
    making the set-up (:mod:`folifarm.secure`) when ``DIR`` holds none."""
    from folifarm import secure

    if not secure.is_secure_dir(directory):
        listen = flags.listen[0] if flags.listen else "tls/127.0.0.1:7447"
        secure.make_secure_dir(directory, listen, prefix=flags.prefix)
        print(f"folifarm: made a secure set-up in {directory} (CA, certificate, passwords, "
              "configs); clients use --config "
              f"{os.path.join(directory, 'client.json5')}", flush=True)
    listen = secure.listen_endpoint(directory)
    if flags.listen and flags.listen[0] != listen:
        raise FolifarmError(f"{directory} was made for {listen}, not {flags.listen[0]}: "
                            "drop --listen or use another directory")
    return (replace(flags, listen=(listen,), config_file=os.path.join(directory,
                                                                      "router.json5")),
            os.path.join(directory, "worker.json5"))


def run_up(flags: ZenohFlags, workers: int, dispatch: DispatchOptions | None = None,
           secure_dir: str | None = None, experience: str | None = None, *,
           speculative: bool = SolveOptions.speculative) -> int:
    """``folifarm up``: coordinator (router) + ``workers`` local workers until Ctrl-C;
    ``secure_dir``: TLS, authentication and access control (:func:`secure_flags`);
    ``experience``: the coordinator's experience directory (RepMap counts kept);
    ``speculative``: the coordinator's default for requests that do not say."""
    worker_config = None
    if secure_dir is not None:
        flags, worker_config = secure_flags(flags, secure_dir)
    with Farm(flags, workers, dispatch, worker_config=worker_config,
              defaults=SolveOptions(speculative=speculative), experience=experience) as farm:
        print(f"folifarm farm up: endpoint {farm.endpoint} (prefix {flags.prefix}), "
              f"{workers} local workers{', secure' if secure_dir else ''}; Ctrl-C stops",
              flush=True)
        sup = Supervisor(lambda: start_workers(farm.worker_options, 1)[0], farm.processes)
        try:
            _wait_for_signal(sup.poll)
        finally:
            farm.processes = sup.processes  # stopped by farm.close()
        print("folifarm farm: stopping", file=sys.stderr, flush=True)
    return 0


def run_coordinator(flags: ZenohFlags, dispatch: DispatchOptions | None = None,
                    state_dir: str | None = None, experience: str | None = None, *,
                    speculative: bool = SolveOptions.speculative) -> int:
    """``folifarm coordinator``: the coordinator alone (workers join from anywhere);
    ``state_dir``: keep the plans in flight there (see :mod:`coordinator.plan_ledger`);
    ``experience``: the experience directory (RepMap counts kept); ``speculative``: the
    default of requests that do not say (speculative dispatch; off: the paper's loop)."""
    with Farm(flags, 0, dispatch, state_dir=state_dir,
              defaults=SolveOptions(speculative=speculative), experience=experience) as farm:
        print(f"folifarm coordinator up: endpoint {farm.endpoint} (prefix {flags.prefix}); "
              "Ctrl-C stops", flush=True)
        _wait_for_signal()
    return 0


def run_workers(flags: ZenohFlags, count: int) -> int:
    """``folifarm worker --count N``: N worker processes until Ctrl-C (they wait for the
    coordinator and survive its restarts)."""
    flags = flags.with_defaults(mode=ZenohMode.CLIENT, connect=(DEFAULT_ENDPOINT,))
    options = WorkerOptions(flags=flags)
    sup = Supervisor(lambda: start_workers(options, 1)[0], start_workers(options, count))
    print(f"folifarm: {count} workers connecting to {', '.join(flags.connect)} "
          f"(prefix {flags.prefix}); restarted when they die; Ctrl-C stops", flush=True)
    try:
        _wait_for_signal(sup.poll)
    finally:
        stop_workers(sup.processes)
    return 0
