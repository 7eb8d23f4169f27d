"""folifarm's public Python API (re-exported by :mod:`folifarm`; docs/api.md).

>>> from folifarm import load_problem, solve                        # doctest: +SKIP
>>> result = solve(load_problem("simple"))                          # in this process
>>> result.success, result.path_length

A :class:`Solver` keeps its problems, roadmap and backend between solves (OMPL's
``SimpleSetup`` at the task level); :func:`solve` is one solve with a fresh one. The backend
is where the motion jobs run: ``"local"`` (this process, one job after the other),
``"farm"`` (an embedded farm: a coordinator and one worker process per core on loopback,
for this solver's lifetime), a running :class:`Farm`, a :class:`FarmClient` of a remote farm
(its coordinator plans; the request carries the options), or any
:class:`~folifarm.coordinator.motion_backend.MotionBackend`. Every option and its default
is :class:`SolveOptions`; bad values raise :class:`~folifarm.shared.errors.OptionError`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from folifarm.coordinator.plan_result import PlanResult
from folifarm.coordinator.planners import DEFAULT_PLANNER
from folifarm.coordinator.solving import ExperienceCallback, SolveCache, SolveOptions
from folifarm.shared.errors import FolifarmError
from folifarm.shared.problem import Problem

ProblemSource = str | os.PathLike | Mapping[str, Any] | Problem


def load_problem(source: ProblemSource, *, seed: int = 0, progress: bool = False) -> Problem:
    """A built :class:`Problem` from a shipped problem's name (``"simple"``), a problem file
    (YAML/JSON, docs/problem-format.md) or the same description as a ``dict``; grasps,
    placements and intersections are built with construction seed ``seed`` and cached on
    disk. A :class:`Problem` is returned as it is."""
    if isinstance(source, Problem):
        return source
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        from folifarm.shared.errors import OptionError

        raise OptionError("seed", f"must be an integer >= 0 (got {seed!r})")
    if isinstance(source, Mapping):
        from folifarm.coordinator.construction.builder import problem_from_spec
        from folifarm.coordinator.construction.spec import spec_from_dict

        return problem_from_spec(spec_from_dict(dict(source)), seed, progress=progress)
    from folifarm.coordinator.construction import load_problem as load

    return load(os.fspath(source), seed=seed, progress=progress)


class Solver:
    """Repeated solves on one backend (module docstring), with each problem and the
    roadmap loaded once. ``options``: the default :class:`SolveOptions` of :meth:`solve`;
    ``workers``: the embedded farm's size (``backend="farm"``; default one per core);
    ``roadmap``: a roadmap file for the RepMap planners (default: the roadmap of each
    problem's robot, :func:`~folifarm.coordinator.roadmap.roadmap_for`; a robot without one
    raises :class:`~folifarm.coordinator.roadmap.MissingRoadmapError`, built by
    ``folifarm roadmap build --robot`` or :func:`folifarm.roadmaps.ensure_roadmap`).
    Close it (or use ``with``) to stop what it started."""

    def __init__(self, *, backend: Any = "local", options: SolveOptions | None = None,
                 workers: int | None = None, roadmap: str | os.PathLike | None = None
                 ) -> None:
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                    or workers < 1):
            from folifarm.shared.errors import OptionError

            raise OptionError("workers", f"must be an integer >= 1 (got {workers!r})")
        self.options = options or SolveOptions()
        self.cache = SolveCache(roadmap)
        self._owned: Any = None
        self._client: Any = None
        self._farm_size: int | None = None  # a farm's own workers: speculation plans for them
        # id(problem) -> (problem, its plan-file record): each problem this solver loaded
        self._sources: dict[int, tuple[Problem, dict[str, Any]]] = {}
        self.backend = self._resolve(backend, workers)

    def _resolve(self, backend: Any, workers: int | None) -> Any:
        from folifarm.client import FarmClient
        from folifarm.farm import Farm

        if backend == "local":
            from folifarm.local_backend import LocalBackend

            self._owned = LocalBackend()
            return self._owned
        if backend == "farm":
            from folifarm.farm import embedded_farm

            self._owned = embedded_farm(workers)
            self._farm_size = self._owned.workers
            return self._owned.backend
        if isinstance(backend, Farm):
            self._farm_size = backend.workers or None
            return backend.backend
        if isinstance(backend, FarmClient):
            self._client = backend
            return None
        if callable(getattr(backend, "solve_jobs", None)):
            return backend
        raise FolifarmError(f"backend must be 'local', 'farm', a Farm, a FarmClient or a "
                            f"motion backend (got {backend!r})")

    @property
    def farm(self) -> Any:
        """The embedded farm of ``backend="farm"`` (``None`` otherwise)."""
        from folifarm.farm import Farm

        return self._owned if isinstance(self._owned, Farm) else None

    def problem(self, source: ProblemSource, *, seed: int = 0,
                progress: bool = False) -> Problem:
        """:func:`load_problem`, once per shipped name or file (and ``seed``). The plans of
        a problem loaded here from a name, file or description carry it (their
        ``problem_source``: :func:`folifarm.plan_problem.source_record`)."""
        if isinstance(source, Problem):
            return source
        if isinstance(source, str | os.PathLike):
            problem = self.cache.problem(os.fspath(source), seed, progress=progress)
        else:
            problem = load_problem(source, seed=seed, progress=progress)
        if id(problem) not in self._sources:
            from folifarm.plan_problem import source_record

            self._sources[id(problem)] = (problem, source_record(source))
        return problem

    def solve(self, problem: ProblemSource, planner: str = DEFAULT_PLANNER, *,
              options: SolveOptions | None = None,
              experience: str | os.PathLike | None = None, progress: Any = None,
              on_experience: ExperienceCallback | None = None) -> PlanResult:
        """Plan ``problem`` (a :class:`Problem`, or anything :func:`load_problem` takes)
        with task planner ``planner``; returns the :class:`PlanResult` (``success`` says
        whether it solved; a failure to solve is not an exception). ``experience``: a
        directory of RepMap counts kept between runs. ``progress``: called with each
        round's :class:`~folifarm.coordinator.loop.LoopProgress`."""
        options = options or self.options
        if options.speculative_workers is None and self._farm_size:
            # pinned to the farm's size: the solve starts while its workers still warm up
            options = replace(options, speculative_workers=self._farm_size)
        problem = problem if isinstance(problem, Problem) else self.problem(problem)
        if self._client is not None:
            result = self._remote(problem, planner, options, experience)
        else:
            result = self.cache.solve(problem, planner, self.backend, options,
                                      experience=experience, progress=progress,
                                      on_experience=on_experience)
        known = self._sources.get(id(problem))
        if known is not None and known[0] is problem and result.problem_source is None:
            result = replace(result, problem_source=known[1])
        return result

    def _remote(self, problem: Problem, planner: str, options: SolveOptions,
                experience: Any) -> PlanResult:
        if experience is not None:
            raise FolifarmError("experience is the remote coordinator's (folifarm "
                                "coordinator --experience DIR), not a client's")
        timeout = 3600.0 if options.wall_limit is None else 4 * options.wall_limit + 120
        reply = self._client.request(
            problem, planner=planner, max_loops=options.max_loops,
            time_limit=options.time_limit, rho=options.rho, seed=options.seed,
            wall_limit=options.wall_limit, speculative=options.speculative, timeout=timeout)
        return PlanResult.from_json_dict(reply.result)

    def close(self) -> None:
        """Stop the backend this solver started (a given Farm/FarmClient stays open)."""
        owned, self._owned = self._owned, None
        if owned is not None:
            owned.close()

    def __enter__(self) -> Solver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def solve(problem: ProblemSource, planner: str = DEFAULT_PLANNER, *, backend: Any = "local",
          options: SolveOptions | None = None, experience: str | os.PathLike | None = None,
          progress: Any = None) -> PlanResult:
    """One solve (:meth:`Solver.solve` on a fresh :class:`Solver` of ``backend``, closed
    after)."""
    with Solver(backend=backend, options=options) as solver:
        return solver.solve(problem, planner, experience=experience, progress=progress)


def _plan_and_problem(plan: Any, problem: ProblemSource | None) -> tuple[Any, Problem]:
    from folifarm.shared.plan_file import load_plan, plan_from_dict

    if isinstance(plan, PlanResult):
        plan = plan_from_dict(plan.to_json_dict())
    elif isinstance(plan, Mapping):
        plan = plan_from_dict(dict(plan))
    elif isinstance(plan, str | os.PathLike):
        plan = load_plan(plan)
    from folifarm.plan_problem import problem_for_plan

    return plan, problem_for_plan(plan, problem)


def validate(plan: Any, problem: ProblemSource | None = None, *, limits: Any = None) -> Any:
    """Execute ``plan`` (a :class:`PlanResult`, a plan file's path or its JSON object)
    under physics (SAPIEN, in this process) and check it; returns the
    :class:`~folifarm.shared.validation.ValidationReport` (``executed``: within every
    tolerance). ``problem``: the one it solves (default: the one the plan carries, from a
    :class:`Solver` or ``folifarm solve``, else the shipped problem it names; built with the
    plan's ``problem_seed``). ``limits``: a
    :class:`~folifarm.shared.validation.ValidationLimits` (default: the CLI's)."""
    from folifarm.workers.sim.execute import ExecutionOptions, execute_plan

    plan, problem = _plan_and_problem(plan, problem)
    options = None if limits is None else ExecutionOptions.from_limits(limits)
    return execute_plan(problem, plan, options)


def view(plan: Any, out: str | os.PathLike, problem: ProblemSource | None = None, *,
         png: str | os.PathLike | None = None, time: float = 0.5, fps: float = 30.0) -> Path:
    """Write the offline viewer page of ``plan`` (as :func:`validate` takes it) to ``out``
    and return its path; ``png``: also a still at fraction ``time`` of the plan (needs
    headless Chromium)."""
    from folifarm.viewer.data import ViewOptions, finger_opening_of, view_data
    from folifarm.viewer.page import write_page

    if not 0.0 <= time <= 1.0:
        from folifarm.shared.errors import OptionError

        raise OptionError("time", f"must be a fraction of the plan in [0, 1] (got {time!r})")
    plan, problem = _plan_and_problem(plan, problem)
    data = view_data(plan, problem.scene, ViewOptions(fps=fps),
                     finger_opening=finger_opening_of(plan, None, problem.robot),
                     robot=problem.robot)
    page = write_page(data, Path(out))
    if png is not None:
        from folifarm.viewer.browser import run_headless

        run_headless(f"{page.resolve().as_uri()}?still&t={time}", screenshot=png)
    return page
