"""The one solve recipe: problem → roadmap → task planner → experience → loop.

Every caller that plans a whole problem (``folifarm solve``, :meth:`Coordinator.plan`,
``folifarm bench paper``, ``bench farm``, the embedded farm, and the public
:func:`folifarm.solve`) goes through :meth:`SolveCache.solve` with a :class:`SolveOptions`,
so each default lives here once:

* the roadmap of the problem's robot (the shipped one for the Panda), unless a roadmap file
  is given;
* ``seed`` 0, ``time_limit`` 2 s per motion task (the paper), no ``wall_limit``,
  ``max_loops`` 100 (SPEC §6), ``rho`` 0.8 (SPEC §4);
* ``informed_init`` on (SPEC §7; the ``-uniform`` planners are always uninformed);
* ``speculative`` on: idle workers also plan the next-best sequences
  (:mod:`~folifarm.coordinator.speculative`). A backend that cannot use it (in-process,
  one worker) runs the paper's loop, so on is the paper's loop wherever it cannot help.
  ``speculative_workers``: the farm size the rounds plan for; ``None`` reads the backend's
  alive workers once, when the solve starts, and keeps that number for the whole solve
  (so a run does not change with workers joining or leaving while it runs).

This module is in the coordinator layer (no worker imports): the backend is any
:class:`~folifarm.coordinator.motion_backend.MotionBackend`; choosing one (in-process,
embedded farm, remote farm) is :mod:`folifarm.api`'s.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from folifarm.shared.errors import OptionError
from folifarm.shared.problem import Problem
from folifarm.shared.robot_description import RobotDescription


@dataclass(frozen=True)
class SolveOptions:
    """How one problem is solved (module docstring for the defaults and their reasons).
    Invalid values raise :class:`~folifarm.shared.errors.OptionError` naming the field."""

    seed: int = 0
    """Base of the task planner's tie-breaks and of every motion job's seed."""
    time_limit: float = 2.0
    """Motion-planning budget of each task (s), not of the whole solve."""
    wall_limit: float | None = None
    """Budget of the whole planning loop (s; checked before each round); ``None``: none."""
    max_loops: int = 100
    """Task-planner rounds at most."""
    rho: float = 0.8
    """Probability that a motion planner samples the task's Gaussians."""
    speculative: bool = True
    """Speculative dispatch where the backend has idle workers to use it."""
    speculative_workers: int | None = None
    """Farm size speculation plans for (``None``: alive workers at the solve's start)."""
    informed_init: bool = True
    """Seed the RepMap counts from the scene before planning."""

    def __post_init__(self) -> None:
        def integer(name: str, lo: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise OptionError(name, f"must be an integer >= {lo} (got {v!r})")

        def positive(name: str) -> None:
            v = getattr(self, name)
            if (isinstance(v, bool) or not isinstance(v, int | float)
                    or not math.isfinite(v) or v <= 0):
                raise OptionError(name, f"must be positive, in seconds (got {v!r})")

        integer("seed", 0)
        if self.seed >= 2**63:
            raise OptionError("seed", f"must be below 2**63 (got {self.seed})")
        integer("max_loops", 1)
        positive("time_limit")
        if self.wall_limit is not None:
            positive("wall_limit")
        if (isinstance(self.rho, bool) or not isinstance(self.rho, int | float)
                or not 0.0 <= self.rho <= 1.0):
            raise OptionError("rho", f"must be a probability in [0, 1] (got {self.rho!r})")
        if self.speculative_workers is not None:
            integer("speculative_workers", 1)
        for name in ("speculative", "informed_init"):
            if not isinstance(getattr(self, name), bool):
                raise OptionError(name, f"must be true or false (got {getattr(self, name)!r})")

    def loop_options(self) -> Any:
        """The :class:`~folifarm.coordinator.loop.LoopOptions` of these options."""
        from folifarm.coordinator.loop import LoopOptions

        return LoopOptions(max_loops=self.max_loops, time_limit=self.time_limit, rho=self.rho,
                           seed=self.seed, wall_limit=self.wall_limit)


ExperienceCallback = Callable[[str, Path], None]
"""Told ``("loaded", file)`` when earlier counts were loaded, ``("saved", file)`` after."""


class LoadOnce:
    """Values loaded once per key, by the first caller, outside any lock another caller
    needs; concurrent callers of the same key wait for that one load. A failed load is
    not kept: the next caller tries again."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._futures: dict[Any, Future[Any]] = {}

    def get(self, key: Any, load: Callable[[], Any]) -> Any:
        with self._lock:
            fut = self._futures.get(key)
            mine = fut is None
            if fut is None:
                fut = self._futures[key] = Future()
        if mine:
            try:
                fut.set_result(load())
            except BaseException as exc:
                with self._lock:
                    del self._futures[key]
                fut.set_exception(exc)
        return fut.result()


def alive_workers(backend: Any) -> int:
    """The backend's alive workers now (1 for a backend without a status: in-process)."""
    status = getattr(backend, "status", None)
    return len(status().alive_workers) if status is not None else 1


class SolveCache:
    """The problems and roadmaps of repeated solves, each loaded once (thread-safe), and
    the recipe itself (:meth:`solve`). ``roadmap``: a roadmap file for the RepMap planners,
    whatever the problem's robot (default: the roadmap of each problem's robot,
    :func:`~folifarm.coordinator.roadmap.roadmap_for`)."""

    def __init__(self, roadmap: str | os.PathLike | None = None) -> None:
        self._loads = LoadOnce()
        self.roadmap_path = None if roadmap is None else Path(roadmap)

    def problem(self, name_or_path: str | os.PathLike, seed: int = 0, *,
                progress: bool = False) -> Problem:
        """A shipped problem or problem file, built (or read from the disk cache) once."""
        from folifarm.coordinator.construction import load_problem

        key = ("problem", str(name_or_path), int(seed))
        return self._loads.get(key, lambda: load_problem(str(name_or_path), seed=seed,
                                                         progress=progress))

    def roadmap(self, robot: RobotDescription | None = None) -> Any:
        """The RepMap planners' :class:`~folifarm.coordinator.roadmap.Roadmap` for a problem
        of ``robot`` (default: the ``panda`` preset), loaded once: the explicit roadmap file
        when one was given, else the robot's own. A robot without a roadmap raises
        :class:`~folifarm.coordinator.roadmap.MissingRoadmapError` (one line: how to build
        it), and is looked for again on the next call."""
        from folifarm.coordinator.roadmap import Roadmap, roadmap_for, roadmap_path_for

        path = self.roadmap_path
        if path is not None:
            return self._loads.get(("roadmap", str(path)), lambda: Roadmap.load(path))
        if robot is None:
            from folifarm.shared.robot_presets import panda

            robot = panda()
        own = roadmap_path_for(robot)
        return self._loads.get(("roadmap", str(own)), lambda: roadmap_for(robot))

    def solve(self, problem: Problem, planner: str, backend: Any,
              options: SolveOptions | None = None, *,
              experience: str | os.PathLike | None = None, save_experience: bool = True,
              require_experience: bool = False, progress: Any = None,
              on_experience: ExperienceCallback | None = None) -> Any:
        """Plan ``problem`` with task planner ``planner`` (a name) on ``backend``; returns
        the :class:`~folifarm.coordinator.plan_result.PlanResult`. ``experience``: a
        directory of RepMap counts loaded before and (``save_experience``) added to after
        (:func:`~folifarm.coordinator.experience.experience_around`)."""
        from folifarm.coordinator.experience import experience_around
        from folifarm.coordinator.loop import solve_problem
        from folifarm.coordinator.planners import make_task_planner, uses_roadmap

        options = options or SolveOptions()
        roadmap = self.roadmap(problem.robot) if uses_roadmap(planner) else None
        task_planner = make_task_planner(planner, problem, roadmap,
                                         informed_init=options.informed_init,
                                         seed=options.seed)
        loop = options.loop_options()
        with experience_around(task_planner, experience, problem, save=save_experience,
                               require=require_experience) as use:
            if use.loaded and on_experience is not None and use.directory is not None:
                on_experience("loaded", use.directory)
            if options.speculative:
                from folifarm.coordinator.speculative import (
                    SpeculativeOptions,
                    solve_speculative,
                )

                n = options.speculative_workers or max(1, alive_workers(backend))
                result = solve_speculative(problem, task_planner, backend, loop,
                                           SpeculativeOptions(workers=n), progress)
            else:
                result = solve_problem(problem, task_planner, backend, loop, progress)
        if use.saved is not None and on_experience is not None:
            on_experience("saved", use.saved)
        return result
