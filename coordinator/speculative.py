"""Speculative dispatch (beyond the paper; issue 14): the planning loop keeps every worker
busy. While the best task sequence's tasks run, idle workers plan the tasks of the next-best
alternative sequences, and a round ends as soon as its sequence cannot complete any more
instead of when its last job returns.

**Alternatives** (:func:`alternatives`) come from the task planner's own costs: for the
RepMap planners (their public ``path_costs()`` and ``last_path`` over their
:class:`RepMapGraph`: ``mtg-repmap``'s edge weights, ``mdp-repmap``'s edge costs) and
``mtg`` (its edge weights over the mode-transition graph), each mode switch
(inter-manifold edge, or ``mtg`` edge) of the best path is banned in turn and the
shortest path recomputed (Yen's first deviations); the distinct sequences are ranked by
their cost under the planner's unchanged costs, the ``k`` cheapest kept.
Other planners (``mdp``) have none: only the pipelining below applies.

**A round** (:func:`solve_speculative`), one task-planner proposal as in the paper's loop:

1. The planner proposes the best sequence; each of its tasks that has no path and is not
   already running becomes a job (all of them, as in the paper's loop: the farm queues
   what its workers cannot take). When they would not fit the ``workers``, running jobs of
   tasks that are in neither the new best sequence nor its alternatives are cancelled to
   make room.
2. Workers left idle take the alternatives' new tasks, in rank order, as they free up
   during the round; an alternative drops out of the round when one of its tasks fails.
3. The round ends when a sequence (the best, an alternative, or one proposed earlier) has
   a path for every task, which is the plan; or when a task of the best sequence fails.
   Jobs still running then carry over into the next round (their outcomes are reported
   when they arrive; a later round does not send a running task again).

Each job is its own :meth:`solve_jobs` call, in a thread; the feedback of every call feeds
the same counts (:attr:`LoopRounds.lock`, also held while the planner plans and is
updated). A job cancelled on purpose (to make room, or when the solve ends) is not reported
to the planner: nothing was learnt but its samples, already counted. Every other outcome is
reported in the round in which it arrives. When the solve ends, every running job is
cancelled and waited for, so the counts hold every accepted attempt's feedback. Job seeds
are those of the paper loop (round, sequence rank, task index), so a run is reproducible for
a given worker count up to the workers' timing (which job returns first).

``enabled=False`` is the paper-faithful loop (:func:`~folifarm.coordinator.loop.solve_problem`).
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.loop import (
    LoopOptions,
    LoopRounds,
    ProgressCallback,
    _job,
    solve_problem,
)
from folifarm.coordinator.motion_backend import JobOutcome, MotionBackend
from folifarm.coordinator.plan_result import PlanResult, PlanStatus
from folifarm.coordinator.tasks import (
    NoTaskSequenceError,
    Task,
    TaskPlanner,
    TaskSequence,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.problem import Problem

BANNED = 1e12
"""Cost given to a banned edge when looking for an alternative (finite: Dijkstra still
finds a path through it when there is no other, which is then dropped as a repeat)."""


@dataclass(frozen=True)
class SpeculativeOptions:
    """``enabled``: the pipelined loop with alternatives (``False``: the paper's loop).
    ``workers``: farm size the rounds plan for (0: the backend's alive workers each round;
    fix it for runs reproducible across farms). ``max_alternatives``: alternatives per round
    at most (0: pipelining only)."""

    enabled: bool = True
    workers: int = 0
    max_alternatives: int = 3

    def __post_init__(self) -> None:
        if self.workers < 0 or self.max_alternatives < 0:
            raise ValueError("speculative workers and max_alternatives must be >= 0")


def _costs_and_graph(planner: Any) -> tuple[NDArray[np.float64], Any, str] | None:
    """(edge costs, graph, kind) of a planner that has alternatives."""
    if hasattr(planner, "path_costs") and hasattr(planner, "last_path"):
        return planner.path_costs(), planner.graph, "repmap"
    if hasattr(planner, "weights") and hasattr(planner, "graph") and hasattr(
            planner.graph, "adjacency"):
        return planner.weights + planner.options.hop_epsilon, planner.graph, "mtg"
    return None


def _seq_key(seq: TaskSequence) -> tuple:
    return tuple(t.key for t in seq.tasks)


def alternatives(planner: TaskPlanner, best: TaskSequence, k: int) -> list[TaskSequence]:
    """Up to ``k`` next-best sequences after ``best`` (the planner's last :meth:`plan`),
    by the planner's own costs (see the module docstring); ``[]`` for a planner without."""
    if k <= 0:
        return []
    got = _costs_and_graph(planner)
    if got is None:
        return []
    costs, graph, kind = got
    found: dict[tuple, tuple[float, TaskSequence]] = {_seq_key(best): (-1.0, best)}
    if kind == "repmap":
        path = planner.last_path
        if not path:
            return []
        edges = graph.path_edges(path)
        bans = [int(e) for e in edges if e >= graph.n_intra]
        start, goal = path[0], path[-1]
        for e in bans:
            c = costs.copy()
            c[e] = BANNED
            try:
                alt, _ = graph.shortest_path(c, start, goal)
            except NoTaskSequenceError:
                continue
            cost = float(costs[graph.path_edges(alt)].sum())
            if cost >= BANNED:
                continue
            seq = graph.sequence(alt)
            found.setdefault(_seq_key(seq), (cost, seq))
    else:
        from scipy.sparse.csgraph import dijkstra

        best_edges = [t.handle for t in best.tasks]
        for e in best_edges:
            c = costs.copy()
            c[e] = BANNED
            dist, pred = dijkstra(graph.adjacency(c), directed=True, indices=graph.start_node,
                                  return_predecessors=True)
            if not np.isfinite(dist[graph.goal_node]) or dist[graph.goal_node] >= BANNED:
                continue
            nodes = [graph.goal_node]
            while nodes[-1] != graph.start_node:
                nodes.append(int(pred[nodes[-1]]))
            seq = graph.sequence(graph.path_edges(np.array(nodes[::-1])))
            found.setdefault(_seq_key(seq), (float(dist[graph.goal_node]), seq))
    ranked = sorted((v for key, v in found.items() if key != _seq_key(best)),
                    key=lambda v: v[0])
    return [seq for _, seq in ranked[:k]]


class _Flights:
    """The jobs in flight: each one :meth:`LoopRounds.solve_jobs` call in its own thread,
    their outcomes arriving on one queue. ``running``: by task key, the jobs not cancelled
    (one per task); ``cancelling``: by job id, the cancelled ones not yet returned."""

    def __init__(self, rounds: LoopRounds) -> None:
        self.rounds = rounds
        self.task_of: dict[str, Task] = {}  # every job's task (read by the callbacks)
        self.on_feedback, self.on_counts = rounds.callbacks(self.task_of)
        self.running: dict[tuple, tuple[MotionJob, threading.Event]] = {}
        self.cancelling: dict[str, MotionJob] = {}
        self.cancelled: set[str] = set()
        self.arrived: queue.Queue[JobOutcome] = queue.Queue()
        #: exceptions of the calls (e.g. the backend closed at shutdown): the loop stops
        #: every job and raises the first, as the paper loop's call would
        self.errors: list[Exception] = []

    def busy(self) -> int:
        return len(self.running) + len(self.cancelling)

    def launch(self, job: MotionJob, task: Task) -> None:
        ev = threading.Event()
        self.task_of[job.job_id] = task
        self.running[task.key] = (job, ev)
        threading.Thread(target=self._call, args=(job, ev), daemon=True,
                         name=f"speculative-{job.job_id}").start()

    def _call(self, job: MotionJob, ev: threading.Event) -> None:
        try:
            out = self.rounds.solve_jobs([job], self.on_feedback, self.on_counts,
                                         cancel=ev)[0]
        except Exception as exc:  # noqa: BLE001 - re-raised by the loop
            self.errors.append(exc)
            out = JobOutcome(job, None)
        self.arrived.put(out)

    def cancel(self, key: tuple) -> None:
        job, ev = self.running.pop(key)
        ev.set()
        self.cancelling[job.job_id] = job
        self.cancelled.add(job.job_id)

    def wait(self) -> list[JobOutcome]:
        """The next outcome (blocking) and every other that has arrived."""
        got = [self.arrived.get()]
        while True:
            try:
                got.append(self.arrived.get_nowait())
            except queue.Empty:
                break
        for o in got:
            jid = o.job.job_id
            key = self.task_of[jid].key
            if jid in self.cancelling:
                del self.cancelling[jid]
            elif key in self.running and self.running[key][0].job_id == jid:
                del self.running[key]
        return got

    def stop(self) -> list[JobOutcome]:
        """Cancel every running job and wait for all; their outcomes."""
        for key in list(self.running):
            self.cancel(key)
        out: list[JobOutcome] = []
        while self.busy():
            out += self.wait()
        return out


def _alive_workers(backend: MotionBackend) -> int:
    status = getattr(backend, "status", None)
    return len(status().alive_workers) if status is not None else 1


def _seq_keys(seq: TaskSequence) -> set[tuple]:
    return {t.key for t in seq.tasks}


class _Pipeline:
    """The rounds of one speculative solve (module docstring)."""

    def __init__(self, problem: Problem, planner: TaskPlanner, backend: MotionBackend,
                 options: LoopOptions, spec: SpeculativeOptions,
                 progress: ProgressCallback | None) -> None:
        self.problem, self.planner, self.backend = problem, planner, backend
        self.options, self.spec, self.progress = options, spec, progress
        self.rounds = LoopRounds(problem, planner, backend, options)
        self.flights = _Flights(self.rounds)
        self.proposed: dict[tuple, TaskSequence] = {}  # every sequence proposed, in order
        self._workers = 1  # the farm size of the current round

    def _complete(self, first: list[TaskSequence]) -> bool:
        return self.rounds.complete(first + [s for k, s in self.proposed.items()
                                             if all(_seq_key(f) != k for f in first)])

    def _raise_errors(self) -> None:
        if self.flights.errors:
            self.rounds.report(self.flights.task_of, self.flights.stop(),
                               self.flights.cancelled)
            raise self.flights.errors[0]

    def _launch(self, seq: TaskSequence, rank: int, loop: int, skip: set[tuple]) -> int:
        """Jobs for ``seq``'s tasks without a path, not running and not in ``skip``, while
        there is room (rank 0, the best sequence: all of them); how many."""
        fl, rounds, n = self.flights, self.rounds, 0
        workers = self._workers
        for k, t in enumerate(seq.tasks):
            if rank and fl.busy() >= workers:
                break
            if t.key in rounds.paths or t.key in fl.running or t.key in skip:
                continue
            fl.launch(_job(self.problem, t, loop, 100 * rank + k, self.options,
                           rounds.gaussians), t)
            n += 1
        return n

    def _make_room(self, best: TaskSequence, keep: set[tuple]) -> None:
        """Cancel running jobs outside ``keep`` while the best sequence's new jobs would not
        fit the workers (those of no current sequence first)."""
        fl, rounds = self.flights, self.rounds
        new = {t.key for t in best.tasks} - set(rounds.paths) - set(fl.running)
        excess = fl.busy() + len(new) - self._workers
        if excess <= 0:
            return
        victims = [k for k in fl.running if k not in keep]
        for key in victims[:excess]:
            fl.cancel(key)

    def round(self, loop: int, best: TaskSequence) -> bool:
        """Round ``loop`` with ``best`` proposed; whether the solve is complete."""
        rounds, fl = self.rounds, self.flights
        with rounds.lock, rounds.planner_time():
            alts = alternatives(self.planner, best, self.spec.max_alternatives)
        for s in (best, *alts):
            self.proposed.setdefault(_seq_key(s), s)
        self._workers = self.spec.workers or _alive_workers(self.backend)
        self._make_room(best, set().union(*(_seq_keys(s) for s in (best, *alts))))
        n_new = self._launch(best, 0, loop, set())
        failed_now: set[tuple] = set()  # tasks whose outcome failed in this round
        n_failed = 0
        done = False
        with rounds.motion():
            while True:
                if self._complete([best, *alts]):
                    done = True
                    break
                if _seq_keys(best) & failed_now or not fl.busy():
                    break
                for rank, alt in enumerate(alts, start=1):
                    if fl.busy() >= self._workers:
                        break
                    if not _seq_keys(alt) & failed_now:
                        n_new += self._launch(alt, rank, loop, failed_now)
                unsolved = rounds.report(fl.task_of, fl.wait(), fl.cancelled)
                self._raise_errors()
                failed_now |= {t.key for t in unsolved}
                n_failed += len(unsolved)
        rounds.count_round(loop, len(best), n_new, n_failed, self.progress)
        return done

    def run(self) -> PlanResult:
        rounds, fl = self.rounds, self.flights
        try:
            for loop in range(1, self.options.max_loops + 1):
                with rounds.lock:
                    best = rounds.plan()
                if best is None or self.round(loop, best):
                    break
        finally:
            left = fl.stop()
            rounds.report(fl.task_of, left, fl.cancelled)
        if fl.errors:
            raise fl.errors[0]
        if rounds.status is not PlanStatus.SOLVED:
            self._complete([])  # a job that returned as the solve ended may complete one
        return rounds.result()


def solve_speculative(problem: Problem, planner: TaskPlanner, backend: MotionBackend,
                      options: LoopOptions | None = None,
                      spec: SpeculativeOptions | None = None,
                      progress: ProgressCallback | None = None) -> PlanResult:
    """The planning loop with speculative dispatch (module docstring); the paper's loop
    when ``spec.enabled`` is false or the backend cannot cancel a call (its
    :attr:`~folifarm.coordinator.motion_backend.MotionBackend.accepts_counts` is false).
    Rounds, outcomes and timings are kept as in the paper's loop
    (:class:`~folifarm.coordinator.loop.LoopRounds`; choosing the alternatives is
    task-planner time, waiting for outcomes motion-planner time)."""
    options = options or LoopOptions()
    spec = spec or SpeculativeOptions()
    if not spec.enabled or not backend.accepts_counts:
        return solve_problem(problem, planner, backend, options, progress)
    return _Pipeline(problem, planner, backend, options, spec, progress).run()
