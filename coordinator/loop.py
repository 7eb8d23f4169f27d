"""The planning loop (SPEC §6; paper Fig. 3).

Repeat up to ``max_loops`` times: the task planner proposes a task sequence; every task of
it not yet solved (solved tasks are cached by manifold and the intersection pair at their
ends) becomes a :class:`MotionJob` for the motion backend; tagged samples stream back into
the task planner (:meth:`observe`, the RepMap counts) and each task's outcome updates it
(:meth:`update`); once every task of one sequence has a path, the plan is assembled: the
tasks' paths joined by the intersections' approach motions.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.motion_backend import (
    CountsCallback,
    FeedbackCallback,
    JobOutcome,
    MotionBackend,
)
from folifarm.coordinator.plan_result import PlanResult, PlanStatus, PlanStep, StepKind
from folifarm.coordinator.tasks import (
    EndKind,
    NoTaskSequenceError,
    Task,
    TaskFeedback,
    TaskPlanner,
    TaskSequence,
    capabilities,
)
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.motion_result import MotionStatus
from folifarm.shared.problem import FoliationKind, Problem
from folifarm.shared.robot import load_robot


@dataclass(frozen=True)
class LoopOptions:
    """``max_loops``: task-planner rounds (SPEC: 100). ``time_limit``: motion-planning budget
    per task (s; paper: 2). ``rho``: probability of sampling the task's Gaussians (SPEC §4:
    0.8; 0 for tasks without distributions). ``wall_limit``: optional budget of the whole
    solve (s). ``seed``: base of every job's seed. ``clock``: the loop's time source (s;
    ``time.perf_counter``; a test's own where its rule is about time)."""

    max_loops: int = 100
    time_limit: float = 2.0
    rho: float = 0.8
    seed: int = 0
    wall_limit: float | None = None
    clock: Callable[[], float] = field(default=time.perf_counter, compare=False, repr=False)


@dataclass(frozen=True)
class LoopProgress:
    loop: int
    n_tasks: int
    n_new: int
    n_failed: int
    task_planner_seconds: float
    motion_seconds: float


ProgressCallback = Callable[[LoopProgress], None]


def _job(problem: Problem, task: Task, loop: int, k: int, options: LoopOptions,
         gaussians: tuple[NDArray[np.float64], NDArray[np.float64]] | None,
         hedge: bool = False) -> MotionJob:
    """The job of ``task``: the ``k``-th of round ``loop``'s best sequence (its task
    index), or with ``hedge`` the ``k``-th hedge job of the round (speculative dispatch).
    Ids and seeds of the two kinds never collide, however long a sequence is."""
    dof = len(problem.start.q)
    # (a hedge's marker is not a trailing 0 or 1: SeedSequence([s, l, 1, 0]) equals
    # SeedSequence([s, l, 1]), trailing zero words do not count)
    tag, entropy = (f"h{k}", [options.seed, loop, k, 0x4ED6E]) if hedge else \
        (str(k), [options.seed, loop, k])
    if gaussians is not None and len(task.components):
        means, chol = gaussians[0][task.components], gaussians[1][task.components]
        rho = options.rho
    else:
        means, chol, rho = np.zeros((0, dof)), np.zeros((0, dof, dof)), 0.0
    return MotionJob(
        job_id=f"{problem.cache_key}-{loop}-{tag}", problem_key=problem.cache_key,
        manifold=task.manifold, start=task.start.configuration(problem, task.manifold),
        goal=task.goal.configuration(problem, task.manifold), means=means, choleskys=chol,
        rho=rho, time_limit=options.time_limit,
        seed=int(np.random.SeedSequence(entropy).generate_state(1)[0]))


def assemble(problem: Problem, sequence: TaskSequence,
             paths: dict[tuple, NDArray[np.float64]]) -> tuple[PlanStep, ...]:
    """The plan's steps: each task's path, and between two tasks the approach motion of the
    intersection they share, oriented in the direction of travel."""
    steps: list[PlanStep] = []
    for k, task in enumerate(sequence.tasks):
        fol = problem.foliations[task.manifold.foliation]
        grasp = fol.kind is FoliationKind.GRASP
        steps.append(PlanStep(
            foliation=fol.name, kind=StepKind.GRASP if grasp else StepKind.PLACEMENT,
            manifold=problem.manifold_name(task.manifold), coparam=problem.coparam(task.manifold),
            path=paths[task.key],
            tilt_tolerance_rad=fol.constraint.tilt_tolerance if grasp and fol.constraint
            else None,
            yaw_tolerance_rad=fol.constraint.yaw_tolerance if grasp and fol.constraint
            else None))
        if k + 1 < len(sequence.tasks) and task.goal.kind is EndKind.INTERSECTION:
            it = problem.intersections[task.goal.index]
            motion = it.motion if task.manifold == it.placement else it.motion[::-1]
            pf = problem.foliations[it.placement.foliation]
            gf = problem.foliations[it.grasp.foliation]
            steps.append(PlanStep(
                foliation=pf.name, kind=StepKind.INTERSECTION,
                manifold=f"{problem.manifold_name(it.placement)}|"
                         f"{problem.manifold_name(it.grasp)}",
                coparam=problem.coparam(it.placement), path=np.array(motion),
                coparam_grasp=problem.coparam(it.grasp), grasp_foliation=gf.name))
    return tuple(steps)


class LoopRounds:
    """The bookkeeping of one solve's rounds, shared by :func:`solve_problem` and
    :func:`~folifarm.coordinator.speculative.solve_speculative`: the wall limit and the task
    planner's :meth:`plan`, the jobs' feedback into the planner, the round's outcomes
    (paths, :meth:`update`, counters), the progress lines and the :class:`PlanResult`.

    **Timing** (s, ``options.clock``: ``time.perf_counter`` unless a test gives its own).
    Task-planner time is every second spent in the task planner: :meth:`plan` (and whatever
    a caller times with :meth:`planner_time`, e.g. speculative alternatives),
    ``observe``/``observe_counts`` while jobs run, ``update`` after them. It is charged to
    the round whose :meth:`plan` it precedes: a round's entry of
    ``task_planner_seconds_per_loop`` is the previous round's observe + update time plus its
    own plan; what follows the last round (its observe + update, a :meth:`plan` that found
    no sequence) is added to the last entry, or is the only entry when no round ran.
    ``motion_planner_seconds``: the time inside :meth:`motion` minus the observe time within
    it. Feedback callbacks may run on several threads (speculative rounds): they observe
    under :attr:`lock`, which also guards the time counter."""

    def __init__(self, problem: Problem, planner: TaskPlanner, backend: MotionBackend,
                 options: LoopOptions) -> None:
        self.robot = load_robot(problem.robot)
        self.clock = options.clock
        self.t0 = self.clock()
        self.problem, self.planner, self.backend, self.options = (problem, planner, backend,
                                                                  options)
        self.caps = capabilities(planner)
        self.gaussians = self.caps.gaussians()
        # farm ingest: workers classify and count their samples themselves (issue 14)
        self.classifier = self.caps.classifier() if backend.accepts_counts else None
        self.lock = threading.Lock()  # the planner's counts, fed by several calls at once
        self.paths: dict[tuple, NDArray[np.float64]] = {}
        self.status, self.message, self.loops = PlanStatus.MAX_LOOPS, "", 0
        self.steps: tuple[PlanStep, ...] = ()
        self.attempted = self.failed_total = 0
        self.grasp_attempted = self.grasp_failed = 0  # the same, tasks in grasp manifolds
        self.motion_seconds = 0.0
        self.tp_per_loop: list[float] = []
        self._planner_s = 0.0  # task-planner time not yet charged to a round
        self._tp = 0.0  # the current round's task-planner time

    def plan(self) -> TaskSequence | None:
        """The round's task sequence; ``None`` (and the status set) when the wall limit has
        run out or the planner finds none: the solve ends, the round is not counted."""
        wall = self.options.wall_limit
        if wall is not None and self.clock() - self.t0 > wall:
            self.status = PlanStatus.TIME_LIMIT
            self.message = (f"the whole-solve time limit ({wall:g} s) ran out after "
                            f"{self.loops} loops")
            return None
        t_plan = self.clock()
        try:
            sequence = self.planner.plan()
        except NoTaskSequenceError as exc:
            self.status, self.message = PlanStatus.NO_SEQUENCE, str(exc)
            return None
        finally:
            self._planner_s += self.clock() - t_plan
        return sequence

    @contextmanager
    def planner_time(self) -> Iterator[None]:
        """Count the block as task-planner time (take :attr:`lock` first where callbacks of
        several threads may count at once)."""
        t1 = self.clock()
        yield
        self._planner_s += self.clock() - t1

    def callbacks(self, task_of: dict[str, Task]) -> tuple[FeedbackCallback, CountsCallback]:
        """``on_feedback``/``on_counts`` feeding the jobs ``task_of`` (job id → task) into
        the planner (observe time counted as task-planner time)."""
        caps = self.caps

        def on_feedback(job: MotionJob, samples: Any, tags: Any) -> None:
            if caps.observes:
                with self.lock, self.planner_time():
                    caps.observe(task_of[job.job_id], np.asarray(samples), np.asarray(tags),
                                 job=job.job_id)

        def on_counts(job: MotionJob, counts: Any) -> None:
            with self.lock, self.planner_time():
                caps.observe_counts(task_of[job.job_id], counts, job=job.job_id)

        return on_feedback, on_counts

    def solve_jobs(self, jobs: list[MotionJob], on_feedback: FeedbackCallback,
                   on_counts: CountsCallback, cancel: threading.Event | None = None
                   ) -> list[JobOutcome]:
        """One :meth:`MotionBackend.solve_jobs` call (none for no jobs): counted feedback
        when the backend :attr:`~MotionBackend.accepts_counts` and the planner counts,
        ``cancel`` passed on when given (a backend that accepts counts takes it)."""
        if not jobs:
            return []
        kw: dict[str, Any] = {} if cancel is None else {"cancel": cancel}
        if self.classifier is not None:
            kw.update(classifier=self.classifier, on_counts=on_counts)
        return self.backend.solve_jobs(self.problem, jobs, on_feedback, **kw)

    @contextmanager
    def motion(self) -> Iterator[None]:
        """The round's motion planning: ends its task-planner time; the block's time, less
        the observe time within it, is motion-planner time."""
        self._tp += self._planner_s
        self._planner_s = 0.0
        t_motion = self.clock()
        yield
        self.motion_seconds += self.clock() - t_motion - self._planner_s

    def finish_round(self, loop: int, n_tasks: int, task_of: dict[str, Task],
                     outcomes: Iterable[JobOutcome], progress: ProgressCallback | None,
                     cancelled: frozenset[str] = frozenset()) -> None:
        """Report the round's outcomes to the planner (:meth:`report`) and count the round
        (:meth:`count_round`); ``n_tasks``: the length of the round's sequence."""
        unsolved = self.report(task_of, outcomes, cancelled)
        self.count_round(loop, n_tasks, len(task_of), len(unsolved), progress)

    def report(self, task_of: dict[str, Task], outcomes: Iterable[JobOutcome],
               cancelled: frozenset[str] | set[str] = frozenset()) -> list[Task]:
        """Report ``outcomes`` to the planner, in order (under :attr:`lock`: jobs still
        running may be observing); the tasks whose outcome failed.

        An outcome that says nothing about its task is skipped: not run, ``COULD_NOT_RUN``,
        or ``CANCELLED`` for a job in ``cancelled`` (stopped because another sequence won or
        its worker was wanted); a solved one's path is kept."""
        unsolved: list[Task] = []
        t1 = self.clock()
        with self.lock:
            for outcome in outcomes:
                res = outcome.result
                task = task_of[outcome.job.job_id]
                if (res is None or not res.status.is_planning_outcome
                        or (res.status is MotionStatus.CANCELLED
                            and outcome.job.job_id in cancelled)):
                    # not run, could not run, or stopped on purpose: nothing learnt about
                    # the task but its samples (the planner drops what it held for the job)
                    self.caps.abandon(task, outcome.job.job_id)
                    continue
                self.attempted += 1
                grasp = (self.problem.foliations[task.manifold.foliation].kind
                         is FoliationKind.GRASP)
                self.grasp_attempted += grasp
                if res.solved:
                    self.paths[task.key] = res.path
                else:
                    unsolved.append(task)
                    self.grasp_failed += grasp
                self.planner.update(task, TaskFeedback(res.solved, res.samples, res.tags,
                                                       res.path if res.solved else None,
                                                       job=outcome.job.job_id))
            self._planner_s += self.clock() - t1
        self.failed_total += len(unsolved)
        return unsolved

    def count_round(self, loop: int, n_tasks: int, n_new: int, n_failed: int,
                    progress: ProgressCallback | None) -> None:
        """Count round ``loop`` (its sequence ``n_tasks`` long, ``n_new`` jobs sent,
        ``n_failed`` outcomes failed) and show its progress line; its task-planner time is
        what :meth:`motion` blocks have ended since the last round was counted."""
        self.tp_per_loop.append(self._tp)
        self.loops = loop
        if progress is not None:
            progress(LoopProgress(loop, n_tasks, n_new, n_failed, self._tp,
                                  self.motion_seconds))
        self._tp = 0.0

    def complete(self, sequences: Sequence[TaskSequence]) -> bool:
        """Whether one of ``sequences`` has a path for every task; the first such is the
        plan (status ``SOLVED``)."""
        for seq in sequences:
            if all(t.key in self.paths for t in seq.tasks):
                self.status, self.message = PlanStatus.SOLVED, ""
                self.steps = assemble(self.problem, seq, self.paths)
                return True
        return False

    def result(self) -> PlanResult:
        """The solve's :class:`PlanResult` (the time after the last round charged to it)."""
        if self.status is PlanStatus.MAX_LOOPS:
            self.message = f"no task sequence was fully planned in {self.options.max_loops} loops"
        tp_per_loop = list(self.tp_per_loop)
        left = self._planner_s + self._tp  # after the last counted round
        if left and tp_per_loop:
            tp_per_loop[-1] += left
        elif left:
            tp_per_loop.append(left)
        robot = self.robot
        return PlanResult(
            status=self.status, problem=self.problem.name, planner=self.caps.name,
            loops=self.loops, wall_seconds=self.clock() - self.t0,
            task_planner_seconds=float(sum(tp_per_loop)),
            motion_planner_seconds=self.motion_seconds,
            task_planner_seconds_per_loop=tuple(tp_per_loop), steps=self.steps,
            robot=self.problem.robot.name, robot_digest=self.problem.robot.digest,
            joint_names=tuple(robot.joint_names),
            tool_frame=robot.tool_frame, seed=self.options.seed, message=self.message,
            fixed_joints=robot.fixed_joints, tasks_attempted=self.attempted,
            tasks_failed=self.failed_total, grasp_tasks_attempted=self.grasp_attempted,
            grasp_tasks_failed=self.grasp_failed)


def solve_problem(problem: Problem, planner: TaskPlanner, backend: MotionBackend,
                  options: LoopOptions = LoopOptions(),
                  progress: ProgressCallback | None = None) -> PlanResult:
    """Run the planning loop; never raises for an unsolvable problem (see the status).

    ``loops`` of the result counts the rounds whose task sequence went to the motion
    planner (one ``progress`` call each); a round in which the task planner finds no
    sequence (``no_sequence``) or that the wall limit stops before it starts is not
    counted. ``options.wall_limit`` is checked before each round: a round that has begun
    is finished. Timings: :class:`LoopRounds`."""
    rounds = LoopRounds(problem, planner, backend, options)
    for loop in range(1, options.max_loops + 1):
        sequence = rounds.plan()
        if sequence is None:
            break
        todo = [(k, t) for k, t in enumerate(sequence.tasks) if t.key not in rounds.paths]
        jobs = [_job(problem, t, loop, k, options, rounds.gaussians) for k, t in todo]
        task_of = {j.job_id: t for j, (_, t) in zip(jobs, todo, strict=True)}
        on_feedback, on_counts = rounds.callbacks(task_of)
        with rounds.motion():
            outcomes = rounds.solve_jobs(jobs, on_feedback, on_counts)
        rounds.finish_round(loop, len(sequence), task_of, outcomes, progress)
        if rounds.complete([sequence]):
            break
    return rounds.result()
