"""Two-tier collision checking: a compiled sphere broadphase in front of Coal (issue 11).

:class:`SphereBroadphase` is built from a :class:`~folifarm.shared.collision.CollisionWorld`
and reads *its* Pinocchio geometry models, so the pairs, placements and margin are exactly
Coal's: the environment model's pairs (moving links vs obstacles) form group 1, the SRDF's
self-collision pairs group 2 and the object model's pairs (held cup vs arm and obstacles,
or standing cup vs the robot, hand excluded at a grasp) group 4. Robot links and a held
cup are sphere sets that enclose their geometry (:mod:`folifarm.shared.sphere_model`);
world-fixed obstacles are tested exactly (box, cylinder, sphere) or, for meshes and a
standing mesh object's convex hull, through their bounding box.
:meth:`SphereBroadphase.uncertain` gives, per configuration, the groups the spheres cannot
prove farther than the clearance (plus :data:`NUMERIC_SLACK`) from collision; only those go
to Coal, so the two-tier answer equals Coal's.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.sphere_kernel import (
    BOX,
    CYLINDER,
    SPHERE,
    chain_arrays,
    pack,
    uncertain_pairs_packed,
)
from folifarm.shared.sphere_model import MESH_SPHERES, SphereSet, geometry_spheres
from folifarm.shared.tags import SampleTag

ENV, SELF, OBJECT = 1, 2, 4
# Added to the clearance (m): a pair is only proved free when it is this much farther than
# Coal's security margin, so that Coal's own tolerances cannot make a difference.
NUMERIC_SLACK = 1e-4


class BroadphaseUnsupportedError(ValueError):
    """The model has a joint or geometry the broadphase cannot represent."""


def _obstacle(go: pin.GeometryObject) -> tuple[int, NDArray, NDArray, NDArray]:
    """(kind, R, t, dims) of a world-fixed geometry; a mesh becomes its bounding box."""
    g = go.geometry
    X = go.placement.homogeneous
    if isinstance(g, coal.Box):
        return BOX, X[:3, :3], X[:3, 3], np.asarray(g.halfSide, float)
    if isinstance(g, coal.Cylinder):
        return CYLINDER, X[:3, :3], X[:3, 3], np.array([g.radius, g.halfLength, 0.0])
    if isinstance(g, coal.Sphere):
        return SPHERE, X[:3, :3], X[:3, 3], np.array([g.radius, 0.0, 0.0])
    if hasattr(g, "vertices") or isinstance(g, coal.ConvexBase):  # its bounding box
        V = np.asarray(g.points() if isinstance(g, coal.ConvexBase) else g.vertices(),
                       dtype=float)
        lo, hi = V.min(axis=0), V.max(axis=0)
        centre = X[:3, :3] @ (lo + hi) / 2 + X[:3, 3]
        return BOX, X[:3, :3], centre, (hi - lo) / 2 + 1e-9
    raise BroadphaseUnsupportedError(f"obstacle {go.name!r} is a {type(g).__name__}")


class SphereBroadphase:
    """Conservative sphere test of one collision world's three groups (not thread-safe)."""

    def __init__(self, world, mesh_spheres: int = MESH_SPHERES) -> None:
        model = world.robot.model
        kin = chain_arrays(model)
        if kin is None:
            raise BroadphaseUnsupportedError("the model has a joint other than a revolute one "
                                             "about a local axis")
        self.kin = kin
        self.margin = float(world.clearance) + NUMERIC_SLACK
        geoms: dict[tuple[str, int], int] = {}
        sets: list[tuple[int, SphereSet]] = []
        obstacles: dict[str, int] = {}
        obst_data: list[tuple[int, NDArray, NDArray, NDArray]] = []

        def is_obstacle(go: pin.GeometryObject) -> bool:
            return go.parentJoint == 0 and (go.name.startswith("env/") or go.name == "object")

        def geom_index(go: pin.GeometryObject) -> int:
            key = (go.name, int(go.parentJoint))
            if key not in geoms:
                geoms[key] = len(sets)
                sets.append((int(go.parentJoint), geometry_spheres(go, mesh_spheres)))
            return geoms[key]

        def obstacle_index(go: pin.GeometryObject) -> int:
            if go.name not in obstacles:
                obstacles[go.name] = len(obst_data)
                obst_data.append(_obstacle(go))
            return obstacles[go.name]

        # (geometry, obstacle or geometry, group slot 0/1/2, pair index in that model)
        go_pairs: list[tuple[int, int, int, int]] = []
        gg_pairs: list[tuple[int, int, int, int]] = []
        for slot, gm in enumerate((world.env_model, world.self_model, world.object_model)):
            if gm is None:
                continue
            for k, cp in enumerate(gm.collisionPairs):
                a, b = gm.geometryObjects[cp.first], gm.geometryObjects[cp.second]
                if is_obstacle(a) and is_obstacle(b):
                    raise BroadphaseUnsupportedError(f"pair of two obstacles {a.name}/{b.name}")
                if is_obstacle(a) or is_obstacle(b):
                    o, r = (a, b) if is_obstacle(a) else (b, a)
                    go_pairs.append((geom_index(r), obstacle_index(o), slot, k))
                else:
                    gg_pairs.append((geom_index(a), geom_index(b), slot, k))
        self._arrays(sets, obst_data, go_pairs, gg_pairs)
        both = np.asarray(go_pairs + gg_pairs, np.int64).reshape(-1, 4)
        #: per column of :meth:`uncertain`: the group slot (0 env, 1 self, 2 object) and the
        #: pair's index in that group's geometry model
        self.pair_slot = both[:, 2].copy()
        self.pair_index = both[:, 3].copy()
        self.n_spheres = int(len(self.s_radius))
        parent, jR, jt, axis, iq = self.kin
        self._packed = pack(parent, jR, jt, axis, iq, self.s_joint, self.s_local,
                            self.s_radius, *self.g, *self.o, *self.go, *self.gg)
        self._by_slot = np.argsort(self.pair_slot, kind="stable")

    def _arrays(self, sets, obst_data, go_pairs, gg_pairs) -> None:
        joints, local, radius, start, end = [], [], [], [], []
        g_joint, g_local, g_radius = [], [], []
        for j, s in sets:
            start.append(len(radius))
            joints += [j] * len(s.radii)
            local.append(s.centres)
            radius += list(s.radii)
            end.append(len(radius))
            c = s.centres.mean(axis=0)
            g_joint.append(j)
            g_local.append(c)
            g_radius.append(float((np.linalg.norm(s.centres - c, axis=1) + s.radii).max()))
        i64 = np.int64
        self.s_joint = np.asarray(joints, i64)
        self.s_local = np.ascontiguousarray(np.vstack(local)) if local else np.zeros((0, 3))
        self.s_radius = np.asarray(radius, float)
        self.g = (np.asarray(start, i64), np.asarray(end, i64), np.asarray(g_joint, i64),
                  np.ascontiguousarray(np.reshape(g_local, (-1, 3)), dtype=float),
                  np.asarray(g_radius, float))
        O = len(obst_data)
        self.o = (np.asarray([d[0] for d in obst_data], i64),
                  np.ascontiguousarray(np.reshape([d[1] for d in obst_data], (O, 3, 3))),
                  np.ascontiguousarray(np.reshape([d[2] for d in obst_data], (O, 3))),
                  np.ascontiguousarray(np.reshape([d[3] for d in obst_data], (O, 3))))

        def cols(pairs):
            a = np.asarray(pairs, i64).reshape(-1, 4)
            return np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1])

        self.go = cols(go_pairs)
        self.gg = cols(gg_pairs)

    def uncertain(self, Q: NDArray[np.float64]) -> NDArray[np.uint8]:
        """``[n, P]`` for ``Q`` ``[n, nq]`` (rad): 1 where the spheres cannot prove pair
        ``p`` (columns: :attr:`pair_slot`, :attr:`pair_index`) free, 0 where they do."""
        Q = np.ascontiguousarray(Q, dtype=float)
        if Q.ndim == 1:
            Q = Q[None]
        return uncertain_pairs_packed(Q, *self._packed, self.margin)


_SLOT_TAGS = (SampleTag.ROBOT_ENV_COLLISION, SampleTag.ROBOT_ENV_COLLISION,
              SampleTag.OBJECT_COLLISION)


class TwoTierChecker:
    """Sphere broadphase, then Coal on the pairs the spheres could not clear.

    The answers equal the collision world's own groups (arm vs environment, self, object,
    each Coal pair with ``security_margin`` = clearance): a pair the spheres prove free is
    free for Coal, every other pair is asked of Coal. Counters: ``checks`` (configurations),
    ``coal_configurations`` (of those, how many needed Coal), ``coal_pairs``.
    """

    def __init__(self, world, mesh_spheres: int = MESH_SPHERES) -> None:
        self.world = world
        self.broadphase = SphereBroadphase(world, mesh_spheres)
        self._model = world.robot.model
        self._data = world.data
        self._groups = ((world.env_model, world.env_data), (world.self_model, world.self_data),
                        (world.object_model, world.object_data))
        self.checks = 0
        self.coal_configurations = 0
        self.coal_pairs = 0

    def _coal_tag(self, q: NDArray[np.float64], row: NDArray[np.uint8]) -> SampleTag:
        bp = self.broadphase
        cols = bp._by_slot[row[bp._by_slot] != 0]  # env, then self, then object pairs
        if cols.size == 0:
            return SampleTag.VALID
        self.coal_configurations += 1
        pin.forwardKinematics(self._model, self._data, q)
        placed = -1
        for c in cols.tolist():
            slot = int(bp.pair_slot[c])
            gm, gd = self._groups[slot]
            if slot != placed:
                pin.updateGeometryPlacements(self._model, self._data, gm, gd)
                placed = slot
            self.coal_pairs += 1
            if pin.computeCollision(gm, gd, int(bp.pair_index[c])):
                return _SLOT_TAGS[slot]
        return SampleTag.VALID

    def tag(self, q: NDArray[np.float64]) -> SampleTag:
        """Collision tag of one configuration (within limits: the caller knows)."""
        self.checks += 1
        row = self.broadphase.uncertain(q)[0]
        return self._coal_tag(q, row) if row.any() else SampleTag.VALID

    def tags(self, Q: NDArray[np.float64]) -> NDArray[np.uint8]:
        """Collision tags (``int(SampleTag)``) of every row of ``Q`` ``[n, nq]``."""
        Q = np.asarray(Q, dtype=float)
        self.checks += len(Q)
        U = self.broadphase.uncertain(Q)
        out = np.full(len(Q), int(SampleTag.VALID), dtype=np.uint8)
        for i in np.flatnonzero(U.any(axis=1)):
            out[i] = int(self._coal_tag(Q[i], U[i]))
        return out

    def first_collision(self, Q: NDArray[np.float64]) -> tuple[int, SampleTag]:
        """``(k, tag)``: rows ``0 .. k-1`` of ``Q`` ``[n, nq]`` are free and row ``k`` has
        ``tag`` (``k == n`` and ``VALID`` when all are free). One broadphase call for the
        batch; Coal in row order on the uncertain rows, stopping at the first collision.
        ``checks`` counts the rows up to and including row ``k``."""
        Q = np.asarray(Q, dtype=float)
        U = self.broadphase.uncertain(Q)
        for i in np.flatnonzero(U.any(axis=1)).tolist():
            tag = self._coal_tag(Q[i], U[i])
            if tag is not SampleTag.VALID:
                self.checks += i + 1
                return i, tag
        self.checks += len(Q)
        return len(Q), SampleTag.VALID

    def all_free(self, Q: NDArray[np.float64]) -> bool:
        """Whether every row of ``Q`` is collision-free (rows checked in the given order,
        stopping at the first collision)."""
        Q = np.asarray(Q, dtype=float)
        self.checks += len(Q)
        U = self.broadphase.uncertain(Q)
        for i in np.flatnonzero(U.any(axis=1)):
            if self._coal_tag(Q[i], U[i]) is not SampleTag.VALID:
                return False
        return True
