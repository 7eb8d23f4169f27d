"""Speculative dispatch (beyond the paper; issue 14): while the best task sequence's tasks
run, idle workers plan the tasks of the next-best alternative sequences; the first
sequence whose every task has a path wins and the others are cancelled.

**Alternatives** (:func:`alternatives`) come from the task planner's own costs: for the
RepMap planners (their public ``path_costs()`` and ``last_path`` over their
:class:`RepMapGraph`: ``mtg-repmap``'s edge weights, ``mdp-repmap``'s edge costs) and
``mtg`` (its edge weights over the mode-transition graph), each mode switch
(inter-manifold edge, or ``mtg`` edge) of the best path is banned in turn and the
shortest path recomputed (Yen's first deviations); the distinct sequences are ranked by
their cost under the planner's unchanged costs, the ``k`` cheapest kept.
Other planners (``mdp``) have none: the round is the paper's.

**A round** (:func:`solve_speculative`): the best sequence and up to ``max_alternatives``
alternatives while their new tasks fit the idle workers (``workers`` minus the best
sequence's jobs); a task shared by several sequences is planned once (by the first).
Each sequence's jobs are one :meth:`solve_jobs` call, all at once, in threads; feedback
of every call feeds the same counts (one lock). When a call returns, the sequences whose
tasks are all solved are complete; the lowest-ranked complete one wins and every other
call is cancelled. A cancelled speculative job's ``CANCELLED`` outcome is not reported to
the planner (nothing was learnt but its samples, already counted); every other outcome
is, after the round, in (sequence, task) order. Job seeds are those of the paper loop
(round, sequence rank, task index), so a run is reproducible for a given worker count up
to the workers' timing (which sequence finishes first).

``enabled=False`` is the paper-faithful loop (:func:`~folifarm.coordinator.loop.solve_problem`).
"""

from __future__ import annotations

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
from folifarm.coordinator.plan_result import PlanResult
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
    """``enabled``: dispatch alternatives (``False``: the paper's loop). ``workers``: farm
    size the round plans for (0: the backend's alive workers each round; fix it for runs
    reproducible across farms). ``max_alternatives``: alternatives per round at most."""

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


class _Round:
    """One speculative round: a :meth:`solve_jobs` call per sequence, in threads, until a
    sequence is complete (then the other calls are cancelled) or every call returned."""

    def __init__(self, rounds: LoopRounds, seqs: list[TaskSequence],
                 calls: list[list[tuple[MotionJob, Task]]]) -> None:
        self.rounds, self.seqs, self.calls = rounds, seqs, calls
        self.task_of = {j.job_id: t for c in calls for j, t in c}
        self.on_feedback, self.on_counts = rounds.callbacks(self.task_of)
        self.cancels = [threading.Event() for _ in seqs]
        self.results: dict[int, list[JobOutcome]] = {}
        self.done = threading.Condition()
        #: exceptions of the calls (e.g. the backend closed at shutdown): :meth:`run`
        #: raises the first after every call has ended, as the paper loop's call would
        self.errors: list[Exception] = []

    def _call(self, si: int) -> None:
        jobs = [j for j, _ in self.calls[si]]
        try:
            out = self.rounds.solve_jobs(jobs, self.on_feedback, self.on_counts,
                                         cancel=self.cancels[si])
        except Exception as exc:  # noqa: BLE001 - re-raised by run(), as the paper loop would
            self.errors.append(exc)
            for ev in self.cancels:  # the other calls stop too
                ev.set()
            out = [JobOutcome(j, None) for j in jobs]
        with self.done:
            self.results[si] = out
            self.done.notify_all()

    def run(self) -> None:
        threads = [threading.Thread(target=self._call, args=(si,), daemon=True)
                   for si in range(len(self.seqs))]
        for th in threads:
            th.start()
        solved = set(self.rounds.paths)
        winner: int | None = None
        with self.done:
            while len(self.results) < len(self.seqs) and winner is None:
                self.done.wait(0.1)
                for out in self.results.values():
                    solved |= {self.task_of[o.job.job_id].key for o in out
                               if o.result is not None and o.result.solved}
                complete = [si for si, s in enumerate(self.seqs)
                            if all(t.key in solved for t in s.tasks)]
                if complete:
                    winner = complete[0]
        if winner is not None:
            for si, ev in enumerate(self.cancels):
                if si != winner:
                    ev.set()
        for th in threads:
            th.join()
        if self.errors:
            raise self.errors[0]

    def outcomes(self) -> tuple[list[JobOutcome], frozenset[str]]:
        """Every call's outcomes, in (sequence, task) order, and the ids of the jobs of the
        cancelled calls."""
        out = [o for si in range(len(self.seqs)) for o in self.results.get(si, [])]
        cancelled = frozenset(j.job_id for si, c in enumerate(self.calls)
                              if self.cancels[si].is_set() for j, _ in c)
        return out, cancelled


def _alive_workers(backend: MotionBackend) -> int:
    status = getattr(backend, "status", None)
    return len(status().alive_workers) if status is not None else 1


def _sequences(planner: TaskPlanner, best: TaskSequence, solved: set[tuple], workers: int,
               spec: SpeculativeOptions) -> list[TaskSequence]:
    """``best`` and the alternatives whose new tasks fit the idle workers (module
    docstring); ``solved``: the keys of the tasks that have a path."""
    idle = workers - len({t.key for t in best.tasks} - solved)
    seqs = [best]
    if idle > 0:
        for alt in alternatives(planner, best, spec.max_alternatives):
            taken = {t.key for s in seqs for t in s.tasks} | solved
            extra = len({t.key for t in alt.tasks} - taken)
            if extra == 0 or extra > idle:
                continue
            seqs.append(alt)
            idle -= extra
    return seqs


def solve_speculative(problem: Problem, planner: TaskPlanner, backend: MotionBackend,
                      options: LoopOptions | None = None,
                      spec: SpeculativeOptions | None = None,
                      progress: ProgressCallback | None = None) -> PlanResult:
    """The planning loop with speculative dispatch (module docstring); the paper's loop
    when ``spec.enabled`` is false or the backend cannot cancel a call (its
    :attr:`~folifarm.coordinator.motion_backend.MotionBackend.accepts_counts` is false).
    Rounds, outcomes and timings are kept as in the paper's loop
    (:class:`~folifarm.coordinator.loop.LoopRounds`; choosing the alternatives is
    task-planner time)."""
    options = options or LoopOptions()
    spec = spec or SpeculativeOptions()
    if not spec.enabled or not backend.accepts_counts:
        return solve_problem(problem, planner, backend, options, progress)
    rounds = LoopRounds(problem, planner, backend, options)
    for loop in range(1, options.max_loops + 1):
        best = rounds.plan()
        if best is None:
            break
        with rounds.planner_time():
            seqs = _sequences(planner, best, set(rounds.paths),
                              spec.workers or _alive_workers(backend), spec)
        # jobs: each unsolved task once, in the first sequence that has it
        owner: dict[tuple, int] = {}
        calls: list[list[tuple[MotionJob, Task]]] = [[] for _ in seqs]
        for si, seq in enumerate(seqs):
            for k, t in enumerate(seq.tasks):
                if t.key in rounds.paths or t.key in owner:
                    continue
                owner[t.key] = si
                calls[si].append((_job(problem, t, loop, 100 * si + k, options,
                                       rounds.gaussians), t))
        rnd = _Round(rounds, seqs, calls)
        with rounds.motion():
            rnd.run()
        outcomes, cancelled = rnd.outcomes()
        rounds.finish_round(loop, len(best), rnd.task_of, outcomes, progress, cancelled)
        if rounds.complete(seqs):
            break
    return rounds.result()
