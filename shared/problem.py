"""The foliated problem model (SPEC §1; paper Sec. III-B).

A :class:`Problem` holds the scene, its foliations (each a family of manifolds indexed by a
co-parameter), the intersections between manifolds of different foliations, and the start
and goal (manifold + configuration).

Co-parameters are 4x4 poses: ``X_WorldObject`` for a placement foliation (the object
stands there; the arm moves freely), ``X_ObjectHand`` for a grasp foliation (the hand frame,
i.e. the robot's tool frame, expressed in the object frame; the object moves with the hand).
An :class:`Intersection` is a short approach motion: ``motion[0]`` (pre-grasp) lies in the
placement manifold ``placement`` and ``motion[-1]`` (grasp) in the grasp manifold ``grasp``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared import codec, robot_wire
from folifarm.shared.collision import ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.errors import MessageError, clip
from folifarm.shared.robot_description import RobotDescription, RobotError
from folifarm.shared.robot_presets import PANDA_FINGER_OPENING_M, PANDA_MAX_FINGER_OPENING_M
from folifarm.shared.scene import Scene, scene_from_dict
from folifarm.shared.transforms import inverse


class FoliationKind(StrEnum):
    PLACEMENT = "placement"
    GRASP = "grasp"


@dataclass(frozen=True)
class GraspConstraintSpec:
    """Constraint shared by the manifolds of a grasp foliation.

    ``tilt_tolerance`` (rad): roll/pitch bound of the object. ``yaw_tolerance`` (rad,
    ``None``: free): bound of the object's heading about world z, from world x (see
    :class:`~folifarm.shared.constraint.ManifoldConstraint`). ``slide_support``: name of the
    support the object slides on (``None``: orientation-only). ``slide_height`` (world z of
    the object base, m) and ``height_tolerance`` (m) bound the object's height.
    """

    tilt_tolerance: float = 0.1
    slide_support: str | None = None
    slide_height: float | None = None
    height_tolerance: float = 0.005
    slide_obstacle: str | None = None
    yaw_tolerance: float | None = None


def support_region(scene: Scene, support: str) -> tuple[float, float, float, float]:
    """The top face of ``support`` inset by the object's footprint radius (a cylinder's
    radius, a box's half-diagonal; world x_lo, x_hi, y_lo, y_hi, m): where the object's
    base centre may be while it slides on that support, whatever its yaw."""
    s = scene.support(support)
    r = scene.object.footprint_radius
    return (s.x_range[0] + r, s.x_range[1] - r, s.y_range[0] + r, s.y_range[1] - r)


@dataclass(frozen=True)
class Foliation:
    name: str
    kind: FoliationKind
    coparams: NDArray[np.float64] = field(repr=False)  # [n, 4, 4]
    similarity: NDArray[np.float64] = field(repr=False)  # [n, n]
    constraint: GraspConstraintSpec | None = None
    support: str | None = None  # placement foliations: the support the object stands on
    support_obstacle: str | None = None
    n_generated: int = 0

    @property
    def n_manifolds(self) -> int:
        return int(len(self.coparams))


@dataclass(frozen=True, order=True)
class ManifoldRef:
    """Manifold ``M(foliation, coparam)``: indices into ``Problem.foliations`` and the
    foliation's ``coparams``."""

    foliation: int
    coparam: int


@dataclass(frozen=True)
class Intersection:
    placement: ManifoldRef
    grasp: ManifoldRef
    motion: NDArray[np.float64] = field(repr=False)  # [k, dof]: pre-grasp ... grasp

    @property
    def q_placement(self) -> NDArray[np.float64]:
        return self.motion[0]

    @property
    def q_grasp(self) -> NDArray[np.float64]:
        return self.motion[-1]

    def end_in(self, ref: ManifoldRef) -> NDArray[np.float64]:
        """The intersection's configuration lying in manifold ``ref``."""
        if ref == self.placement:
            return self.q_placement
        if ref == self.grasp:
            return self.q_grasp
        raise KeyError(ref)


@dataclass(frozen=True)
class Endpoint:
    manifold: ManifoldRef
    q: NDArray[np.float64] = field(repr=False)


@dataclass(frozen=True)
class Problem:
    name: str
    robot: RobotDescription
    scene: Scene
    foliations: tuple[Foliation, ...]
    intersections: tuple[Intersection, ...]
    start: Endpoint
    goal: Endpoint
    seed: int = 0
    build_seconds: float = 0.0
    cache_key: str = ""

    @property
    def finger_opening(self) -> float:
        """Half the gripper's locked pad distance (m): the Panda's per-finger opening."""
        return 0.5 * float(self.robot.gripper.opening_m)

    # -- lookups --------------------------------------------------------------------------
    def foliation_index(self, name: str) -> int:
        for i, f in enumerate(self.foliations):
            if f.name == name:
                return i
        raise KeyError(name)

    def coparam(self, ref: ManifoldRef) -> NDArray[np.float64]:
        return self.foliations[ref.foliation].coparams[ref.coparam]

    def kind(self, ref: ManifoldRef) -> FoliationKind:
        return self.foliations[ref.foliation].kind

    def manifold_name(self, ref: ManifoldRef) -> str:
        return f"{self.foliations[ref.foliation].name}[{ref.coparam}]"

    def object_state(self, ref: ManifoldRef) -> ObjectState:
        """Where the object is in manifold ``ref`` (for :class:`CollisionWorld`)."""
        fol = self.foliations[ref.foliation]
        X = self.coparam(ref)
        if fol.kind is FoliationKind.PLACEMENT:
            return ObjectState.standing(X)
        c = fol.constraint
        ignore = (c.slide_obstacle,) if c is not None and c.slide_obstacle else ()
        return ObjectState.held(inverse(X), ignore_obstacles=ignore)

    def constraint(self, ref: ManifoldRef) -> ManifoldConstraint | None:
        """The manifold's constraint, ``None`` for placement manifolds (free arm)."""
        fol = self.foliations[ref.foliation]
        if fol.kind is FoliationKind.PLACEMENT or fol.constraint is None:
            return None
        c = fol.constraint
        return ManifoldConstraint.for_grasp(self.coparam(ref), c.tilt_tolerance,
                                            c.slide_height, c.height_tolerance, c.yaw_tolerance,
                                            self.slide_region(c))

    def slide_region(self, c: GraspConstraintSpec) -> tuple[float, float, float, float] | None:
        """Where a sliding object's base centre may go (world x_lo, x_hi, y_lo, y_hi, m):
        its support's top face inset by the object's radius, as grid cells are; ``None``
        for an orientation-only grasp foliation."""
        if c.slide_support is None or c.slide_height is None:
            return None
        return support_region(self.scene, c.slide_support)

    def intersections_by_pair(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for it in self.intersections:
            key = (f"{self.foliations[it.placement.foliation].name}|"
                   f"{self.foliations[it.grasp.foliation].name}")
            out[key] = out.get(key, 0) + 1
        return out

    # -- serialisation --------------------------------------------------------------------
    def to_wire(self) -> dict[str, Any]:
        fols = []
        for f in self.foliations:
            c = f.constraint
            fols.append({
                "name": f.name, "kind": f.kind.value, "coparams": f.coparams,
                "similarity": f.similarity, "support": f.support,
                "support_obstacle": f.support_obstacle, "n_generated": f.n_generated,
                "constraint": None if c is None else {
                    "tilt_tolerance": c.tilt_tolerance, "slide_support": c.slide_support,
                    "slide_height": c.slide_height, "height_tolerance": c.height_tolerance,
                    "slide_obstacle": c.slide_obstacle, "yaw_tolerance": c.yaw_tolerance},
            })
        its = np.array([[i.placement.foliation, i.placement.coparam, i.grasp.foliation,
                         i.grasp.coparam] for i in self.intersections], dtype=np.int64)
        return {
            "name": self.name, "robot": robot_wire.description_to_wire(self.robot),
            "scene": self.scene.to_dict(),
            "foliations": fols,
            "intersection_refs": its.reshape(-1, 4),
            "intersection_motions": [i.motion for i in self.intersections],
            "start": [self.start.manifold.foliation, self.start.manifold.coparam, self.start.q],
            "goal": [self.goal.manifold.foliation, self.goal.manifold.coparam, self.goal.q],
            "seed": self.seed, "build_seconds": self.build_seconds, "cache_key": self.cache_key,
        }

    @staticmethod
    def from_wire(body: Any, *, allow_files: bool = True) -> Problem:
        """The problem a ``problem`` message body describes (docs/protocol.md), checked for
        consistency (:class:`MessageError` naming the field). ``allow_files=False`` (a
        coordinator decoding a client's problem) refuses mesh obstacles, whose ``file``
        would be a path read on the receiving machine."""
        if not allow_files:
            _refuse_files(body)
        try:
            fols = []
            for f in body["foliations"]:
                c = f["constraint"]
                fols.append(Foliation(
                    name=f["name"], kind=FoliationKind(f["kind"]),
                    coparams=np.asarray(f["coparams"], float).reshape(-1, 4, 4),
                    similarity=np.asarray(f["similarity"], float),
                    constraint=None if c is None else GraspConstraintSpec(**c),
                    support=f["support"], support_obstacle=f["support_obstacle"],
                    n_generated=int(f["n_generated"])))
            refs = np.asarray(body["intersection_refs"], dtype=np.int64).reshape(-1, 4)
            its = tuple(Intersection(ManifoldRef(int(a), int(b)), ManifoldRef(int(c), int(d)),
                                     np.asarray(m, float))
                        for (a, b, c, d), m in zip(refs, body["intersection_motions"],
                                                   strict=True))
            s, g = body["start"], body["goal"]
            problem = Problem(
                name=_text(body["name"], "name"), robot=_robot(body),
                scene=scene_from_dict(body["scene"]),
                foliations=tuple(fols), intersections=its,
                start=Endpoint(ManifoldRef(int(s[0]), int(s[1])), np.asarray(s[2], float)),
                goal=Endpoint(ManifoldRef(int(g[0]), int(g[1])), np.asarray(g[2], float)),
                seed=int(body["seed"]), build_seconds=float(body["build_seconds"]),
                cache_key=_text(body["cache_key"], "cache_key"))
        except MessageError:
            raise
        except KeyError as exc:
            raise MessageError(f"malformed problem: missing field {exc}") from exc
        except Exception as exc:
            raise MessageError(f"malformed problem: {type(exc).__name__}: {exc}") from exc
        try:
            _check(problem)
        except MessageError:
            raise
        except Exception as exc:  # a receiver must keep serving whatever arrived
            raise MessageError(f"malformed problem: {type(exc).__name__}: "
                               f"{clip(str(exc), 200)}") from exc
        return problem

    def to_bytes(self) -> bytes:
        return codec.pack("problem", self.to_wire())

    @staticmethod
    def from_bytes(payload: bytes, *, allow_files: bool = True) -> Problem:
        """Decode a ``problem`` message: the envelope ``{"schema": 1, "type": "problem",
        "body": …}`` is required (see :meth:`from_wire` for ``allow_files``)."""
        return Problem.from_wire(codec.unpack(payload, "problem"), allow_files=allow_files)


def _text(v: Any, field_: str, max_len: int = 256) -> str:
    if not isinstance(v, str):
        raise MessageError(f"problem.{field_}: expected a string, got {type(v).__name__}")
    if len(v) > max_len:
        raise MessageError(f"problem.{field_}: {len(v)} characters, more than {max_len}")
    return v


def _finger(v: Any) -> float:
    """The Panda's ``finger_opening`` of older bytes (m per finger; absent: 0.04)."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not (
            np.isfinite(v) and 0.0 <= v <= PANDA_MAX_FINGER_OPENING_M):
        raise MessageError(f"problem.finger_opening: expected a finite number in "
                           f"[0, {PANDA_MAX_FINGER_OPENING_M}] m, got {v!r}")
    return float(v)


def _robot(body: dict[str, Any]) -> RobotDescription:
    """The problem's robot: a wire description, or (older bytes) a preset name with the
    Panda's ``finger_opening``."""
    from folifarm.shared import robot_presets
    from folifarm.shared.sphere_model import cache_folder

    raw = body["robot"]
    try:
        if isinstance(raw, str):
            if raw == "panda":
                return robot_presets.panda(_finger(body.get("finger_opening",
                                                            PANDA_FINGER_OPENING_M)))
            return robot_presets.preset(raw, "problem.robot")
        return robot_wire.description_from_wire(raw, cache_folder())
    except RobotError as exc:
        raise MessageError(str(exc)) from None


def _refuse_files(body: Any) -> None:
    scene = body.get("scene") if isinstance(body, dict) else None
    obstacles = scene.get("obstacles") if isinstance(scene, dict) else None
    for i, o in enumerate(obstacles if isinstance(obstacles, list) else []):
        if isinstance(o, dict) and "mesh" in o:
            raise MessageError(
                f"problem.scene.obstacles[{i}].mesh: a problem sent to a farm cannot use mesh "
                "obstacles (their file would be read on the farm's machines, which never "
                "read paths a client names); use box, cylinder or sphere obstacles")
    obj = scene.get("object") if isinstance(scene, dict) else None
    mesh = obj.get("mesh") if isinstance(obj, dict) else None
    if isinstance(mesh, dict) and "file" in mesh:
        raise MessageError(
            "problem.scene.object.mesh.file: a problem sent to a farm carries its mesh "
            "object's vertices and faces (as Problem.to_bytes writes them), never a file the "
            "farm's machines would read")


def _check(p: Problem) -> None:
    """Index ranges, array shapes and kinds of a decoded problem (``MessageError`` naming
    the field), so a hand-written problem is refused clearly rather than failing mid-plan."""
    def bad(field_: str, why: str) -> MessageError:
        return MessageError(f"problem.{field_}: {why}")

    dof = p.robot.dof
    if not p.foliations:
        raise bad("foliations", "empty")
    for i, f in enumerate(p.foliations):
        n = len(f.coparams)
        if n == 0 or not np.all(np.isfinite(f.coparams)):
            raise bad(f"foliations[{i}].coparams", "expected a finite [n, 4, 4] array, n >= 1")
        if f.similarity.shape != (n, n) or not np.all(np.isfinite(f.similarity)):
            raise bad(f"foliations[{i}].similarity",
                      f"expected a finite [{n}, {n}] array, got shape {list(f.similarity.shape)}")
        c = f.constraint
        if c is not None:
            for name in ("tilt_tolerance", "height_tolerance", "yaw_tolerance"):
                v = getattr(c, name)
                if name == "yaw_tolerance" and v is None:
                    continue
                if (isinstance(v, bool) or not isinstance(v, int | float)
                        or not math.isfinite(v) or v <= 0):
                    raise bad(f"foliations[{i}].constraint.{name}",
                              f"expected a finite positive number (rad or m), got {v!r}")

    def ref(field_: str, r: ManifoldRef, kind: FoliationKind | None = None) -> None:
        if not 0 <= r.foliation < len(p.foliations):
            raise bad(field_, f"foliation index {r.foliation} out of range "
                              f"(0..{len(p.foliations) - 1})")
        fol = p.foliations[r.foliation]
        if not 0 <= r.coparam < fol.n_manifolds:
            raise bad(field_, f"co-parameter index {r.coparam} out of range for "
                              f"{fol.name!r} ({fol.n_manifolds} manifolds)")
        if kind is not None and fol.kind is not kind:
            raise bad(field_, f"{fol.name!r} is a {fol.kind.value} foliation, expected "
                              f"{kind.value}")

    for k, it in enumerate(p.intersections):
        ref(f"intersection_refs[{k}][0:2]", it.placement, FoliationKind.PLACEMENT)
        ref(f"intersection_refs[{k}][2:4]", it.grasp, FoliationKind.GRASP)
        m = it.motion
        if m.ndim != 2 or len(m) < 1 or m.shape[1] != dof or not np.all(np.isfinite(m)):
            raise bad(f"intersection_motions[{k}]",
                      f"expected a finite [k, {dof}] array, k >= 1, got shape {list(m.shape)}")
    for which, ep in (("start", p.start), ("goal", p.goal)):
        ref(f"{which}[0:2]", ep.manifold)
        if ep.q.shape != (dof,) or not np.all(np.isfinite(ep.q)):
            raise bad(f"{which}[2]", f"expected {dof} finite joint values (rad), got shape "
                                     f"{list(ep.q.shape)}")
