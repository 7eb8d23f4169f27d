"""Problem files: the YAML/JSON a user writes, validated into a :class:`ProblemSpec`.

Every check names the offending field (``foliations[1].kind``) through
:class:`~folifarm.shared.errors.ProblemError`. The layout is documented in
``docs/problem-format.md``; the shipped files in ``shared/problems/`` are examples.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from folifarm.coordinator.construction.grasps import (
    BOX_SIDE_YAWS_DEG,
    box_sides,
    finger_gap,
    mesh_grasp_refusal,
    pair_fits,
)
from folifarm.shared.collision import PLANNING_CLEARANCE
from folifarm.shared.errors import ProblemError
from folifarm.shared.problem import FoliationKind
from folifarm.shared.robot import Robot, load_robot
from folifarm.shared.robot_description import RobotDescription, description_from_dict
from folifarm.shared.scene import BoxGeometry, CylinderGeometry, Scene, scene_from_dict


@dataclass(frozen=True)
class PlacementSpec:
    """Placements on ``support``: explicit ``poses`` (x, y, yaw) and/or a ``grid``
    (x range, y range, spacing; cells where the standing object collides are dropped)."""

    support: str
    poses: tuple[tuple[float, float, float], ...] = ()
    grid: tuple[float, float, float, float, float] | None = None  # x0, x1, y0, y1, spacing
    lift: float = 0.005


@dataclass(frozen=True)
class GraspGenSpec:
    """Side grasps: around a cylinder ``count`` = yaws × heights × pitches; on a box the
    face-normal yaws in ``yaw_range_deg`` whose face pair fits the gripper × heights ×
    pitches, at most ``count``; on a mesh antipodal contact pairs sampled at the heights,
    each from its approach yaws in ``yaw_range_deg`` × pitches, at most ``count`` (see
    grasps.py). Heights in m above the base, angles in deg."""

    count: int = 100
    heights: tuple[float, ...] = (0.04, 0.06)
    pitches_deg: tuple[float, ...] = (0.0, 30.0)
    yaw_range_deg: tuple[float, float] = (0.0, 360.0)


@dataclass(frozen=True)
class ConstraintSpec:
    tilt_tolerance: float = 0.1
    slide_on: str | None = None
    height_tolerance: float = 0.005
    yaw_tolerance: float | None = None  # rad; None: the object's heading is free


@dataclass(frozen=True)
class FoliationSpec:
    name: str
    kind: FoliationKind
    placements: PlacementSpec | None = None
    grasps: GraspGenSpec | None = None
    constraint: ConstraintSpec | None = None
    min_placements: int = 0  # grasp kept if it meets this many placement manifolds (0: all)


@dataclass(frozen=True)
class EndpointSpec:
    foliation: str
    index: int
    q: tuple[float, ...]
    xy: tuple[float, float] | None = None  # pick the placement nearest to (x, y) instead


@dataclass(frozen=True)
class ConstructionSpec:
    """IK and approach-motion parameters (SPEC §2 "Intersections")."""

    ik_tries: int = 10
    max_solutions: int = 2
    pregrasp_distance: float = 0.09
    approach_step: float = 0.01
    clearance: float = PLANNING_CLEARANCE  # m: the motion planner's margin (see collision.py)
    dedup_tolerance: float = 0.01


@dataclass(frozen=True)
class ProblemSpec:
    name: str
    description: str
    robot: RobotDescription
    scene: Scene
    foliations: tuple[FoliationSpec, ...]
    intersect: tuple[tuple[str, str], ...]
    start: EndpointSpec
    goal: EndpointSpec
    construction: ConstructionSpec
    raw: dict[str, Any]

    @property
    def finger_opening(self) -> float:
        """Half the gripper's locked pad distance (m; the Panda's per-finger opening)."""
        return 0.5 * float(self.robot.gripper.opening_m)

    def foliation(self, name: str) -> FoliationSpec:
        for f in self.foliations:
            if f.name == name:
                return f
        raise KeyError(name)

    def cache_key(self, seed: int, version: str) -> str:
        blob = json.dumps({"spec": {k: v for k, v in self.raw.items() if k != "robot"},
                           "seed": seed, "version": version, "robot": self.robot.digest},
                          sort_keys=True, default=str)
        blob += self.scene.object.content_digest  # a mesh's content, not its file's path
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# -- small validators ---------------------------------------------------------------------
def _num(v: Any, f: str, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ProblemError(f, f"expected a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ProblemError(f, "is NaN or inf")
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        raise ProblemError(f, f"{x} is outside [{lo}, {hi}]")
    return x


def _int(v: Any, f: str, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ProblemError(f, f"expected an integer ≥ {lo}, got {v!r}")
    return int(v)


def _nums(v: Any, f: str, n: int | None = None) -> tuple[float, ...]:
    if not isinstance(v, list | tuple) or (n is not None and len(v) != n) or len(v) == 0:
        want = f"{n} numbers" if n else "a non-empty list of numbers"
        raise ProblemError(f, f"expected {want}, got {v!r}")
    return tuple(_num(x, f"{f}[{i}]") for i, x in enumerate(v))


def _map(v: Any, f: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise ProblemError(f, "expected a mapping")
    return v


def _unknown(d: dict[str, Any], allowed: set[str], f: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        allowed_s = ", ".join(sorted(allowed))
        raise ProblemError(f"{f}.{extra[0]}", f"unknown key (allowed: {allowed_s})")


def _placements(d: dict[str, Any], f: str, scene: Scene) -> PlacementSpec:
    support = d.get("support")
    if not isinstance(support, str):
        raise ProblemError(f"{f}.support", "expected the name of a support")
    scene.support(support, f"{f}.support")
    poses = []
    for i, p in enumerate(d.get("poses", []) or []):
        pf = f"{f}.poses[{i}]"
        p = _map(p, pf)
        _unknown(p, {"xy", "yaw"}, pf)
        xy = _nums(p.get("xy"), f"{pf}.xy", 2)
        poses.append((xy[0], xy[1], _num(p.get("yaw", 0.0), f"{pf}.yaw")))
    grid = None
    if "grid" in d:
        g = _map(d["grid"], f"{f}.grid")
        _unknown(g, {"x", "y", "spacing"}, f"{f}.grid")
        x = _nums(g.get("x"), f"{f}.grid.x", 2)
        y = _nums(g.get("y"), f"{f}.grid.y", 2)
        sp = _num(g.get("spacing"), f"{f}.grid.spacing", lo=1e-3)
        grid = (x[0], x[1], y[0], y[1], sp)
    if not poses and grid is None:
        raise ProblemError(f, "needs 'poses' or 'grid'")
    lift = _num(d.get("lift", 0.005), f"{f}.lift", lo=0.0, hi=0.05)
    return PlacementSpec(support, tuple(poses), grid, lift)


def _foliation(d: Any, i: int, scene: Scene) -> FoliationSpec:
    f = f"foliations[{i}]"
    d = _map(d, f)
    name = d.get("name")
    if not isinstance(name, str) or not name:
        raise ProblemError(f"{f}.name", "expected a non-empty string")
    kind_raw = d.get("kind")
    try:
        kind = FoliationKind(kind_raw)
    except ValueError:
        raise ProblemError(f"{f}.kind", f"unknown kind {kind_raw!r} (known: placement, grasp)"
                           ) from None
    if kind is FoliationKind.PLACEMENT:
        _unknown(d, {"name", "kind", "support", "poses", "grid", "lift"}, f)
        return FoliationSpec(name, kind, placements=_placements(d, f, scene))
    _unknown(d, {"name", "kind", "grasps", "constraint", "min_placements"}, f)
    g = _map(d.get("grasps", {}), f"{f}.grasps")
    _unknown(g, {"count", "heights", "pitches_deg", "yaw_range_deg"}, f"{f}.grasps")
    heights = _nums(g.get("heights", [0.04, 0.06]), f"{f}.grasps.heights")
    for k, h in enumerate(heights):
        if not 0.0 < h < scene.object.height:
            raise ProblemError(f"{f}.grasps.heights[{k}]",
                               f"{h} is not within the object's height {scene.object.height}")
    grasps = GraspGenSpec(count=_int(g.get("count", 100), f"{f}.grasps.count", lo=1),
                          heights=heights,
                          pitches_deg=_nums(g.get("pitches_deg", [0.0, 30.0]),
                                            f"{f}.grasps.pitches_deg"),
                          yaw_range_deg=_nums(g.get("yaw_range_deg", [0.0, 360.0]),
                                              f"{f}.grasps.yaw_range_deg", 2))  # type: ignore[arg-type]
    c = _map(d.get("constraint", {}), f"{f}.constraint")
    _unknown(c, {"tilt_tolerance", "slide_on", "height_tolerance", "yaw_tolerance"},
             f"{f}.constraint")
    slide = c.get("slide_on")
    if slide is not None:
        if not isinstance(slide, str):
            raise ProblemError(f"{f}.constraint.slide_on", "expected the name of a support")
        scene.support(slide, f"{f}.constraint.slide_on")
    cons = ConstraintSpec(
        tilt_tolerance=_num(c.get("tilt_tolerance", 0.1), f"{f}.constraint.tilt_tolerance",
                            lo=1e-4, hi=math.pi),
        slide_on=slide,
        height_tolerance=_num(c.get("height_tolerance", 0.005),
                              f"{f}.constraint.height_tolerance", lo=1e-4, hi=0.2),
        yaw_tolerance=None if c.get("yaw_tolerance") is None else
        _num(c["yaw_tolerance"], f"{f}.constraint.yaw_tolerance", lo=1e-3, hi=1.5))
    return FoliationSpec(name, kind, grasps=grasps, constraint=cons,
                         min_placements=_int(d.get("min_placements", 0), f"{f}.min_placements"))


def _endpoint(d: Any, f: str, foliations: dict[str, FoliationSpec], robot: Robot
              ) -> EndpointSpec:
    d = _map(d, f)
    _unknown(d, {"foliation", "index", "xy", "q"}, f)
    name = d.get("foliation")
    if name not in foliations:
        raise ProblemError(f"{f}.foliation", f"foliation {name!r} does not exist")
    if foliations[name].kind is not FoliationKind.PLACEMENT:
        raise ProblemError(f"{f}.foliation", "start and goal must lie in placement foliations")
    index = _int(d.get("index", 0), f"{f}.index")
    xy = _nums(d["xy"], f"{f}.xy", 2) if "xy" in d else None
    q_raw = d.get("q", "home")
    q = robot.home if q_raw == "home" else np.asarray(_nums(q_raw, f"{f}.q", robot.dof))
    bad = (q < robot.lower - 1e-9) | (q > robot.upper + 1e-9)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ProblemError(f"{f}.q[{j}]", f"{q[j]} is outside the joint limits of "
                           f"{robot.joint_names[j]} [{robot.lower[j]}, {robot.upper[j]}]")
    return EndpointSpec(str(name), index, tuple(float(x) for x in q), xy)  # type: ignore[arg-type]


def spec_from_dict(raw: Any, base_dir: Path | None = None) -> ProblemSpec:
    """Validate plain data into a :class:`ProblemSpec` (raises :class:`ProblemError`)."""
    raw = _map(raw, "problem")
    _unknown(raw, {"name", "description", "robot", "scene", "foliations", "intersect", "start",
                   "goal", "construction"}, "problem")
    name = raw.get("name")
    if not isinstance(name, str) or not name:
        raise ProblemError("name", "expected a non-empty string")
    robot = description_from_dict(raw.get("robot", "panda"), base_dir)
    model = load_robot(robot)
    if "scene" not in raw:
        raise ProblemError("scene", "missing")
    scene = scene_from_dict(raw["scene"], "scene", base_dir)
    fol_raw = raw.get("foliations")
    if not isinstance(fol_raw, list) or not fol_raw:
        raise ProblemError("foliations", "expected a non-empty list")
    foliations = [_foliation(d, i, scene) for i, d in enumerate(fol_raw)]
    by_name: dict[str, FoliationSpec] = {}
    for i, fs in enumerate(foliations):
        if fs.name in by_name:
            raise ProblemError(f"foliations[{i}].name", f"duplicate foliation {fs.name!r}")
        by_name[fs.name] = fs
    pairs = []
    inter = raw.get("intersect")
    if not isinstance(inter, list) or not inter:
        raise ProblemError("intersect", "expected a non-empty list of foliation-name pairs")
    for i, p in enumerate(inter):
        f = f"intersect[{i}]"
        if not isinstance(p, list | tuple) or len(p) != 2:
            raise ProblemError(f, "expected a pair of foliation names")
        for k, n in enumerate(p):
            if n not in by_name:
                raise ProblemError(f"{f}[{k}]", f"foliation {n!r} does not exist")
        kinds = {by_name[p[0]].kind, by_name[p[1]].kind}
        if kinds != {FoliationKind.PLACEMENT, FoliationKind.GRASP}:
            raise ProblemError(f, "an intersection pairs one placement and one grasp foliation")
        placement, grasp = (p[0], p[1]) if by_name[p[0]].kind is FoliationKind.PLACEMENT \
            else (p[1], p[0])
        pairs.append((placement, grasp))
    for key in ("start", "goal"):
        if key not in raw:
            raise ProblemError(key, "missing")
    start = _endpoint(raw["start"], "start", by_name, model)
    goal = _endpoint(raw["goal"], "goal", by_name, model)
    c = _map(raw.get("construction", {}), "construction")
    _unknown(c, set(ConstructionSpec.__dataclass_fields__), "construction")
    cons = ConstructionSpec(
        ik_tries=_int(c.get("ik_tries", 10), "construction.ik_tries", lo=1),
        max_solutions=_int(c.get("max_solutions", 2), "construction.max_solutions", lo=1),
        pregrasp_distance=_num(c.get("pregrasp_distance", 0.09), "construction.pregrasp_distance",
                               lo=0.0, hi=0.3),
        approach_step=_num(c.get("approach_step", 0.01), "construction.approach_step",
                           lo=1e-3, hi=0.1),
        clearance=_num(c.get("clearance", PLANNING_CLEARANCE), "construction.clearance",
                       lo=0.0, hi=0.05),
        dedup_tolerance=_num(c.get("dedup_tolerance", 0.01), "construction.dedup_tolerance",
                             lo=0.0))
    finger_opening = 0.5 * robot.gripper.opening_m
    _check_cylinder_grasps(scene, robot)
    _check_box_grasps(scene, foliations, finger_opening, cons.clearance)
    description = raw.get("description", "")
    return ProblemSpec(name, str(description), robot, scene, tuple(foliations), tuple(pairs),
                       start, goal, cons, raw)


def _check_cylinder_grasps(scene: Scene, robot: RobotDescription) -> None:
    """A cylinder wider than the gripper's locked opening cannot be grasped at all."""
    g = scene.object.geometry
    if isinstance(g, CylinderGeometry) and 2.0 * g.radius > robot.gripper.opening_m + 1e-12:
        raise ProblemError("scene.object.radius", (
            f"no grasp fits: the cylinder is {2.0 * g.radius:g} m across, wider than the "
            f"gripper of {robot.name!r} opens ({robot.gripper.opening_m:g} m between the pads)"))


def _check_box_grasps(scene: Scene, foliations: list[FoliationSpec], finger_opening: float,
                      clearance: float) -> None:
    """A box object must have a face pair that fits the gripper (``scene.object.box``) and
    each grasp foliation a fitting side in its ``yaw_range_deg``: there would be no grasp.
    A mesh object must have an antipodal grasp that fits for each grasp foliation
    (:func:`~.grasps.mesh_grasp_refusal`)."""
    refusal = mesh_grasp_refusal(scene.object, [
        (f"foliations[{i}].grasps", fs.grasps) for i, fs in enumerate(foliations)
        if fs.grasps is not None], finger_opening, clearance)
    if refusal is not None:
        raise ProblemError(*refusal)
    g = scene.object.geometry
    if not isinstance(g, BoxGeometry):
        return
    if not any(pair_fits(w, finger_opening, clearance) for w in g.size[:2]):
        raise ProblemError("scene.object.box", (
            f"no grasp fits: the box's horizontal extents {g.size[0]:g} x {g.size[1]:g} m "
            f"are both wider than the gripper's {finger_gap(finger_opening):g} m opening "
            f"less {clearance:g} m clearance on each side"))
    for i, fs in enumerate(foliations):
        if fs.grasps is not None and not box_sides(g.size, fs.grasps.yaw_range_deg,
                                                   finger_opening, clearance):
            raise ProblemError(f"foliations[{i}].grasps.yaw_range_deg", (
                f"no grasp fits: no side of the box in {list(fs.grasps.yaw_range_deg)} deg "
                "closes the fingers on a face pair narrower than the gripper's opening "
                f"(sides at {', '.join(f'{y:g}' for y in BOX_SIDE_YAWS_DEG)} deg)"))


def _yaml_error(path: Path, exc: yaml.YAMLError) -> tuple[str, str]:
    """``(field, message)`` of a YAML syntax error: ``path:line:column`` (1-based, where
    the parser noticed the problem) and the parser's reason with its context."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    what = ": ".join(str(x) for x in (getattr(exc, "context", None),
                                       getattr(exc, "problem", None)) if x)
    what = what or str(exc).splitlines()[0]
    start = getattr(exc, "context_mark", None)
    if start is not None and mark is not None and start is not mark:
        what += f" (the construct began at line {start.line + 1}, column {start.column + 1})"
    if mark is None:
        return str(path), f"not valid YAML: {what}"
    line, col = mark.line + 1, mark.column + 1
    return f"{path}:{line}:{col}", f"not valid YAML at line {line}, column {col}: {what}"


def load_spec(path: Path) -> ProblemSpec:
    """Read a problem file (``.yaml``/``.yml``/``.json``)."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ProblemError(str(path), f"cannot read problem file: {exc.strerror}") from exc
    try:
        raw = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except json.JSONDecodeError as exc:
        raise ProblemError(f"{path}:{exc.lineno}:{exc.colno}",
                           f"not valid JSON at line {exc.lineno}, column {exc.colno}: "
                           f"{exc.msg}") from exc
    except yaml.YAMLError as exc:
        raise ProblemError(*_yaml_error(path, exc)) from exc
    return spec_from_dict(raw, base_dir=path.parent)
