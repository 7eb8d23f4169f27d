"""Execution checks on a farm's workers (``folifarm validate --connect``, ``bench paper
--validate``): the client side of ``<p>/validate/<worker id>`` (:mod:`folifarm.shared.validation`).

:class:`FarmValidator` sends each plan to one alive worker (the coordinator's status names
them) and waits for its :class:`ValidateReply`; :meth:`FarmValidator.check_all` keeps
``per_worker`` checks on every worker at once (the workers' default: one simulation process
each), so a list of plans is checked in parallel across the farm. A worker that answers
``busy``, vanishes mid-check (its reply never comes) or is stopping is skipped and the plan
goes to another, up to ``tries`` workers; a plan the worker refuses (``malformed``: the
field named; ``unknown_problem``) is the plan's answer, not retried. A ``problem_key`` the
worker cannot resolve is retried once with the problem's bytes when the check carries the
:class:`Problem`.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from folifarm.shared.errors import FolifarmError
from folifarm.shared.keys import Keys
from folifarm.shared.messages import ErrorCode
from folifarm.shared.problem import Problem
from folifarm.shared.replies import error_of, payload_of
from folifarm.shared.validation import ValidateReply, ValidateRequest, ValidationLimits

RETRIED = (ErrorCode.BUSY, ErrorCode.SHUTTING_DOWN)
"""Error codes after which the same plan is sent to another worker."""


class ValidationError(FolifarmError):
    """A check the farm could not give a report for (``code``: its :class:`ErrorCode`, or
    ``None`` when no worker answered). ``malformed`` exits with 2, the rest with 3."""

    def __init__(self, message: str, code: ErrorCode | None) -> None:
        self.code = code
        self.exit_code = 2 if code in (ErrorCode.MALFORMED, ErrorCode.UNKNOWN_PROBLEM) else 3
        super().__init__(message)


@dataclass(frozen=True)
class PlanCheck:
    """One plan to check: its JSON text, and its problem as a farm ``problem_key`` and/or
    the :class:`Problem` itself (sent in full when there is no key or the key is unknown)."""

    plan_json: bytes = field(repr=False)
    problem: Problem | None = field(default=None, repr=False)
    problem_key: str | None = None
    limits: ValidationLimits = field(default_factory=ValidationLimits)
    label: str = ""


@dataclass(frozen=True)
class CheckOutcome:
    """The answer for one :class:`PlanCheck`: ``reply`` or ``error`` (never both);
    ``seconds``: wall time from the first send to the answer (queueing included)."""

    check: PlanCheck
    reply: ValidateReply | None
    error: ValidationError | None
    seconds: float


class FarmValidator:
    """Checks plans on the workers of the farm behind ``session``. ``workers()``: the ids of
    the alive workers now (e.g. from the coordinator's status)."""

    def __init__(self, session: Any, keys: Keys, workers: Callable[[], Sequence[str]], *,
                 per_worker: int = 1, timeout: float = 600.0, tries: int = 4) -> None:
        self.session, self.keys = session, keys
        self._workers = workers
        self.per_worker, self.timeout, self.tries = per_worker, timeout, tries
        self._lock = threading.Lock()
        self._load: dict[str, int] = {}
        self._gone: set[str] = set()

    # -- one check ------------------------------------------------------------------------
    def check(self, check: PlanCheck) -> ValidateReply:
        """The worker's reply for ``check``; raises :class:`ValidationError`."""
        last: ValidationError | None = None
        tried: set[str] = set()
        use_key = check.problem_key is not None
        for _ in range(self.tries):
            worker = self._pick(tried)
            if worker is None:
                break
            try:
                return self._ask(worker, check, use_key)
            except ValidationError as exc:
                last = exc
                if exc.code is ErrorCode.UNKNOWN_PROBLEM and use_key and check.problem:
                    use_key = False  # the worker cannot resolve the key: send the problem
                    tried.discard(worker)
                    continue
                if exc.code is not None and exc.code not in RETRIED:
                    raise
                tried.add(worker)
            finally:
                self._done(worker)
        if last is not None:
            raise last
        raise ValidationError("no worker of the farm serves execution checks "
                              "(none alive?)", None)

    def _pick(self, tried: set[str]) -> str | None:
        """The least loaded alive worker not tried yet (waits while all are full)."""
        deadline = time.monotonic() + self.timeout
        while True:
            alive = [w for w in self._workers() if w not in tried]
            with self._lock:
                alive = [w for w in alive if w not in self._gone]
                free = [w for w in alive if self._load.get(w, 0) < self.per_worker]
                if free:
                    w = min(free, key=lambda x: (self._load.get(x, 0), x))
                    self._load[w] = self._load.get(w, 0) + 1
                    return w
            if not alive or time.monotonic() > deadline:
                return None
            time.sleep(0.05)

    def _done(self, worker: str) -> None:
        with self._lock:
            self._load[worker] -= 1

    def _ask(self, worker: str, check: PlanCheck, use_key: bool) -> ValidateReply:
        if use_key:
            request = ValidateRequest(secrets.token_hex(6), check.plan_json, check.limits,
                                      problem_key=check.problem_key)
        elif check.problem is not None:
            request = ValidateRequest(secrets.token_hex(6), check.plan_json, check.limits,
                                      problem_bytes=check.problem.to_bytes())
        else:
            raise ValidationError("a plan check needs its problem or a problem key", None)
        import zenoh

        key = self.keys.validate(worker)
        # every answer, not Zenoh's consolidated latest: a second session serving the same
        # key (a rogue queryable answering after the worker) must not win (issue 26)
        replies = list(self.session.get(key, payload=request.encode(), timeout=self.timeout,
                                        consolidation=zenoh.ConsolidationMode.NONE))
        repliers = {str(r.replier_id) for r in replies if r.replier_id is not None}
        if len(repliers) > 1:
            raise ValidationError(f"{len(repliers)} sessions answered {key} (only worker "
                                  f"{worker} should): report refused", None)
        for reply in replies:
            if reply.ok is not None:
                out = ValidateReply.decode(payload_of(reply.ok))
                if out.request_id != request.request_id:
                    raise ValidationError(f"worker {worker} answered another request", None)
                return out
            err = error_of(reply)
            raise ValidationError(f"worker {worker}: {err.code.value}: {err.message}",
                                  err.code)
        with self._lock:  # no reply at all: the worker went away (or never served checks)
            self._gone.add(worker)
        raise ValidationError(f"worker {worker} did not answer the execution check", None)

    # -- many -----------------------------------------------------------------------------
    def check_all(self, checks: Sequence[PlanCheck],
                  on_done: Callable[[CheckOutcome], None] | None = None) -> list[CheckOutcome]:
        """Check every plan, ``per_worker`` at once on each alive worker; outcomes in the
        order of ``checks``. ``on_done`` is called (from a pool thread) as each finishes."""
        n = max(1, len(self._workers()) * self.per_worker)

        def one(c: PlanCheck) -> CheckOutcome:
            t0 = time.perf_counter()
            try:
                out = CheckOutcome(c, self.check(c), None, time.perf_counter() - t0)
            except ValidationError as exc:
                out = CheckOutcome(c, None, exc, time.perf_counter() - t0)
            except Exception as exc:  # the farm went away (status, session): this check's
                err = ValidationError(f"{type(exc).__name__}: {exc}", None)  # answer only
                out = CheckOutcome(c, None, err, time.perf_counter() - t0)
            if on_done is not None:
                on_done(out)
            return out

        with ThreadPoolExecutor(max_workers=min(n, max(1, len(checks))),
                                thread_name_prefix="validate-client") as pool:
            return list(pool.map(one, checks))
