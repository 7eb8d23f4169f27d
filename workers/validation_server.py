"""A worker's execution checks as a farm service: ``<p>/validate/<worker id>`` (issue 13
item 4, the design card's "SAPIEN scenes on the workers").

Why a queryable of its own, not a job kind of the coordinator's job book: a check takes
seconds of SAPIEN time (not the book's streamed, cancellable, feedback-tagged motion jobs),
its client wants one report back (a query's reply), and it must not hold up the worker's
motion jobs. So each worker serves checks beside its job loop, never in it:

* the Zenoh callback only decodes the :class:`ValidateRequest` and queues it (a full queue —
  ``slots + queue`` checks accepted — is answered ``busy`` at once: the client asks another
  worker);
* ``slots`` threads (default 1) take queued checks; each owns one **simulation process**
  (``multiprocessing`` spawn, started on the first check and kept): SAPIEN runs there, so
  it never holds the worker's GIL (the planner and the heartbeats keep their pace), a
  crash or a PhysX abort costs that process, not the worker (the next check starts a fresh
  one), and a check running past ``max_seconds`` is killed;
* the plan is parsed and fitted to its problem in the worker (a malformed plan is answered
  ``malformed`` with the field named, ``tasks[3].path: …``); the problem is the one the
  worker already holds for its jobs (``problem_key``; fetched from the coordinator's
  ``<p>/problem/<key>`` if not, else ``unknown_problem``) or the one the request carries
  (``problem_bytes``, decoded without file access and kept by content hash, a few at most).

A simulation process exits when its worker does (end of its pipe, or :mod:`.lifeline` if the
worker is killed mid-check) and ignores SIGINT (Ctrl-C stops the worker, which stops it).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import multiprocessing
import os
import queue
import signal
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import Any

from folifarm.shared.errors import FolifarmError, MessageError, clip
from folifarm.shared.keys import Keys
from folifarm.shared.messages import ErrorCode
from folifarm.shared.plan_file import Plan, PlanError, plan_from_dict
from folifarm.shared.problem import Problem
from folifarm.shared.replies import payload_of, reply_error, reply_ok
from folifarm.shared.validation import (
    MAX_REPORTED,
    ExecutionReport,
    ValidateReply,
    ValidateRequest,
    ValidationLimits,
)

log = logging.getLogger("folifarm.worker.validate")

RECEIVED_PROBLEMS_KEPT = 4
"""Problems received in requests (``problem_bytes``) a worker keeps decoded."""


class SimError(FolifarmError):
    """The simulation process could not produce a report (it died, timed out or raised)."""


# -- the simulation process ---------------------------------------------------------------
def _sim_main(conn: Any, worker_pid: int) -> None:
    """Entry point of a simulation process: answer ``(problem, plan, limits)`` with
    ``("ok", report)`` or ``("error", message)`` until the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from folifarm.workers.lifeline import watch_parent

    watch_parent(lambda: None, grace=0.0, parent=worker_pid)
    from folifarm.workers.sim.execute import ExecutionOptions, execute_plan

    while True:
        try:
            problem, plan, limits = conn.recv()
        except (EOFError, OSError):
            return
        try:
            report = execute_plan(problem, plan, ExecutionOptions.from_limits(limits))
            out: tuple[str, Any] = ("ok", report)
        except Exception as exc:  # reported to the worker, which answers sim_failed
            out = ("error", f"{type(exc).__name__}: {exc}")
        try:
            conn.send(out)
        except (BrokenPipeError, OSError):
            return


class SimProcess:
    """One simulation process (spawned on first use, restarted after it died or was
    killed); :meth:`run` is called by one thread at a time."""

    def __init__(self) -> None:
        self._proc: Any = None
        self._conn: Any = None

    def run(self, problem: Problem, plan: Plan, limits: ValidationLimits,
            max_seconds: float) -> ExecutionReport:
        if self._proc is None or not self._proc.is_alive():
            self._start()
        try:
            self._conn.send((problem, plan, limits))
            if not self._conn.poll(max_seconds):
                self.kill()
                raise SimError(f"the check took longer than {max_seconds:g} s (killed)")
            status, value = self._conn.recv()
        except (EOFError, OSError) as exc:
            code = None if self._proc is None else self._proc.exitcode
            self.kill()
            raise SimError(f"the simulation process died (exit code {code}): "
                           f"{type(exc).__name__}") from None
        if status != "ok":
            raise SimError(str(value))
        return value

    def _start(self) -> None:
        self.kill()
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(target=_sim_main, args=(child, os.getpid()), daemon=True,
                                 name="folifarm-sim")
        self._proc.start()
        child.close()
        self._conn = parent

    def kill(self) -> None:
        if self._conn is not None:
            with contextlib.suppress(Exception):
                self._conn.close()
            self._conn = None
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.kill()
            self._proc.join(timeout=5.0)
            self._proc = None


# -- the server ---------------------------------------------------------------------------
class ValidationServer:
    """Serves ``keys.validate(worker_id)`` on ``session`` (see the module docstring).

    ``held_problem(key)``: the worker's problem of a farm problem key (fetching it from the
    coordinator if needed; raises :class:`FolifarmError` when there is none)."""

    def __init__(self, session: Any, keys: Keys, worker_id: str,
                 held_problem: Callable[[str], Problem], *, slots: int = 1, queue_size: int = 4,
                 max_seconds: float = 600.0) -> None:
        if slots < 1 or queue_size < 0:
            raise FolifarmError("validation slots must be >= 1 and the queue >= 0")
        self.worker_id = worker_id
        self.keys = keys
        self.checks_done = 0
        self._held_problem = held_problem
        self._capacity = slots + queue_size
        self._max_seconds = max_seconds
        self._lock = threading.Lock()
        self._accepted = 0
        self._closed = threading.Event()
        self._received: OrderedDict[str, Problem] = OrderedDict()
        self._sims: queue.SimpleQueue[SimProcess] = queue.SimpleQueue()
        self._all_sims = [SimProcess() for _ in range(slots)]
        for s in self._all_sims:
            self._sims.put(s)
        self._pool = ThreadPoolExecutor(max_workers=slots, thread_name_prefix="validate")
        self._key = keys.validate(worker_id)
        self._queryable = session.declare_queryable(self._key, self._on_query)

    def close(self) -> None:
        """Stop serving; queued checks are answered ``shutting_down``; the simulation
        processes are killed."""
        if self._closed.is_set():
            return
        self._closed.set()
        with contextlib.suppress(Exception):
            self._queryable.undeclare()
        self._pool.shutdown(wait=False)
        for s in self._all_sims:
            s.kill()

    # -- queries --------------------------------------------------------------------------
    def _on_query(self, query: Any) -> None:
        try:
            request = ValidateRequest.decode(payload_of(query))
        except MessageError as exc:
            reply_error(query, ErrorCode.MALFORMED, str(exc))
            return
        if self._closed.is_set():
            reply_error(query, ErrorCode.SHUTTING_DOWN, "the worker is stopping")
            return
        with self._lock:
            if self._accepted >= self._capacity:
                full = True
            else:
                full = False
                self._accepted += 1
        if full:
            reply_error(query, ErrorCode.BUSY, f"worker {self.worker_id} has "
                        f"{self._capacity} execution checks queued or running")
            return
        try:
            self._pool.submit(self._serve, query, request)
        except RuntimeError:  # shut down meanwhile
            self._release()
            reply_error(query, ErrorCode.SHUTTING_DOWN, "the worker is stopping")

    def _release(self) -> None:
        with self._lock:
            self._accepted -= 1

    def _serve(self, query: Any, request: ValidateRequest) -> None:
        try:
            if self._closed.is_set():
                reply_error(query, ErrorCode.SHUTTING_DOWN, "the worker is stopping")
                return
            try:
                reply = self.check(request)
            except PlanError as exc:
                reply_error(query, ErrorCode.MALFORMED, f"plan {exc}")
            except MessageError as exc:
                reply_error(query, ErrorCode.MALFORMED, f"problem: {exc}")
            except _UnknownProblemError as exc:
                reply_error(query, ErrorCode.UNKNOWN_PROBLEM, str(exc))
            except Exception as exc:  # SimError and anything else: keep serving
                log.warning("execution check %s failed: %s", request.request_id, exc)
                reply_error(query, ErrorCode.SIM_FAILED,
                            f"worker {self.worker_id}: {clip(str(exc), 250)}")
            else:
                reply_ok(query, self._key, reply.encode())
        finally:
            self._release()

    def check(self, request: ValidateRequest) -> ValidateReply:
        """Run one check (in the calling thread, which waits on a simulation process)."""
        try:
            raw = json.loads(request.plan_json.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise PlanError("plan_json", f"not JSON ({clip(str(exc), 120)})") from None
        plan = plan_from_dict(raw)
        problem = self._problem(request)
        from folifarm.workers.sim.execute import check_plan_fits  # no SAPIEN import

        check_plan_fits(problem, plan)
        sim = self._sims.get()
        try:
            report = sim.run(problem, plan, request.limits, self._max_seconds)
        finally:
            self._sims.put(sim)
        if len(report.unexpected_contacts) > MAX_REPORTED:
            report = replace(report, unexpected_contacts=report.unexpected_contacts[
                :MAX_REPORTED])
        with self._lock:
            self.checks_done += 1
        return ValidateReply(request.request_id, self.worker_id, clip(problem.name, 120),
                             report)

    def _problem(self, request: ValidateRequest) -> Problem:
        if request.problem_key is not None:
            try:
                return self._held_problem(request.problem_key)
            except Exception as exc:  # not held, and the coordinator has none (or is gone)
                raise _UnknownProblemError(f"problem {request.problem_key}: {exc}") from None
        raw = request.problem_bytes or b""
        digest = hashlib.sha256(raw).hexdigest()
        with self._lock:
            problem = self._received.get(digest)
            if problem is not None:
                self._received.move_to_end(digest)
                return problem
        problem = Problem.from_bytes(raw, allow_files=False)
        with self._lock:
            self._received[digest] = problem
            while len(self._received) > RECEIVED_PROBLEMS_KEPT:
                self._received.popitem(last=False)
        return problem


class _UnknownProblemError(FolifarmError):
    pass
