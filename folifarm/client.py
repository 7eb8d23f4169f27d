"""Python client of a running farm: submit problems to ``<p>/plan``, read ``<p>/status``.

>>> from folifarm.client import FarmClient
>>> with FarmClient.connect("tcp/127.0.0.1:7447") as client:      # doctest: +SKIP
...     plan = client.solve("simple")                               # a PlanResult
...     print(plan.success, plan.status, plan.wall_seconds)
...     print([w.worker_id for w in client.status().alive_workers])
"""

from __future__ import annotations

import time
from typing import Any, Self

from folifarm.coordinator.plan_result import PlanResult
from folifarm.shared.errors import FolifarmError
from folifarm.shared.keys import Keys
from folifarm.shared.messages import FarmStatus, PlanReply, PlanRequest
from folifarm.shared.problem import Problem
from folifarm.shared.replies import error_of, payload_of
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session


class FarmError(FolifarmError):
    """The farm refused a request (``code``: an :class:`ErrorCode`) or did not answer."""

    def __init__(self, message: str, code: Any = None) -> None:
        self.code = code
        super().__init__(message)


class FarmUnreachableError(FarmError):
    """No coordinator answered: none was there, or it went away before replying
    (``code`` ``"coordinator_gone"`` or ``"no_answer"``; the CLI exits with 3)."""

    exit_code = 3


class FarmClient:
    """A client session to a farm (``session`` is closed by :meth:`close` if owned)."""

    def __init__(self, session: Any, keys: Keys | None = None, *,
                 owns_session: bool = False) -> None:
        self.session = session
        self.keys = keys or Keys()
        self.owns_session = owns_session

    @classmethod
    def connect(cls, *endpoints: str, flags: ZenohFlags | None = None) -> FarmClient:
        """Open a client session to ``endpoints`` (or with ``flags``)."""
        flags = flags or ZenohFlags()
        flags = flags.with_defaults(mode=ZenohMode.CLIENT, connect=tuple(endpoints))
        if not flags.connect and not flags.config_file:
            raise FolifarmError("give the farm's endpoint, e.g. --connect tcp/127.0.0.1:7447")
        try:
            session = open_session(flags)
        except FolifarmError as exc:  # nothing listens there (or the config is wrong)
            raise FarmUnreachableError(str(exc), "no_answer") from exc
        return cls(session, Keys(flags.prefix), owns_session=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.owns_session:
            self.session.close()

    def _ask(self, key: str, payload: bytes | None, timeout: float) -> bytes:
        """The first answer on ``key``. No consolidation: Zenoh's default holds every
        reply until all queryables on the key have answered, so a second queryable that
        never answers (a rogue ``<p>/plan`` on a plain farm) hung the client."""
        import zenoh

        t0 = time.monotonic()
        replies = self.session.get(key, payload=payload, timeout=timeout,
                                   consolidation=zenoh.ConsolidationMode.NONE)
        for reply in replies:
            if reply.ok is not None:
                return payload_of(reply.ok)
            err = error_of(reply)
            raise FarmError(f"{key}: {err.code.value}: {err.message}", err.code)
        waited = time.monotonic() - t0
        if waited < 0.9 * timeout:  # the query ended early: its queryable went away
            raise FarmUnreachableError(
                f"the coordinator went away after {waited:.1f} s without answering on "
                f"{key} (it stopped or crashed; a coordinator restarted with --state "
                "reports the request as interrupted if you send it again)",
                "coordinator_gone")
        raise FarmUnreachableError(f"no coordinator answered on {key} within {timeout:g} s",
                              "no_answer")

    def status(self, timeout: float = 5.0) -> FarmStatus:
        """The farm's :class:`FarmStatus`. Every answer is collected (no consolidation):
        more than one session answering ``<p>/status`` is an error (a rogue queryable on a
        plain farm, issue 26), not a status shown."""
        import zenoh

        replies = list(self.session.get(self.keys.status, timeout=timeout,
                                        consolidation=zenoh.ConsolidationMode.NONE))
        repliers = {str(r.replier_id) for r in replies if r.replier_id is not None}
        if len(repliers) > 1:
            raise FarmError(f"{len(repliers)} sessions answered {self.keys.status}: another "
                            "program serves the farm's status key (a rogue queryable?); "
                            "not showing either answer", "rogue_answer")
        for reply in replies:
            if reply.ok is not None:
                return FarmStatus.decode(payload_of(reply.ok))
            err = error_of(reply)
            raise FarmError(f"{self.keys.status}: {err.code.value}: {err.message}", err.code)
        raise FarmUnreachableError(
            f"no coordinator answered on {self.keys.status} within {timeout:g} s", "no_answer")

    def solve(self, problem: str | Problem, *, planner: str = "mtg-repmap",
              max_loops: int | None = None, time_limit: float | None = None,
              rho: float | None = None, seed: int | None = None, timeout: float = 3600.0,
              wall_limit: float | None = None,
              speculative: bool | None = None) -> PlanResult:
        """Plan ``problem`` (a shipped problem name, or a built :class:`Problem`, sent in
        full) on the farm; blocks until the plan arrives (see :meth:`request` for the
        reply as sent). An option not given is
        :class:`~folifarm.coordinator.solving.SolveOptions`' default. ``wall_limit``:
        optional budget of the whole solve (s). ``speculative``: plan with speculative
        dispatch (``None``: the coordinator's default, on unless it runs with
        ``--no-speculative``)."""
        return PlanResult.from_json_dict(self.request(
            problem, planner=planner, max_loops=max_loops, time_limit=time_limit, rho=rho,
            seed=seed, timeout=timeout, wall_limit=wall_limit,
            speculative=speculative).result)

    def request(self, problem: str | Problem, *, planner: str = "mtg-repmap",
                max_loops: int | None = None, time_limit: float | None = None,
                rho: float | None = None, seed: int | None = None, timeout: float = 3600.0,
                wall_limit: float | None = None,
                speculative: bool | None = None) -> PlanReply:
        """:meth:`solve`, returning the :class:`PlanReply` message itself."""
        from dataclasses import replace

        from folifarm.coordinator.solving import SolveOptions

        given = {"max_loops": max_loops, "time_limit": time_limit, "rho": rho, "seed": seed}
        o = replace(SolveOptions(), wall_limit=wall_limit,
                    **{k: v for k, v in given.items() if v is not None})  # validated here
        loop = dict(planner=planner, max_loops=o.max_loops, time_limit=o.time_limit,
                    rho=o.rho, seed=o.seed, wall_limit=o.wall_limit, speculative=speculative)
        if isinstance(problem, Problem):
            request = PlanRequest(problem_bytes=problem.to_bytes(), **loop)
        else:
            request = PlanRequest(problem_name=problem, **loop)
        return PlanReply.decode(self._ask(self.keys.plan, request.encode(), timeout))

    def wait_for_workers(self, n: int, timeout: float = 60.0) -> FarmStatus:
        """Poll the status until at least ``n`` workers are alive."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                status = self.status()
                if len(status.alive_workers) >= n:
                    return status
            except FarmError:
                pass
            if time.monotonic() > deadline:
                raise FarmError(f"fewer than {n} workers alive after {timeout:g} s")
            time.sleep(0.1)
