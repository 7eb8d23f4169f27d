"""``folifarm bench motion``: the worker's planner against OMPL on the same tasks.

Planners (same tasks, same :class:`PlanningWorld` checks, same time limit):

* ``folifarm``: :class:`MotionPlanner` with uniform sampling (ρ = 0);
* ``folifarm-coal``: the same with Coal alone as collision checker (no sphere broadphase),
  the "before" of the two-tier checker (issue 11), same seeds;
* ``folifarm-biased``: ρ = 0.8 with Gaussians fitted to the solutions of a few training
  tasks of each family (a stand-in for the roadmap);
* ``ompl-rrtconnect-projected``: :class:`OmplPlanner` (ProjectedStateSpace + RRTConnect,
  the worker's projection as ``project()``).

Statistics per planner: ``success_rate``; ``median_seconds``/``p90_seconds`` over all tasks
(an unsolved task counts with the time it used, about the limit); ``median_path_length``
(rad) over solved tasks; ``samples_per_second`` (configurations tagged by the planner, or
validity checks for OMPL, per planning second); ``coal_fraction``: share of the checked
configurations that reached Coal (the rest the spheres proved free);
``dense_valid_rate``: share of returned paths that pass an independent re-check (fresh
Coal models without clearance, the constraint's own tolerances, joint limits) by linear
interpolation every 0.005 rad.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from folifarm.bench.motion_tasks import (
    FAMILIES,
    TASK_SELECTION,
    MotionTask,
    build_tasks,
    world_for,
)
from folifarm.bench.ompl_peer import OmplPlanner, seed_ompl
from folifarm.shared.collision import CollisionWorld
from folifarm.shared.motion_result import path_length
from folifarm.shared.problem import Problem
from folifarm.shared.robot import load_panda, load_robot
from folifarm.shared.tags import SampleTag
from folifarm.workers.planner import MotionPlanner, PlannerOptions
from folifarm.workers.sampler import Gaussian

PLANNERS = ("folifarm", "folifarm-biased", "ompl-rrtconnect-projected", "folifarm-coal")
OMPL = PLANNERS[2]
PROBLEMS = ("simple", "simple-obstacles", "crossing-small")
DENSE_RESOLUTION = 0.005
TRAINING_PER_FAMILY = 3


@dataclass(frozen=True)
class BenchOptions:
    """``tasks``: number of benchmark tasks; ``seed``: of the task draw and the planners;
    ``time_limit``: per planning call (s); ``clearance``: collision margin (m);
    ``rate_configurations``: uniform configurations per scene for the checker rates and the
    two-tier/Coal agreement count;
    ``broadphase``: two-tier collision checks for every planner (``False``: Coal alone, and
    no separate ``folifarm-coal`` run)."""

    tasks: int = 30
    seed: int = 0
    time_limit: float = 2.0
    clearance: float = 0.003
    progress: bool = True
    broadphase: bool = True
    rate_configurations: int = 3000


@dataclass(frozen=True)
class Run:
    """One planner on one task."""

    planner: str
    task: str
    family: str
    solved: bool
    seconds: float
    path_length: float
    samples: int
    dense_valid: bool | None  # None when unsolved
    checks: int = 0  # configurations through the planning world's collision checks
    coal_checks: int = 0  # of those, configurations that reached Coal


def dense_valid(problem: Problem, task: MotionTask, path: NDArray[np.float64]) -> bool:
    """Independent re-check of ``path`` by linear interpolation every 0.005 rad."""
    robot = load_robot(problem.robot)
    world = CollisionWorld(robot, problem.scene, task.object_state, clearance=0.0)
    if len(path) == 0 or not np.all(np.isfinite(path)):
        return False
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / DENSE_RESOLUTION)), 1)
        for t in np.linspace(0.0, 1.0, n + 1):
            q = a + t * (b - a)
            if world.classify(q) is not SampleTag.VALID:
                return False
            if task.constraint is not None and not task.constraint.satisfied_at(robot.fk(q)):
                return False
    return True


def fit_gaussians(paths: list[NDArray[np.float64]], chunk: int = 8,
                  regularisation: float = 0.02) -> list[Gaussian]:
    """Gaussians over consecutive chunks of waypoints of earlier solutions (rad²
    ``regularisation`` added to every covariance's diagonal)."""
    out: list[Gaussian] = []
    for p in paths:
        for part in np.array_split(p, max(len(p) // chunk, 1)):
            if len(part) < 2:
                continue
            cov = np.cov(part.T) + regularisation * np.eye(part.shape[1])
            out.append(Gaussian(part.mean(axis=0), (cov + cov.T) / 2))
    return out


def _folifarm(problem: Problem, task: MotionTask, opts: PlannerOptions,
              gaussians: list[Gaussian], name: str) -> Run:
    planner = MotionPlanner(load_robot(problem.robot), problem.scene,
                            task.object_state, task.constraint, opts)
    r = planner.plan(task.q_start, task.q_goal, gaussians)
    return Run(name, task.label, task.family, r.solved, r.planning_seconds, r.path_length,
               r.n_samples, dense_valid(problem, task, r.path) if r.solved else None,
               planner.world.collision_checks, planner.world.coal_checks)


def _ompl(problem: Problem, task: MotionTask, options: BenchOptions) -> Run:
    world = world_for(problem, task, options.clearance, options.broadphase)
    r = OmplPlanner(world).plan(task.q_start, task.q_goal, options.time_limit)
    return Run(OMPL, task.label, task.family, r.solved, r.seconds,
               path_length(r.path) if r.solved else 0.0, r.checks,
               dense_valid(problem, task, r.path) if r.solved else None,
               world.collision_checks, world.coal_checks)


def bare_collision_rate(problem: Problem, task: MotionTask, clearance: float,
                        n: int = 3000, seed: int = 0, shared: bool = False,
                        broadphase: bool = True) -> float:
    """Collision checks per second on uniform random configurations of the checker the
    planners use, :meth:`PlanningWorld.collision_tag` (one call per configuration, as for
    samples; two-tier with ``broadphase``, else Coal alone: one forward kinematics, then arm
    and object groups, each stopping at its first hit), without the constraint; with
    ``shared``, of :meth:`CollisionWorld.classify` instead (limits, a forward kinematics per
    group)."""
    world = world_for(problem, task, clearance, broadphase)
    check = world.collision.classify if shared else world.collision_tag
    Q = load_panda().random_configurations(np.random.default_rng(seed), n)
    check(Q[0])  # compiled code loaded before timing
    t0 = time.perf_counter()
    for q in Q:
        check(q)
    return n / (time.perf_counter() - t0)


def collision_rates(problem: Problem, task: MotionTask, clearance: float, n: int = 3000,
                    seed: int = 0) -> dict[str, float]:
    """Two-tier and Coal-only checkers on the same ``n`` uniform random configurations of
    ``task``'s scene and object state (configurations/s, one core, one call per
    configuration as for samples): ``collision_checks_per_second`` (two-tier),
    ``coal_checks_per_second`` (Coal alone), ``batched_checks_per_second`` (two-tier on the
    whole batch, as for edges), ``coal_fraction`` (share of configurations that reached
    Coal) and ``disagreements`` (configurations whose tags differ; must be 0)."""
    robot = load_panda()
    Q = robot.random_configurations(np.random.default_rng(seed), n)
    worlds = {bp: world_for(problem, task, clearance, bp) for bp in (True, False)}
    tags = {bp: np.zeros(n, np.uint8) for bp in worlds}
    spent = dict.fromkeys(worlds, 0.0)
    for w in worlds.values():
        w.collision_tag(Q[0])  # compiled code loaded before timing
    # Interleaved chunks, so that a busy machine slows both checkers alike.
    for chunk in np.array_split(np.arange(n), max(n // 250, 1)):
        for bp, world in worlds.items():
            t0 = time.perf_counter()
            tags[bp][chunk] = [int(world.collision_tag(q)) for q in Q[chunk]]
            spent[bp] += time.perf_counter() - t0
    rate = {bp: n / max(spent[bp], 1e-12) for bp in worlds}
    batched_rate, coal_fraction, batched = 0.0, 1.0, None  # no broadphase for this world
    two = worlds[True].two_tier
    if two is not None:
        c0, k0 = two.coal_configurations, two.checks
        t0 = time.perf_counter()
        batched = two.tags(Q)
        batched_rate = n / (time.perf_counter() - t0)
        coal_fraction = (two.coal_configurations - c0) / (two.checks - k0)
    return {"collision_checks_per_second": rate[True], "coal_checks_per_second": rate[False],
            "batched_checks_per_second": batched_rate, "coal_fraction": coal_fraction,
            "two_tier_over_coal": rate[True] / rate[False], "configurations": n,
            "disagreements": int(np.count_nonzero(tags[True] != tags[False])
                                 + (0 if batched is None
                                    else np.count_nonzero(batched != tags[False])))}


def _stats(runs: list[Run]) -> dict[str, Any]:
    if not runs:
        return {}
    secs = np.array([r.seconds for r in runs])
    solved = [r for r in runs if r.solved]
    return {
        "tasks": len(runs),
        "solved": len(solved),
        "success_rate": len(solved) / len(runs),
        "median_seconds": float(np.median(secs)),
        "p90_seconds": float(np.percentile(secs, 90)),
        "median_path_length": float(np.median([r.path_length for r in solved]))
        if solved else None,
        "samples_per_second": float(sum(r.samples for r in runs) / max(secs.sum(), 1e-9)),
        "checks_per_second": float(sum(r.checks for r in runs) / max(secs.sum(), 1e-9)),
        "coal_fraction": float(sum(r.coal_checks for r in runs)
                               / max(sum(r.checks for r in runs), 1)),
        "dense_valid_rate": float(np.mean([bool(r.dense_valid) for r in solved]))
        if solved else None,
    }


def report_planners(runs: list[Run]) -> dict[str, dict[str, Any]]:
    return {name: _stats([r for r in runs if r.planner == name]) for name in PLANNERS}


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if not a or b is None else float(b / a)


def _targets(sliding: dict[str, dict[str, Any]], by_family: dict[str, dict[str, Any]],
             overall: dict[str, dict[str, Any]], bare: float) -> dict[str, Any]:
    """The issue's targets for ``folifarm``: success on the sliding tasks (≥ 0.95), the
    ratio of OMPL's median time to ours on the same (sliding) tasks (≥ 3; also per sliding
    family), and ``samples_per_second`` over the bare collision rate (≥ 1/3; also with every
    configuration through the checker, dense edge checks included, which is how OMPL's
    figure counts)."""
    ours, peer = sliding.get(PLANNERS[0], {}), sliding.get(OMPL, {})
    fam = {f: _ratio(by_family[f].get(PLANNERS[0], {}).get("median_seconds"),
                     by_family[f].get(OMPL, {}).get("median_seconds"))
           for f in ("slide", "slide-obstacle")}
    o = overall.get(PLANNERS[0], {})
    return {
        "sliding_success_rate": ours.get("success_rate"),
        "sliding_median_speedup_vs_ompl": _ratio(ours.get("median_seconds"),
                                                 peer.get("median_seconds")),
        "median_speedup_vs_ompl_by_family": fam,
        "samples_per_second_over_bare": (o.get("samples_per_second", 0.0) / bare
                                         if bare else None),
        "checks_per_second_over_bare": (o.get("checks_per_second", 0.0) / bare
                                        if bare else None),
        "median_speedup_two_tier_vs_coal_only": _ratio(
            o.get("median_seconds"), overall.get(PLANNERS[3], {}).get("median_seconds")),
    }


def run_motion_bench(options: BenchOptions) -> dict[str, Any]:
    """Run the benchmark; returns the JSON-ready report."""
    from folifarm.coordinator.construction import load_problem

    t_start = time.perf_counter()
    seed_ompl(options.seed)
    problems = {name: load_problem(name) for name in PROBLEMS}
    tasks, training = build_tasks(problems, options.tasks, options.seed, options.clearance,
                                  TRAINING_PER_FAMILY)
    base = PlannerOptions(rho=0.0, time_limit=options.time_limit,
                          clearance=options.clearance, seed=options.seed,
                          broadphase=options.broadphase)
    planners = PLANNERS if options.broadphase else PLANNERS[:3]
    # Gaussians per family from the uniform planner's solutions of the training tasks.
    train_opts = PlannerOptions(time_limit=options.time_limit,
                                clearance=options.clearance, seed=options.seed + 1,
                                broadphase=options.broadphase)
    paths: dict[str, list[NDArray[np.float64]]] = {f: [] for f in FAMILIES}
    for t in tqdm(training, desc="training", disable=not options.progress, leave=False):
        prob = problems[t.problem]
        r = MotionPlanner(load_robot(prob.robot), prob.scene, t.object_state,
                          t.constraint, train_opts).plan(t.q_start, t.q_goal)
        if r.solved:
            paths[t.family].append(r.path)
    gaussians = {f: fit_gaussians(p) for f, p in paths.items()}
    runs: list[Run] = []
    for k, t in enumerate(tqdm(tasks, desc="bench motion", disable=not options.progress)):
        problem = problems[t.problem]
        opts = PlannerOptions(**{**base.__dict__, "seed": options.seed + k})
        runs.append(_folifarm(problem, t, opts, [], PLANNERS[0]))
        g = gaussians[t.family]
        biased = PlannerOptions(**{**opts.__dict__, "rho": 0.8 if g else 0.0})
        runs.append(_folifarm(problem, t, biased, g, PLANNERS[1]))
        runs.append(_ompl(problem, t, options))
        if options.broadphase:
            coal_only = PlannerOptions(**{**opts.__dict__, "broadphase": False})
            runs.append(_folifarm(problem, t, coal_only, [], PLANNERS[3]))
    slide = [t for t in tasks if t.family != "placement"]
    probe = slide[0] if slide else tasks[0]
    sliding = {name: _stats([r for r in runs if r.planner == name and r.family != "placement"])
               for name in planners}
    by_family = {f: {name: _stats([r for r in runs if r.planner == name and r.family == f])
                     for name in planners} for f in FAMILIES}
    bare = bare_collision_rate(problems[probe.problem], probe, options.clearance,
                               broadphase=options.broadphase)
    # Two-tier vs Coal-only rate on the same configurations, per scene and object state
    # (the first task of each problem and family).
    probes: dict[str, MotionTask] = {}
    for t in tasks:
        probes.setdefault(f"{t.problem}/{t.family}", t)
    rates = {key: collision_rates(problems[t.problem], t, options.clearance,
                                  options.rate_configurations, options.seed)
             for key, t in probes.items()}
    report: dict[str, Any] = {
        "planners": {name: _stats([r for r in runs if r.planner == name]) for name in planners},
        "by_family": by_family,
        "sliding": sliding,
        "targets": _targets(sliding, by_family, report_planners(runs), bare),
        "broadphase": options.broadphase,
        "collision_checks_per_second": bare,
        "coal_checks_per_second": float(np.median([r["coal_checks_per_second"]
                                                   for r in rates.values()])),
        "two_tier_collision_checks_per_second": float(np.median(
            [r["collision_checks_per_second"] for r in rates.values()])),
        "coal_fraction": float(np.median([r.get("coal_fraction", 1.0)
                                          for r in rates.values()])),
        "two_tier_disagreements": int(sum(r["disagreements"] for r in rates.values())),
        "collision_rates_by_scene": rates,
        "shared_collision_world_checks_per_second": bare_collision_rate(
            problems[probe.problem], probe, options.clearance, shared=True, broadphase=False),
        "task_selection": TASK_SELECTION,
        "cores": os.cpu_count(),
        "tasks": len(tasks),
        "training_solutions": {f: len(p) for f, p in paths.items()},
        "gaussians": {f: len(g) for f, g in gaussians.items()},
        "time_limit": options.time_limit,
        "seed": options.seed,
        "clearance": options.clearance,
        "wall_seconds": time.perf_counter() - t_start,
        "runs": [r.__dict__ for r in runs],
    }
    return report


def format_table(report: dict[str, Any]) -> str:
    """A short text table of the per-planner statistics."""
    cols = ("success_rate", "median_seconds", "p90_seconds", "median_path_length",
            "samples_per_second", "checks_per_second", "coal_fraction", "dense_valid_rate")
    head = ["planner", "success", "median s", "p90 s", "med. length", "samples/s",
            "checks/s", "to Coal", "dense valid"]
    rows = [head]
    for name, s in report["planners"].items():
        cells = [name]
        for c in cols:
            v = s.get(c)
            cells.append("-" if v is None else (f"{v:.0f}" if c.endswith("_per_second")
                                                else f"{v:.3f}"))
        rows.append(cells)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in
                       enumerate(zip(r, widths, strict=True))) for r in rows]
    lines.append(f"bare collision checks/s: {report['collision_checks_per_second']:.0f}  "
                 f"cores: {report['cores']}  tasks: {report['tasks']}  "
                 f"time limit: {report['time_limit']} s")
    for key, r in report.get("collision_rates_by_scene", {}).items():
        lines.append(f"  {key}: two-tier {r['collision_checks_per_second']:.0f}/s "
                     f"(batched {r.get('batched_checks_per_second', 0):.0f}/s), Coal only "
                     f"{r['coal_checks_per_second']:.0f}/s: "
                     f"{r['two_tier_over_coal']:.1f}x; to Coal "
                     f"{r.get('coal_fraction', 1.0):.3f}, disagreements {r['disagreements']} "
                     f"of {r['configurations']}")
    t = report.get("targets")
    if t:
        def f(v: float | None, fmt: str) -> str:
            return "-" if v is None else format(v, fmt)
        fam = t["median_speedup_vs_ompl_by_family"]
        lines.append(
            f"folifarm on sliding tasks: success {f(t['sliding_success_rate'], '.3f')} "
            f"(target >= 0.95), median {f(t['sliding_median_speedup_vs_ompl'], '.2f')}x "
            f"lower than OMPL (target >= 3; free {f(fam['slide'], '.2f')}x, obstacle "
            f"{f(fam['slide-obstacle'], '.2f')}x); samples/s over bare "
            f"{f(t['samples_per_second_over_bare'], '.2f')} (target >= 0.33; all checks "
            f"{f(t['checks_per_second_over_bare'], '.2f')})")
        lines.append(f"folifarm two-tier vs Coal-only checker: median "
                     f"{f(t.get('median_speedup_two_tier_vs_coal_only'), '.2f')}x lower")
    return "\n".join(lines)


def write_report(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2))
