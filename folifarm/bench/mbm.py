"""``folifarm bench mbm``: MotionBenchMaker's Panda problems, folifarm against OMPL.

Each request (a MoveIt planning scene and a joint goal, :mod:`folifarm.shared.moveit_scene`)
is planned with the free-arm :class:`MotionPlanner` and with OMPL's RRTConnect (Python
bindings) checking segments every 0.005 rad with the same :class:`PlanningWorld` checker,
(MPLib's planner, the issue's optional third peer, is not wired in yet: the report says
whether ``mplib`` is installed). The robot is
the Panda with the request's finger opening (MotionBenchMaker: 0.065 m per finger, wider
than the URDF's 0.04 m limit; honoured and reported). A request outside the model's joint
limits is refused with its reason and counts as attempted, not solved, for every planner.

Every returned path is re-checked independently: linear interpolation every 0.005 rad in a
fresh Coal-only collision world without clearance, joint limits included. Statistics per
planner (total and per scenario): ``attempted``, ``solved``, ``dense_valid``,
``median_seconds``/``p90_seconds`` over attempted requests (unsolved ones count with their
time, about the limit; refused ones with 0), ``median_path_length`` (rad) over solved ones.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.errors import ConfigurationError, FolifarmError
from folifarm.shared.motion_result import path_length
from folifarm.shared.moveit_scene import check_request, load_mbm_request, load_moveit_scene
from folifarm.shared.robot import load_panda
from folifarm.shared.scene import Scene
from folifarm.shared.tags import SampleTag

SCENARIOS = ("bookshelf_small", "bookshelf_tall", "bookshelf_thin", "box", "cage",
             "table_pick", "table_under_pick")
DENSE_RESOLUTION = 0.005


@dataclass(frozen=True)
class MbmOptions:
    """``root``: folder holding ``<scenario>_panda/`` (or ``problems/<scenario>_panda/``);
    ``requests``: 1-based request numbers; ``time_limit`` (s) per planning call;
    ``clearance`` (m) of the planners' checker; ``seed`` of the planners; ``broadphase``:
    the two-tier checker (spheres, then Coal) for both planners, else Coal alone."""

    root: Path
    scenarios: tuple[str, ...] = SCENARIOS
    requests: tuple[int, ...] = tuple(range(1, 21))
    time_limit: float = 10.0
    clearance: float = 0.0
    seed: int = 0
    progress: bool = True
    broadphase: bool = True


@dataclass(frozen=True)
class MbmRun:
    planner: str
    scenario: str
    request: int
    solved: bool
    seconds: float
    path_length: float
    dense_valid: bool
    refused: str = ""  # why the request was refused (counts as attempted, not solved)


def parse_range(text: str) -> tuple[int, ...]:
    """``"1-50"``, ``"3"`` or ``"1,4,7-9"`` as request numbers (1-based)."""
    out: list[int] = []
    for part in text.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not m:
            raise ValueError(f"bad request range {text!r} (e.g. 1-50 or 1,3,5-9)")
        a, b = int(m.group(1)), int(m.group(2) or m.group(1))
        if a < 1 or b < a:
            raise ValueError(f"bad request range {text!r} (numbers from 1, low-high)")
        out += range(a, b + 1)
    return tuple(dict.fromkeys(out))


def scenario_dir(root: Path, scenario: str) -> Path:
    for d in (root / f"{scenario}_panda", root / "problems" / f"{scenario}_panda",
              root / scenario):
        if d.is_dir():
            return d
    raise FolifarmError(f"scenario {scenario!r}: no folder {scenario}_panda under {root} "
                        "(unpack MotionBenchMaker's problems there)")


def dense_valid(scene: Scene, finger_opening: float, path: NDArray[np.float64]) -> bool:
    """Independent re-check: joint limits and a fresh Coal world (no clearance, no
    broadphase) every 0.005 rad along the straight segments."""
    robot = load_panda(finger_opening)
    world = CollisionWorld(robot, scene, ObjectState(), clearance=0.0)
    if len(path) == 0 or not np.all(np.isfinite(path)):
        return False
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / DENSE_RESOLUTION)), 1)
        for t in np.linspace(0.0, 1.0, n + 1):
            if world.classify(a + t * (b - a)) is not SampleTag.VALID:
                return False
    return True


def _folifarm(scene: Scene, robot, req, options: MbmOptions) -> tuple[bool, float, NDArray]:
    from folifarm.workers.planner import MotionPlanner, PlannerOptions

    planner = MotionPlanner(robot, scene, ObjectState(), None,
                            PlannerOptions(time_limit=options.time_limit,
                                           clearance=options.clearance, seed=options.seed,
                                           broadphase=options.broadphase))
    r = planner.plan(req.q_start, req.q_goal)
    return r.solved, r.planning_seconds, r.path


def _ompl(scene: Scene, robot, req, options: MbmOptions) -> tuple[bool, float, NDArray]:
    from folifarm.bench.ompl_peer import OmplPlanner
    from folifarm.workers.world import PlanningWorld

    world = PlanningWorld(robot, scene, ObjectState(), None, clearance=options.clearance,
                          broadphase=options.broadphase)
    peer = OmplPlanner(world)
    peer.si.setStateValidityCheckingResolution(DENSE_RESOLUTION / peer.space.getMaximumExtent())
    r = peer.plan(req.q_start, req.q_goal, options.time_limit)
    return r.solved, r.seconds, r.path


def mplib_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("mplib") is not None


def _stats(runs: list[MbmRun]) -> dict[str, Any]:
    secs = np.array([r.seconds for r in runs]) if runs else np.zeros(0)
    solved = [r for r in runs if r.solved]
    return {
        "attempted": len(runs),
        "solved": len(solved),
        "dense_valid": sum(r.dense_valid for r in solved),
        "median_seconds": float(np.median(secs)) if runs else None,
        "p90_seconds": float(np.percentile(secs, 90)) if runs else None,
        "median_path_length": float(np.median([r.path_length for r in solved]))
        if solved else None,
    }


def run_mbm_bench(options: MbmOptions) -> dict[str, Any]:
    """Plan every selected request with every planner; the JSON-ready report."""
    from folifarm.bench.ompl_peer import seed_ompl

    seed_ompl(options.seed)
    planners = {"folifarm": _folifarm, "ompl-rrtconnect": _ompl}
    jobs = [(s, k) for s in options.scenarios for k in options.requests]
    dirs = {s: scenario_dir(options.root, s) for s in options.scenarios}
    runs: list[MbmRun] = []
    refused: list[dict[str, Any]] = []
    openings: set[float] = set()
    t_start = time.perf_counter()
    for scenario, k in tqdm(jobs, desc="bench mbm", disable=not options.progress):
        d = dirs[scenario]
        scene = load_moveit_scene(d / f"scene{k:04d}.yaml")
        req = load_mbm_request(d / f"request{k:04d}.yaml")
        robot = load_panda(req.finger_opening)
        openings.add(req.finger_opening)
        try:
            check_request(robot, req)
        except ConfigurationError as exc:
            refused.append({"scenario": scenario, "request": k, "reason": str(exc)})
            runs += [MbmRun(n, scenario, k, False, 0.0, 0.0, False, str(exc)) for n in planners]
            continue
        for name, plan in planners.items():
            solved, seconds, path = plan(scene, robot, req, options)
            runs.append(MbmRun(name, scenario, k, solved, seconds,
                               path_length(path) if solved else 0.0,
                               dense_valid(scene, req.finger_opening, path) if solved else False))
    names = list(planners)
    return {
        "planners": {n: _stats([r for r in runs if r.planner == n]) for n in names},
        "by_scenario": {s: {n: _stats([r for r in runs if r.planner == n and r.scenario == s])
                            for n in names} for s in options.scenarios},
        "time_limit": options.time_limit,
        "requests": list(options.requests),
        "scenarios": list(options.scenarios),
        "finger_openings": sorted(openings),
        "clearance": options.clearance,
        "broadphase": options.broadphase,
        "dense_resolution": DENSE_RESOLUTION,
        "mplib": "installed, not run (peer not wired in)" if mplib_available()
        else "not installed",
        "refused": refused,
        "seed": options.seed,
        "wall_seconds": time.perf_counter() - t_start,
        "runs": [r.__dict__ for r in runs],
    }


def format_table(report: dict[str, Any]) -> str:
    def cell(v: Any) -> str:
        return "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))

    keys = ("attempted", "solved", "dense_valid", "median_seconds", "p90_seconds",
            "median_path_length")
    rows = [["scenario", "planner", "attempted", "solved", "dense valid", "median s", "p90 s",
             "med. length"]]
    for s, per in report["by_scenario"].items():
        for n, st in per.items():
            rows.append([s, n] + [cell(st[k]) for k in keys])
    for n, st in report["planners"].items():
        rows.append(["TOTAL", n] + [cell(st[k]) for k in keys])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in
                       enumerate(zip(r, widths, strict=True))) for r in rows]
    lines.append(f"finger opening(s): {report['finger_openings']} m per finger; time limit "
                 f"{report['time_limit']} s; dense re-check every {report['dense_resolution']}"
                 f" rad; checker: {'two-tier' if report['broadphase'] else 'Coal only'}; "
                 f"mplib: {report['mplib']}")
    for r in report["refused"]:
        lines.append(f"refused {r['scenario']} #{r['request']}: {r['reason']}")
    return "\n".join(lines)


def write_report(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2))
