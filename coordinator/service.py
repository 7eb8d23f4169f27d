"""The coordinator service: the farm's dispatcher plus the query API.

:class:`Coordinator` runs a :class:`~folifarm.coordinator.dispatch.ZenohBackend` on a session
and serves

* ``<p>/plan`` — a :class:`PlanRequest` (a shipped problem name, or a full serialised
  problem; the task planner's name; loop options) answered, when planning is done, with a
  :class:`PlanReply` (``PlanResult.summary()`` and ``PlanResult.to_json_dict()``), or with
  an :class:`ErrorReply`. Each request is planned in its own thread, so several problems are
  in flight at once; their jobs share the one worker pool.
* ``<p>/status`` — a :class:`FarmStatus` (workers, queue length, problems in flight).
* the liveliness token ``<p>/alive/coordinator``.
"""

from __future__ import annotations

import logging
import secrets
import threading
import time
from typing import Any

from folifarm.coordinator.dispatch import DispatchOptions, ZenohBackend
from folifarm.shared.errors import FolifarmError, MessageError, UnknownNameError
from folifarm.shared.keys import Keys
from folifarm.shared.messages import (
    ErrorCode,
    ErrorReply,
    PlanReply,
    PlanRequest,
    ProblemInFlight,
)
from folifarm.shared.problem import Problem

log = logging.getLogger("folifarm.coordinator")


class Coordinator:
    """Dispatcher + ``plan``/``status`` queryables on ``session`` (closed by :meth:`close`
    when ``owns_session``)."""

    def __init__(self, session: Any, keys: Keys | None = None,
                 options: DispatchOptions | None = None, *, owns_session: bool = False) -> None:
        self.session = session
        self.keys = keys or Keys()
        self.owns_session = owns_session
        self.backend = ZenohBackend(session, self.keys, options)
        self._lock = threading.Lock()
        self._inflight: dict[str, tuple[str, str, float]] = {}
        self._problems: dict[str, Problem] = {}
        self._roadmap: Any = None
        #: experience directory of the RepMap planners' counts (``None``: none kept);
        #: every plan request of a RepMap planner loads it and adds its counts after
        self.experience_dir: str | None = None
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
        return self.backend.status(self.problems_in_flight())

    def plan(self, request: PlanRequest) -> PlanReply:
        """Plan one request in this thread (what ``<p>/plan`` runs); raises
        :class:`FolifarmError` for bad input."""
        from folifarm.coordinator.loop import LoopOptions, solve_problem
        from folifarm.coordinator.planners import make_task_planner, uses_roadmap

        problem = self._problem(request)
        rid = secrets.token_hex(4)
        with self._lock:
            self._inflight[rid] = (problem.name, request.planner, time.monotonic())
        try:
            planner = make_task_planner(request.planner, problem, self._roadmap_for(request),
                                        informed_init=True, seed=request.seed)
            experience = self.experience_dir if uses_roadmap(request.planner) else None
            if experience is not None:
                from folifarm.coordinator.experience import load_experience

                load_experience(planner, experience, problem)
            options = LoopOptions(max_loops=request.max_loops, time_limit=request.time_limit,
                                  rho=request.rho, seed=request.seed,
                                  wall_limit=request.wall_limit)
            result = solve_problem(problem, planner, self.backend, options)
            if experience is not None:
                from folifarm.coordinator.experience import save_experience

                save_experience(planner, experience, problem)
        finally:
            with self._lock:
                self._inflight.pop(rid, None)
        return PlanReply(result.summary(), result.to_json_dict())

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
        self.backend.close()
        if self.owns_session:
            self.session.close()

    # -- internals ------------------------------------------------------------------------
    def _problem(self, request: PlanRequest) -> Problem:
        if request.problem_bytes is not None:
            return Problem.from_bytes(request.problem_bytes)
        from folifarm.coordinator.construction import load_problem, shipped_problems

        name = request.problem_name or ""
        known = list(shipped_problems())
        if name not in known:
            raise UnknownNameError("problem", name, known)
        with self._lock:
            problem = self._problems.get(name)
        if problem is None:
            problem = load_problem(name)
            with self._lock:
                self._problems[name] = problem
        return problem

    def _roadmap_for(self, request: PlanRequest) -> Any:
        from folifarm.coordinator.planners import uses_roadmap

        if not uses_roadmap(request.planner):
            return None
        with self._lock:
            if self._roadmap is None:
                from folifarm.coordinator.roadmap import load_default_roadmap

                self._roadmap = load_default_roadmap()
            return self._roadmap

    def _on_status(self, query: Any) -> None:
        try:
            query.reply(self.keys.status, self.status().encode())
        except Exception as exc:
            log.debug("status reply failed: %s", exc)

    def _on_plan(self, query: Any) -> None:
        try:
            payload = b"" if query.payload is None else query.payload.to_bytes()
            request = PlanRequest.decode(payload)
        except MessageError as exc:
            self._reply_err(query, ErrorCode.MALFORMED, str(exc))
            return
        if self._closed.is_set():
            self._reply_err(query, ErrorCode.SHUTTING_DOWN, "the coordinator is stopping")
            return
        threading.Thread(target=self._serve_plan, args=(query, request), daemon=True,
                         name="plan-request").start()

    def _serve_plan(self, query: Any, request: PlanRequest) -> None:
        try:
            reply = self.plan(request)
        except UnknownNameError as exc:
            code = (ErrorCode.UNKNOWN_PLANNER if exc.kind == "planner"
                    else ErrorCode.UNKNOWN_PROBLEM)
            self._reply_err(query, code, str(exc))
            return
        except MessageError as exc:
            self._reply_err(query, ErrorCode.MALFORMED, str(exc))
            return
        except FolifarmError as exc:
            self._reply_err(query, ErrorCode.PLAN_FAILED, str(exc))
            return
        except Exception as exc:  # keep serving whatever happened
            log.exception("plan request failed")
            self._reply_err(query, ErrorCode.PLAN_FAILED, f"{type(exc).__name__}: {exc}")
            return
        try:
            query.reply(self.keys.plan, reply.encode())
        except Exception as exc:
            log.warning("plan reply failed (client gone?): %s", exc)
        finally:
            query.drop()

    def _reply_err(self, query: Any, code: ErrorCode, message: str) -> None:
        try:
            query.reply_err(ErrorReply(code, message).encode())
        except Exception as exc:
            log.debug("error reply failed: %s", exc)
        finally:
            try:
                query.drop()
            except Exception as exc:
                log.debug("drop failed: %s", exc)
