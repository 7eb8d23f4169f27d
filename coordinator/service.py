"""The coordinator service: the farm's dispatcher plus the query API.

:class:`Coordinator` runs a :class:`~folifarm.coordinator.dispatch.ZenohBackend` on a session
and serves

* ``<p>/plan`` — a :class:`PlanRequest` (a shipped problem name, or a full serialised
  problem; the task planner's name; loop options) answered, when planning is done, with a
  :class:`PlanReply` (``PlanResult.summary()`` and ``PlanResult.to_json_dict()``), or with
  an :class:`ErrorReply`. Requests are planned by a bounded pool of ``max_plans`` threads
  (up to ``max_queued_plans`` more, of ``max_queued_bytes`` in all, wait their turn; beyond,
  a request is answered ``busy`` at once, and ``status`` shows the waiting ones), so
  several problems are in flight at once; their jobs share the one worker pool. A shipped
  problem (and the roadmap) is loaded once, by the first
  request that needs it, while the others wait for it; ``status`` never waits for a load.
* ``<p>/status`` — a :class:`FarmStatus` (workers, queue length, problems in flight).
* the liveliness token ``<p>/alive/coordinator``.

A request's ``speculative`` (nil: the coordinator's default, ``defaults.speculative``:
:class:`~folifarm.coordinator.solving.SolveOptions`' on unless given, off for
``folifarm coordinator``/``up --no-speculative``) plans it with speculative dispatch
(:mod:`~folifarm.coordinator.speculative`, beyond the paper); the reply's summary says
which, in ``speculative``, and :attr:`Coordinator.speculative_plans` counts them.

With ``state_dir`` (``folifarm coordinator --state DIR``) the plans in flight are kept on
disk (:class:`~folifarm.coordinator.plan_ledger.PlanLedger`): after a crash, a client
sending the same request again gets the error ``interrupted`` once (not resumed).
"""

from __future__ import annotations

import logging
import os
import secrets
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import Any

from folifarm.coordinator.dispatch import DispatchOptions, ZenohBackend
from folifarm.coordinator.plan_ledger import PlanLedger, fingerprint
from folifarm.coordinator.planners import PLANNER_NAMES, uses_roadmap
from folifarm.coordinator.solving import LoadOnce, SolveCache, SolveOptions  # noqa: F401 (LoadOnce: its old home)
from folifarm.shared.errors import FolifarmError, MessageError, UnknownNameError
from folifarm.shared.keys import Keys
from folifarm.shared.messages import ErrorCode, PlanReply, PlanRequest, ProblemInFlight
from folifarm.shared.problem import Problem
from folifarm.shared.replies import payload_of, reply_error, reply_ok

log = logging.getLogger("folifarm.coordinator")


def _trim_heap() -> None:
    """``malloc_trim(0)`` (glibc): return the heap's free pages to the system. Without it
    the memory of big plan requests stayed with the process after they were answered
    (issue 26: twelve 15 MiB requests, RSS 391 -> 645 MB for good). No-op elsewhere."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


class Coordinator:
    """Dispatcher + ``plan``/``status`` queryables on ``session`` (closed by :meth:`close`
    when ``owns_session``). ``defaults``: the :class:`SolveOptions` whose ``speculative``
    applies to the requests that do not say (the one default, on; a request's own loop
    options replace the rest). ``experience``: the experience directory of the RepMap
    planners' counts (``None``: none kept): every plan request of a RepMap planner loads
    it and adds its counts after."""

    def __init__(self, session: Any, keys: Keys | None = None,
                 options: DispatchOptions | None = None, *, owns_session: bool = False,
                 max_plans: int = 8, max_queued_plans: int = 32,
                 max_queued_bytes: int = 64 << 20, state_dir: str | None = None,
                 defaults: SolveOptions | None = None,
                 experience: str | os.PathLike | None = None) -> None:
        self.session = session
        self.keys = keys or Keys()
        self.owns_session = owns_session
        self.backend = ZenohBackend(session, self.keys, options)
        self.ledger = (None if state_dir is None
                       else PlanLedger(state_dir, self.backend.coordinator_id))
        self._lock = threading.Lock()  # the in-flight table only: never held long
        self._inflight: dict[str, tuple[str, str, float]] = {}
        self.cache = SolveCache()  # problems and each robot's roadmap, each loaded once
        self._pool = ThreadPoolExecutor(max_workers=max_plans, thread_name_prefix="plan")
        #: plan requests waiting for a plan thread, and their payload bytes (bounded by
        #: ``max_queued_plans``/``max_queued_bytes``: beyond, ``busy``; issue 26: an
        #: unbounded queue let twelve 15 MiB requests grow the coordinator by 1.3 GB)
        self.max_queued_plans, self.max_queued_bytes = max_queued_plans, max_queued_bytes
        self._queued = 0
        self._queued_bytes = 0
        self._waiting: dict[object, tuple[Any, int]] = {}  # ticket -> (query, bytes)
        #: plan requests answered ``busy`` so far
        self.plans_refused_busy = 0
        self.defaults = defaults or SolveOptions()
        self.experience_dir: str | None = None if experience is None else str(experience)
        #: default of the requests whose ``speculative`` is nil (from ``defaults``)
        self.speculative = self.defaults.speculative
        #: plan requests planned with speculative dispatch so far
        self.speculative_plans = 0
        self._closed = threading.Event()
        self._decls = [
            session.declare_queryable(self.keys.plan, self._on_plan),
            session.declare_queryable(self.keys.status, self._on_status),
        ]
        self._token = session.liveliness().declare_token(self.keys.coordinator_alive)

    # -- API ------------------------------------------------------------------------------
    def problems_in_flight(self) -> tuple[ProblemInFlight, ...]:
        now = time.monotonic()
        with self._lock:
            return tuple(ProblemInFlight(rid, name, planner, now - t0)
                         for rid, (name, planner, t0) in self._inflight.items())

    def status(self):  # -> FarmStatus
        with self._lock:
            queued, queued_bytes = self._queued, self._queued_bytes
        return replace(self.backend.status(self.problems_in_flight()), plans_queued=queued,
                       plans_queued_bytes=queued_bytes)

    def plan(self, request: PlanRequest) -> PlanReply:
        """Plan one request in this thread (what ``<p>/plan`` runs); raises
        :class:`FolifarmError` for bad input (a bad loop option: an ``OptionError``)."""
        t0 = time.perf_counter()  # total_seconds: from here (problem decode/load included)
        speculative = (self.speculative if request.speculative is None
                       else request.speculative)
        options = replace(self.defaults, max_loops=request.max_loops,
                          time_limit=request.time_limit, rho=request.rho, seed=request.seed,
                          wall_limit=request.wall_limit, speculative=speculative)
        problem = self._problem(request)
        if request.planner not in PLANNER_NAMES:  # refused before it counts as planned
            raise UnknownNameError("planner", request.planner, list(PLANNER_NAMES))
        rid = secrets.token_hex(4)
        with self._lock:
            self._inflight[rid] = (problem.name, request.planner, time.monotonic())
            if speculative:
                self.speculative_plans += 1
        try:
            experience = self.experience_dir if uses_roadmap(request.planner) else None
            result = self.cache.solve(problem, request.planner, self.backend, options,
                                      experience=experience)
            result = replace(result, total_seconds=time.perf_counter() - t0)
        finally:
            with self._lock:
                self._inflight.pop(rid, None)
        return PlanReply({**result.summary(), "speculative": speculative},
                         result.to_json_dict())

    def close(self) -> None:
        if self._closed.is_set():
            return
        self._closed.set()
        for d in self._decls:
            try:
                d.undeclare()
            except Exception as exc:  # session already closing
                log.debug("undeclare failed: %s", exc)
        try:
            self._token.undeclare()
        except Exception as exc:
            log.debug("token undeclare failed: %s", exc)
        self._pool.shutdown(wait=False, cancel_futures=True)
        with self._lock:  # requests still queued: told now, not left to time out
            waiting = [query for query, _ in self._waiting.values()]
            self._waiting.clear()
            self._queued = self._queued_bytes = 0
        for query in waiting:
            reply_error(query, ErrorCode.SHUTTING_DOWN, "the coordinator is stopping")
        self.backend.close()
        if self.owns_session:
            self.session.close()

    # -- internals ------------------------------------------------------------------------
    def _problem(self, request: PlanRequest) -> Problem:
        if request.problem_bytes is not None:  # a client's own problem, built client-side
            return Problem.from_bytes(request.problem_bytes, allow_files=False)
        # a name is only ever one of the shipped problems: never a path on this machine
        from folifarm.coordinator.construction import shipped_problems

        name = request.problem_name or ""
        known = list(shipped_problems())
        if name not in known:
            raise UnknownNameError("problem", name, known)
        return self.cache.problem(name)

    def _on_status(self, query: Any) -> None:
        if payload_of(query):
            reply_error(query, ErrorCode.MALFORMED, "a status query takes no payload")
            return
        reply_ok(query, self.keys.status, self.status().encode())

    def _on_plan(self, query: Any) -> None:
        raw = payload_of(query)
        try:
            request = PlanRequest.decode(raw)
        except MessageError as exc:
            reply_error(query, ErrorCode.MALFORMED, str(exc))
            return
        if self._closed.is_set():
            reply_error(query, ErrorCode.SHUTTING_DOWN, "the coordinator is stopping")
            return
        fp = fingerprint(raw)
        if self.ledger is not None:
            gone = self.ledger.interrupted(fp)
            if gone is not None:
                reply_error(query, ErrorCode.INTERRUPTED, (
                    f"this request ({gone.problem}, {gone.planner}) was in flight when "
                    f"coordinator {gone.coordinator_id} stopped; it was not resumed: send "
                    "it again to plan it anew"))
                return
        size = len(raw)
        with self._lock:
            full = (self._queued >= self.max_queued_plans
                    or (self._queued and self._queued_bytes + size > self.max_queued_bytes))
            if not full:
                self._queued += 1
                self._queued_bytes += size
            else:
                self.plans_refused_busy += 1
                queued, running = self._queued, len(self._inflight)
        if full:
            reply_error(query, ErrorCode.BUSY, (
                f"the coordinator's plan queue is full ({queued} waiting, {running} "
                "planning): retry in a few seconds"))
            return
        del raw
        ticket = object()
        with self._lock:
            self._waiting[ticket] = (query, size)
        try:
            self._pool.submit(self._serve_plan, query, request, fp, ticket)
        except RuntimeError:  # the pool shut down meanwhile
            if self._dequeue(ticket):
                reply_error(query, ErrorCode.SHUTTING_DOWN, "the coordinator is stopping")

    def _dequeue(self, ticket: object) -> bool:
        """Take a waiting request off the queue's books (``False``: it was already)."""
        with self._lock:
            entry = self._waiting.pop(ticket, None)
            if entry is not None:
                self._queued -= 1
                self._queued_bytes -= entry[1]
        return entry is not None

    def _serve_plan(self, query: Any, request: PlanRequest, fp: str = "",
                    ticket: object = None) -> None:
        if not self._dequeue(ticket):
            return  # answered by close() meanwhile
        big = request.problem_bytes is not None and len(request.problem_bytes) > 1 << 20
        if self.ledger is not None:
            self.ledger.begin(fp, request.problem_name or "(sent in full)", request.planner)
        try:
            self._serve(query, request)
        finally:
            if self.ledger is not None:
                self.ledger.end(fp)
            if big:  # hand a big request's freed memory back to the system
                del query, request
                _trim_heap()

    def _serve(self, query: Any, request: PlanRequest) -> None:
        try:
            reply = self.plan(request)
        except UnknownNameError as exc:
            code = (ErrorCode.UNKNOWN_PLANNER if exc.kind == "planner"
                    else ErrorCode.UNKNOWN_PROBLEM)
            reply_error(query, code, str(exc))
        except MessageError as exc:
            reply_error(query, ErrorCode.MALFORMED, str(exc))
        except FolifarmError as exc:
            reply_error(query, ErrorCode.PLAN_FAILED, str(exc))
        except Exception as exc:  # keep serving whatever happened
            log.exception("plan request failed")
            reply_error(query, ErrorCode.PLAN_FAILED, f"{type(exc).__name__}: {exc}")
        else:
            reply_ok(query, self.keys.plan, reply.encode())
