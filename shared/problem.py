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

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared import codec
from folifarm.shared.collision import ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.errors import MessageError
from folifarm.shared.scene import Scene, scene_from_dict
from folifarm.shared.transforms import inverse


class FoliationKind(StrEnum):
    PLACEMENT = "placement"
    GRASP = "grasp"


@dataclass(frozen=True)
class GraspConstraintSpec:
    """Constraint shared by the manifolds of a grasp foliation.

    ``tilt_tolerance`` (rad): roll/pitch bound of the object. ``slide_support``: name of the
    support the object slides on (``None``: orientation-only). ``slide_height`` (world z of
    the object base, m) and ``height_tolerance`` (m) bound the object's height.
    """

    tilt_tolerance: float = 0.1
    slide_support: str | None = None
    slide_height: float | None = None
    height_tolerance: float = 0.005
    slide_obstacle: str | None = None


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
    robot: str
    scene: Scene
    foliations: tuple[Foliation, ...]
    intersections: tuple[Intersection, ...]
    start: Endpoint
    goal: Endpoint
    seed: int = 0
    build_seconds: float = 0.0
    cache_key: str = ""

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
                                            c.slide_height, c.height_tolerance)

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
                    "slide_obstacle": c.slide_obstacle},
            })
        its = np.array([[i.placement.foliation, i.placement.coparam, i.grasp.foliation,
                         i.grasp.coparam] for i in self.intersections], dtype=np.int64)
        return {
            "name": self.name, "robot": self.robot, "scene": self.scene.to_dict(),
            "foliations": fols,
            "intersection_refs": its.reshape(-1, 4),
            "intersection_motions": [i.motion for i in self.intersections],
            "start": [self.start.manifold.foliation, self.start.manifold.coparam, self.start.q],
            "goal": [self.goal.manifold.foliation, self.goal.manifold.coparam, self.goal.q],
            "seed": self.seed, "build_seconds": self.build_seconds, "cache_key": self.cache_key,
        }

    @staticmethod
    def from_wire(body: Any) -> Problem:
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
            return Problem(
                name=body["name"], robot=body["robot"], scene=scene_from_dict(body["scene"]),
                foliations=tuple(fols), intersections=its,
                start=Endpoint(ManifoldRef(int(s[0]), int(s[1])), np.asarray(s[2], float)),
                goal=Endpoint(ManifoldRef(int(g[0]), int(g[1])), np.asarray(g[2], float)),
                seed=int(body["seed"]), build_seconds=float(body["build_seconds"]),
                cache_key=str(body["cache_key"]))
        except MessageError:
            raise
        except Exception as exc:
            raise MessageError(f"malformed problem: {type(exc).__name__}: {exc}") from exc

    def to_bytes(self) -> bytes:
        return codec.pack("problem", self.to_wire())

    @staticmethod
    def from_bytes(payload: bytes) -> Problem:
        return Problem.from_wire(codec.unpack(payload, "problem"))
