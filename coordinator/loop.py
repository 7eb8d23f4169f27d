"""The planning loop (SPEC §6; paper Fig. 3).

Repeat up to ``max_loops`` times: the task planner proposes a task sequence; every task of
it not yet solved (solved tasks are cached by manifold and the intersection pair at their
ends) becomes a :class:`MotionJob` for the motion backend; tagged samples stream back into
the task planner (:meth:`observe`, the RepMap counts) and each task's outcome updates it
(:meth:`update`); once every task of one sequence has a path, the plan is assembled: the
tasks' paths joined by the intersections' approach motions.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.motion_backend import MotionBackend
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
from folifarm.shared.problem import FoliationKind, Problem
from folifarm.shared.robot import load_panda


@dataclass(frozen=True)
class LoopOptions:
    """``max_loops``: task-planner rounds (SPEC: 100). ``time_limit``: motion-planning budget
    per task (s; paper: 2). ``rho``: probability of sampling the task's Gaussians (SPEC §4:
    0.8; 0 for tasks without distributions). ``wall_limit``: optional budget of the whole
    solve (s). ``seed``: base of every job's seed."""

    max_loops: int = 100
    time_limit: float = 2.0
    rho: float = 0.8
    seed: int = 0
    wall_limit: float | None = None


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
         gaussians: tuple[NDArray[np.float64], NDArray[np.float64]] | None) -> MotionJob:
    dof = len(problem.start.q)
    if gaussians is not None and len(task.components):
        means, chol = gaussians[0][task.components], gaussians[1][task.components]
        rho = options.rho
    else:
        means, chol, rho = np.zeros((0, dof)), np.zeros((0, dof, dof)), 0.0
    return MotionJob(
        job_id=f"{problem.cache_key}-{loop}-{k}", problem_key=problem.cache_key,
        manifold=task.manifold, start=task.start.configuration(problem, task.manifold),
        goal=task.goal.configuration(problem, task.manifold), means=means, choleskys=chol,
        rho=rho, time_limit=options.time_limit,
        seed=int(np.random.SeedSequence([options.seed, loop, k]).generate_state(1)[0]))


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


def solve_problem(problem: Problem, planner: TaskPlanner, backend: MotionBackend,
                  options: LoopOptions = LoopOptions(),
                  progress: ProgressCallback | None = None) -> PlanResult:
    """Run the planning loop; never raises for an unsolvable problem (see the status).

    ``loops`` of the result counts the rounds whose task sequence went to the motion
    planner (one ``progress`` call each); a round in which the task planner finds no
    sequence (``no_sequence``) or that the wall limit stops before it starts is not
    counted. ``options.wall_limit`` is checked before each round: a round that has begun
    is finished."""
    robot = load_panda(problem.finger_opening)
    t0 = time.perf_counter()
    caps = capabilities(planner)
    gaussians = caps.gaussians()
    observe = caps.observe if caps.observes else None
    # farm ingest: workers classify and count their samples themselves (issue 14)
    classifier = caps.classifier() if getattr(backend, "accepts_counts", False) else None
    paths: dict[tuple, NDArray[np.float64]] = {}
    tp_per_loop: list[float] = []
    motion_seconds = 0.0
    status, message, steps, loops = PlanStatus.MAX_LOOPS, "", (), 0
    pending_update = 0.0
    attempted = failed_total = 0
    for loop in range(1, options.max_loops + 1):
        if options.wall_limit is not None and time.perf_counter() - t0 > options.wall_limit:
            status = PlanStatus.TIME_LIMIT
            message = (f"the whole-solve time limit ({options.wall_limit:g} s) ran out after "
                       f"{loops} loops")
            break
        t_plan = time.perf_counter()
        try:
            sequence = planner.plan()
        except NoTaskSequenceError as exc:
            # not a round: nothing was planned and no progress line is shown; its time
            # (the last update and the failed search) goes to the previous round
            pending_update += time.perf_counter() - t_plan
            status, message = PlanStatus.NO_SEQUENCE, str(exc)
            break
        tp = pending_update + time.perf_counter() - t_plan
        todo = [(k, t) for k, t in enumerate(sequence.tasks) if t.key not in paths]
        jobs = [_job(problem, t, loop, k, options, gaussians) for k, t in todo]
        task_of = {j.job_id: t for j, (_, t) in zip(jobs, todo, strict=True)}
        t_update = 0.0

        def on_feedback(job: MotionJob, samples, tags, _task_of=task_of) -> None:
            nonlocal t_update
            if observe is not None:
                t1 = time.perf_counter()
                observe(_task_of[job.job_id], np.asarray(samples), np.asarray(tags))
                t_update += time.perf_counter() - t1

        def on_counts(job: MotionJob, counts, _task_of=task_of) -> None:
            nonlocal t_update
            t1 = time.perf_counter()
            caps.observe_counts(_task_of[job.job_id], counts)
            t_update += time.perf_counter() - t1

        t_motion = time.perf_counter()
        if not jobs:
            outcomes = []
        elif classifier is not None:
            outcomes = backend.solve_jobs(problem, jobs, on_feedback,  # type: ignore[call-arg]
                                          classifier=classifier, on_counts=on_counts)
        else:
            outcomes = backend.solve_jobs(problem, jobs, on_feedback)
        motion_seconds += time.perf_counter() - t_motion - t_update
        failed = 0
        t1 = time.perf_counter()
        for outcome in outcomes:
            res = outcome.result
            if res is None or not res.status.is_planning_outcome:
                continue  # not run, or could not run: nothing learnt about the task
            task = task_of[outcome.job.job_id]
            attempted += 1
            if res.solved:
                paths[task.key] = res.path
            else:
                failed += 1
            planner.update(task, TaskFeedback(res.solved, res.samples, res.tags,
                                              res.path if res.solved else None))
        pending_update = t_update + time.perf_counter() - t1
        failed_total += failed
        tp_per_loop.append(tp)
        loops = loop
        if progress is not None:
            progress(LoopProgress(loop, len(sequence), len(jobs), failed, tp, motion_seconds))
        if all(t.key in paths for t in sequence.tasks):
            status, steps = PlanStatus.SOLVED, assemble(problem, sequence, paths)
            break
    if status is PlanStatus.MAX_LOOPS:
        message = f"no task sequence was fully planned in {options.max_loops} loops"
    if pending_update and tp_per_loop:
        tp_per_loop[-1] += pending_update
    elif pending_update:
        tp_per_loop.append(pending_update)
    return PlanResult(
        status=status, problem=problem.name, planner=caps.name,
        loops=loops, wall_seconds=time.perf_counter() - t0,
        task_planner_seconds=float(sum(tp_per_loop)), motion_planner_seconds=motion_seconds,
        task_planner_seconds_per_loop=tuple(tp_per_loop), steps=steps, robot=problem.robot,
        joint_names=tuple(robot.joint_names), tool_frame=robot.tool_frame, seed=options.seed,
        message=message, fixed_joints=robot.fixed_joints, tasks_attempted=attempted,
        tasks_failed=failed_total)
