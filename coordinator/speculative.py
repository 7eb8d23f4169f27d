"""Speculative dispatch (beyond the paper; issue 14): the planning loop keeps every worker
busy. While the best task sequence's tasks run, idle workers plan the tasks of alternative
sequences that hedge it, and a round ends as soon as its sequence cannot complete any more
instead of when its last job returns.

**Alternatives** (:func:`alternatives`) come from the task planner's own costs: for the
RepMap planners (their public ``path_costs()`` and ``last_path`` over their
:class:`RepMapGraph`: ``mtg-repmap``'s edge weights, ``mdp-repmap``'s edge costs) and
``mtg`` (its edge weights over the mode-transition graph). The loop asks for *hedges* of
the best sequence: the sequences the planner would take if its tasks still without a path
failed. The mode switches into and out of those tasks (inter-manifold edges, or the
``mtg`` task edges) are banned all at once, then task by task, and the shortest path
recomputed each time. The distinct sequences are ranked by how few of the hedged tasks
they still contain, then by their cost under the planner's unchanged costs; the ``k`` first
are kept. Without ``avoid``, each mode switch of the best path is banned in turn (Yen's
first deviations). Other planners (``mdp``) have none: only the pipelining below applies.

**A round** (:func:`solve_speculative`), one task-planner proposal as in the paper's loop:

1. The planner proposes the best sequence; each of its tasks that has no path and is not
   already running becomes a job (all of them, as in the paper's loop: the farm queues
   what its workers cannot take). When they would not fit the ``workers``, running hedges
   of tasks not in the new best sequence are cancelled to make room; a
   job sent for a best sequence's task is never cancelled before the solve ends (its
   outcome is what the planner asked to learn).
2. Workers left idle take the hedges' new tasks, in rank order, as they free up during
   the round. The hedges are computed when a worker first idles (``k`` shortest paths,
   ~0.1 s each on ``crossing``, after the best sequence's jobs are out). A hedge that
   shares a task with the best sequence that is still running, or a task that failed in
   the round, is skipped (it would fail with it). When some of the best sequence's tasks
   have solved, the hedges are recomputed for the rest.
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
come from (round, job index): the best sequence's task index, or the hedge's number in
the round (in the order sent; tagged ``h<k>``, so no sequence length collides); so a
run is reproducible for a given worker count up to the workers' timing (which job returns first).

``enabled=False`` is the paper-faithful loop (:func:`~folifarm.coordinator.loop.solve_problem`),
and so is a farm of one worker.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Collection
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

log = logging.getLogger("folifarm.speculative")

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


def _seq_keys(seq: TaskSequence) -> set[tuple]:
    return {t.key for t in seq.tasks}


def _ban_sets(kind: str, graph: Any, best: TaskSequence, path: list[int] | None,
              avoid: Collection[int] | None, limit: int) -> list[list[int]]:
    """Edge sets to ban in turn (module docstring): each mode switch of the best path
    (``avoid`` ``None``), or, to hedge the tasks ``avoid`` (indices into ``best``), all their
    edges at once, then each one's, ``limit`` sets at most (one shortest path each)."""
    if kind == "repmap":
        assert path is not None
        switches = [int(e) for e in graph.path_edges(path) if e >= graph.n_intra]
        # task i lies between the switches i - 1 (into it) and i (out of it)
        of_task = [[switches[x] for x in (i - 1, i) if 0 <= x < len(switches)]
                   for i in range(len(best.tasks))]
    else:
        switches = [int(t.handle) for t in best.tasks]
        of_task = [[e] for e in switches]
    if avoid is None:
        return [[e] for e in switches]
    each = [of_task[i] for i in sorted(set(avoid)) if of_task[i]]
    union = sorted({e for es in each for e in es})
    return (([union] if len(each) > 1 else []) + each)[:limit]


def alternatives(planner: TaskPlanner, best: TaskSequence, k: int,
                 avoid: Collection[int] | None = None) -> list[TaskSequence]:
    """Up to ``k`` next-best sequences after ``best`` (the planner's last :meth:`plan`),
    by the planner's own costs (see the module docstring); ``[]`` for a planner without.

    ``avoid``: hedge these tasks of ``best`` (indices; e.g. those still running): the
    alternatives are the shortest paths with all their mode switches banned, then with each
    one's, ranked first by how few of them they still contain, then by cost."""
    if k <= 0:
        return []
    got = _costs_and_graph(planner)
    if got is None:
        return []
    costs, graph, kind = got
    path = planner.last_path if kind == "repmap" else None
    if kind == "repmap" and not path:
        return []
    hedged = {best.tasks[i].key for i in avoid} if avoid is not None else set()
    found: dict[tuple, tuple[int, float, TaskSequence]] = {}
    for ban in _ban_sets(kind, graph, best, path, avoid, k):
        c = costs.copy()
        c[ban] = BANNED
        if kind == "repmap":
            try:
                alt, _ = graph.shortest_path(c, path[0], path[-1])
            except NoTaskSequenceError:
                continue
            cost = float(costs[graph.path_edges(alt)].sum())
            if cost >= BANNED:
                continue
            seq = graph.sequence(alt)
        else:
            from scipy.sparse.csgraph import dijkstra

            dist, pred = dijkstra(graph.adjacency(c), directed=True, indices=graph.start_node,
                                  return_predecessors=True)
            cost = float(dist[graph.goal_node])
            if not np.isfinite(cost) or cost >= BANNED:
                continue
            nodes = [graph.goal_node]
            while nodes[-1] != graph.start_node:
                nodes.append(int(pred[nodes[-1]]))
            seq = graph.sequence(graph.path_edges(np.array(nodes[::-1])))
        shared = len(_seq_keys(seq) & hedged)
        found.setdefault(_seq_key(seq), (shared, cost, seq))
    found.pop(_seq_key(best), None)
    ranked = sorted(found.values(), key=lambda v: (v[0], v[1]))
    return [seq for _, _, seq in ranked[:k]]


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
        self._spec_k = 0
        self._hedge_jobs: set[str] = set()

    def _complete(self, first: list[TaskSequence]) -> bool:
        """Whether ``first`` or any sequence proposed so far is complete (the first such,
        in that order, is the plan)."""
        return self.rounds.complete([*first, *self.proposed.values()])

    def _launch(self, seq: TaskSequence, hedge: bool, loop: int, skip: set[tuple]) -> int:
        """Jobs for ``seq``'s tasks without a path, not running and not in ``skip``; how
        many. The best sequence (``hedge`` false) gets all of them, job index = task index;
        a hedge only while there is room, numbered from 0 in the round (tag ``h<k>``)."""
        fl, rounds, n = self.flights, self.rounds, 0
        for k, t in enumerate(seq.tasks):
            if hedge and fl.busy() >= self._workers:
                break
            if t.key in rounds.paths or t.key in fl.running or t.key in skip:
                continue
            if hedge:  # numbered in the round (ids and seeds apart from the best's)
                idx, self._spec_k = self._spec_k, self._spec_k + 1
            else:
                idx = k
            job = _job(self.problem, t, loop, idx, self.options, rounds.gaussians, hedge)
            fl.launch(job, t)
            if hedge:
                self._hedge_jobs.add(job.job_id)
            log.debug("round %d: sent %s (%s, task %d)", loop, job.job_id,
                      "hedge" if hedge else "best", k)
            n += 1
        return n

    def _make_room(self, best: TaskSequence) -> None:
        """Cancel running hedges of tasks not in ``best`` while its new jobs would not fit
        the workers. A job sent as a best sequence's task is never cancelled: its outcome
        is what the planner asked to learn."""
        fl, rounds = self.flights, self.rounds
        keep = _seq_keys(best)
        new = keep - set(rounds.paths) - set(fl.running)
        excess = fl.busy() + len(new) - self._workers
        if excess <= 0:
            return
        victims = [k for k, (job, _) in fl.running.items()
                   if k not in keep and job.job_id in self._hedge_jobs]
        for key in victims[:excess]:
            log.debug("cancelled %s to make room", fl.running[key][0].job_id)
            fl.cancel(key)

    def _hedges(self, best: TaskSequence) -> list[TaskSequence]:
        """The alternatives hedging the best sequence's tasks still without a path (task-
        planner time, under the lock: jobs may be observing)."""
        rounds = self.rounds
        open_ = [i for i, t in enumerate(best.tasks) if t.key not in rounds.paths]
        with rounds.lock, rounds.planner_time():
            alts = alternatives(self.planner, best, self.spec.max_alternatives, open_)
        for s in alts:
            self.proposed.setdefault(_seq_key(s), s)
        return alts

    def round(self, loop: int, best: TaskSequence) -> bool:
        """Round ``loop`` with ``best`` proposed; whether the solve is complete."""
        rounds, fl = self.rounds, self.flights
        self.proposed.setdefault(_seq_key(best), best)
        self._spec_k = 0  # number of the round's next hedge job
        self._workers = self.spec.workers or _alive_workers(self.backend)
        self._make_room(best)
        n_new = self._launch(best, False, loop, set())
        # hedges only once a worker is idle (each costs shortest paths: ~0.1 s on crossing)
        alts: list[TaskSequence] = []
        hedged: set[tuple] | None = None
        failed_now: set[tuple] = set()  # tasks whose outcome failed in this round
        n_failed = 0
        done = False
        with rounds.motion():
            while True:
                if self._complete([best, *alts]):
                    done = True
                    break
                if not fl.busy() or any(t.key not in rounds.paths and t.key not in fl.running
                                        for t in best.tasks):
                    break  # a task of the best sequence failed (or could not run)
                if fl.busy() < self._workers:
                    live = {t.key for t in best.tasks} - set(rounds.paths)  # all running
                    if live != hedged:  # first idle worker, or some solved: hedge the rest
                        alts, hedged = self._hedges(best), live
                    for alt in alts:
                        if fl.busy() >= self._workers:
                            break
                        # a hedge shares no running task of the best one (it would fail
                        # with it) and none that failed
                        if not _seq_keys(alt) & (failed_now | live):
                            n_new += self._launch(alt, True, loop, failed_now)
                arrived = fl.wait()
                for o in arrived:
                    log.debug("round %d: %s returned %s", loop, o.job.job_id,
                              "not run" if o.result is None else o.result.status.value)
                unsolved = rounds.report(fl.task_of, arrived, fl.cancelled)
                if fl.errors:  # run() stops every job, reports them, and raises it
                    raise fl.errors[0]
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
    when ``spec.enabled`` is false, the farm has one worker, or the backend cannot cancel a
    call (its
    :attr:`~folifarm.coordinator.motion_backend.MotionBackend.accepts_counts` is false).
    Rounds, outcomes and timings are kept as in the paper's loop
    (:class:`~folifarm.coordinator.loop.LoopRounds`; choosing the alternatives is
    task-planner time, waiting for outcomes motion-planner time)."""
    options = options or LoopOptions()
    spec = spec or SpeculativeOptions()
    if (not spec.enabled or not backend.accepts_counts
            or (spec.workers or _alive_workers(backend)) <= 1):
        # one worker: never an idle one to hedge with, and rounds ended early would only
        # queue the next round's jobs behind the last one's (measured: 3.5 s a round in
        # replay against the paper loop's 1.05 s)
        return solve_problem(problem, planner, backend, options, progress)
    return _Pipeline(problem, planner, backend, options, spec, progress).run()
