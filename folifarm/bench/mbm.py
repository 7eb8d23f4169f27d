"""``folifarm bench mbm``: MotionBenchMaker's Panda problems, folifarm against OMPL.

Each request (a MoveIt planning scene and a joint goal, :mod:`folifarm.shared.moveit_scene`)
is planned with the free-arm :class:`MotionPlanner` and with OMPL's RRTConnect (Python
bindings) checking segments every 0.005 rad with the same :class:`PlanningWorld` checker,
and, where MPLib loads (:mod:`folifarm.bench.mplib_peer`, its own interpreter), with MPLib's
RRTConnect: ``mplib`` is its raw path (no simplification; OMPL's waypoints, the segments it
checked at OMPL's default resolution), ``mplib-simplified`` that path after MPLib's
``simplify_path`` (seconds: planning + simplification) and ``mplib-topp`` the time-parameterised
output MPLib's ``plan_qpos`` returns (positions every 0.1 s along its spline through the raw
waypoints; seconds: planning + TOPP). The robot is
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
    mplib: bool = True  # run the MPLib peer where it loads
    mplib_python: str | None = None  # its interpreter (default: $FOLIFARM_MPLIB_PYTHON, this)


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


Outcome = list[tuple[str, bool, float, NDArray]]  # (planner name, solved, seconds, path)


def _folifarm(scene: Scene, robot, req, options: MbmOptions) -> Outcome:
    from folifarm.workers.planner import MotionPlanner, PlannerOptions

    planner = MotionPlanner(robot, scene, ObjectState(), None,
                            PlannerOptions(time_limit=options.time_limit,
                                           clearance=options.clearance, seed=options.seed,
                                           broadphase=options.broadphase))
    r = planner.plan(req.q_start, req.q_goal)
    return [("folifarm", r.solved, r.planning_seconds, r.path)]


def _ompl(scene: Scene, robot, req, options: MbmOptions) -> Outcome:
    from folifarm.bench.ompl_peer import OmplPlanner
    from folifarm.workers.world import PlanningWorld

    world = PlanningWorld(robot, scene, ObjectState(), None, clearance=options.clearance,
                          broadphase=options.broadphase)
    peer = OmplPlanner(world)
    peer.si.setStateValidityCheckingResolution(DENSE_RESOLUTION / peer.space.getMaximumExtent())
    r = peer.plan(req.q_start, req.q_goal, options.time_limit)
    return [("ompl-rrtconnect", r.solved, r.seconds, r.path)]


MPLIB_NAMES = ("mplib", "mplib-simplified", "mplib-topp")


class _Mplib:
    """The MPLib peer's three figures from one planning call."""

    def __init__(self, peer) -> None:  # noqa: ANN001 - MplibPeer, imported lazily
        self.peer = peer
        self.fingers: list[dict[str, Any]] = []

    def __call__(self, scene: Scene, robot, req, options: MbmOptions) -> Outcome:
        info = self.peer.set_scene(scene, req.finger_opening)
        if not self.fingers or info["fingers_set"] != self.fingers[-1]["fingers_set"]:
            self.fingers.append({k: info[k] for k in ("fingers_set",
                                                       "fingers_if_fix_joint_limits")})
        r = self.peer.plan(req.q_start, req.q_goal, options.time_limit)
        if not r.solved:
            return [(n, False, r.seconds, np.zeros((0, 7))) for n in MPLIB_NAMES]
        return [("mplib", True, r.seconds, r.path),
                ("mplib-simplified", True, r.seconds + r.simplify_seconds, r.simplified),
                ("mplib-topp", r.topp.shape[0] > 0, r.seconds + r.topp_seconds, r.topp)]


def _start_mplib(options: MbmOptions) -> tuple[_Mplib | None, dict[str, Any]]:
    """The MPLib peer where it loads, and what the report says about it."""
    from folifarm.bench.mplib_peer import RRT_RANGE, TOPP_STEP, MplibPeer, MplibUnavailableError

    if not options.mplib:
        return None, {"available": False, "reason": "not asked (--no-mplib)"}
    try:
        peer = MplibPeer(options.mplib_python)
    except MplibUnavailableError as exc:
        return None, {"available": False, "reason": str(exc)}
    return _Mplib(peer), {
        "available": True, "version": peer.info["version"], "python": peer.python,
        "numpy": peer.info["numpy"], "planner": "OMPL RRTConnect via OMPLPlanner.plan",
        "range": RRT_RANGE, "topp_step": TOPP_STEP,
        "motion_resolution": "OMPL default (MPLib does not set it)", "seeded": False,
        "fix_joint_limits": "not used: plan_qpos's default clip would set the fingers to "
        "the URDF's 0.04 m; the full configuration is set with the request's opening"}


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
    from folifarm.bench.paper import git_commit, machine_description

    commit, machine = git_commit(), machine_description()  # the code as it starts
    seed_ompl(options.seed)
    mplib, mplib_info = _start_mplib(options)
    planners: dict[str, Any] = {"folifarm": _folifarm, "ompl-rrtconnect": _ompl}
    names = ["folifarm", "ompl-rrtconnect"]
    if mplib is not None:
        planners["mplib"] = mplib
        names += MPLIB_NAMES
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
            runs += [MbmRun(n, scenario, k, False, 0.0, 0.0, False, str(exc)) for n in names]
            continue
        for plan in planners.values():
            for name, solved, seconds, path in plan(scene, robot, req, options):
                runs.append(MbmRun(name, scenario, k, solved, seconds,
                                   path_length(path) if solved else 0.0,
                                   dense_valid(scene, req.finger_opening, path) if solved
                                   else False))
    if mplib is not None:
        mplib.peer.close()
        mplib_info["fingers"] = mplib.fingers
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
        "mplib": mplib_info,
        "refused": refused,
        "seed": options.seed,
        "commit": commit,
        "machine": machine,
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
                 f"mplib: {_mplib_line(report['mplib'])}")
    for r in report["refused"]:
        lines.append(f"refused {r['scenario']} #{r['request']}: {r['reason']}")
    return "\n".join(lines)


def markdown_table(report: dict[str, Any]) -> str:
    """The report as a Markdown table: per scenario and in total, every planner's solved,
    dense-valid, median/p90 s and median length, and OMPL's median over folifarm's."""
    def cell(v: Any, fmt: str = ".3f") -> str:
        return "-" if v is None else (format(v, fmt) if isinstance(v, float) else str(v))

    def ratio(per: dict[str, Any]) -> str:
        f, o = per.get("folifarm", {}), per.get("ompl-rrtconnect", {})
        if not f.get("median_seconds") or o.get("median_seconds") is None:
            return "-"
        return f"{o['median_seconds'] / f['median_seconds']:.1f}x"

    lines = ["| scenario | planner | solved | dense-valid | median s | p90 s | median length "
             "(rad) | OMPL median / folifarm median |", "|---|---|---|---|---|---|---|---|"]
    blocks = [*report["by_scenario"].items(), ("**total**", report["planners"])]
    for scenario, per in blocks:
        for k, (name, st) in enumerate(per.items()):
            lines.append(f"| {scenario if k == 0 else ''} | {name} | {st['solved']}/"
                         f"{st['attempted']} | {st['dense_valid']} | "
                         f"{cell(st['median_seconds'])} | {cell(st['p90_seconds'])} | "
                         f"{cell(st['median_path_length'], '.2f')} | "
                         f"{ratio(per) if k == 0 else ''} |")
    return "\n".join(lines)


def _mplib_line(info: dict[str, Any]) -> str:
    if not info.get("available"):
        return f"not run ({info.get('reason')})"
    fingers = info.get("fingers", [])
    return (f"{info['version']} in {info['python']} (numpy {info['numpy']}), range "
            f"{info['range']} rad, fingers set {[f['fingers_set'] for f in fingers]} "
            "(plan_qpos's fix_joint_limits would give "
            f"{[f['fingers_if_fix_joint_limits'] for f in fingers]})")


def write_report(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2))
