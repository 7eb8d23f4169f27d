"""The planning world of one manifold: collisions, the optional constraint, edge checks.

:class:`PlanningWorld` wraps a :class:`~folifarm.shared.collision.CollisionWorld` (arm vs
environment, self collision, the object held at the manifold's grasp or standing at its
placement; Coal ``security_margin`` = ``clearance``, m) and, on grasp manifolds, a
:class:`ConstraintProjector`. :meth:`PlanningWorld.classify` gives every configuration
exactly one :class:`SampleTag`, checking in order of cost: joint limits, constraint (one
FK), arm (environment + self), object.

Edges are straight joint-space segments, checked at ``resolution`` (rad, L2 distance
between consecutive checked configurations) in bisection order so that a blocked edge is
usually found after few checks.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.broadphase import BroadphaseUnsupportedError, TwoTierChecker
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.robot import Robot
from folifarm.shared.scene import Scene
from folifarm.shared.tags import SampleTag
from folifarm.workers.constraints import ConstraintProjector, ProjectionOptions

DEFAULT_RESOLUTION = 0.005
NO_OBJECT = ObjectState()


@lru_cache(maxsize=64)
def bisection_order(n: int) -> NDArray[np.float64]:
    """Interior fractions ``k/n`` (0 < k < n) ordered coarse to fine (midpoint first);
    cached, so read-only."""
    if n < 2:
        return _readonly(np.empty(0))
    order: list[int] = []
    seen = {0, n}
    step = n
    while len(order) < n - 1:
        step = max(step // 2, 1)
        for k in range(step, n, step):
            if k not in seen:
                seen.add(k)
                order.append(k)
    return _readonly(np.asarray(order, dtype=float) / n)


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a.flags.writeable = False
    return a


class PlanningWorld:
    """Validity checks for planning inside one manifold (not thread-safe).

    ``constraint`` is ``None`` on placement manifolds (free arm). ``clearance`` (m) is the
    collision margin; ``resolution`` (rad) the edge-check spacing. ``broadphase``: check
    collisions two-tier (:class:`~folifarm.shared.broadphase.TwoTierChecker`: compiled
    enclosing spheres, then Coal on the pairs they cannot clear; the same answers as Coal
    alone), or with Coal alone when ``False``.
    """

    def __init__(self, robot: Robot, scene: Scene, object_state: ObjectState = NO_OBJECT,
                 constraint: ManifoldConstraint | None = None, clearance: float = 0.0,
                 projection: ProjectionOptions | None = None,
                 resolution: float = DEFAULT_RESOLUTION, broadphase: bool = True) -> None:
        if not np.isfinite(clearance) or clearance < 0:
            raise ValueError(f"clearance must be a non-negative number of metres, got {clearance}")
        if not np.isfinite(resolution) or resolution <= 0:
            raise ValueError(f"resolution must be positive (rad), got {resolution}")
        self.robot = robot
        self.collision = CollisionWorld(robot, scene, object_state, clearance)
        self.constraint = constraint
        self.projector = (None if constraint is None
                          else ConstraintProjector(robot, constraint,
                                                   projection or ProjectionOptions(),
                                                   data=self.collision.data))
        self.resolution = float(resolution)
        self._lower = robot.lower - 1e-9
        self._upper = robot.upper + 1e-9
        self.collision_checks = 0  # configurations that reached the collision checker
        c = self.collision
        self._model = robot.model
        self._pin_data = c.data
        # The three collision groups in the order of the tags: arm (environment, then self
        # collision, both ROBOT_ENV_COLLISION), then the object.
        self._robot_groups = ((c.env_model, c.env_data), (c.self_model, c.self_data))
        self._object_group = (None if c.object_model is None
                              else (c.object_model, c.object_data))
        # Batched checks of edge interiors (one C++ call per group and edge, no Python per
        # configuration): Pinocchio geometry pools of one data each, same pairs and margin.
        self._pools = []
        for gm in (c.env_model, c.self_model, c.object_model):
            if gm is None:
                continue
            pool = pin.GeometryPool(robot.model, gm, 1)
            for gd in pool.getGeometryDatas():
                for req in gd.collisionRequests:
                    req.security_margin = c.clearance
            self._pools.append(pool)
        self.two_tier: TwoTierChecker | None = None
        if broadphase:
            try:
                self.two_tier = TwoTierChecker(c)
            except BroadphaseUnsupportedError:
                self.two_tier = None  # a geometry without a sphere model: Coal alone

    @property
    def coal_checks(self) -> int:
        """Configurations that reached Coal (all of them without the broadphase)."""
        return self.collision_checks if self.two_tier is None else \
            self.two_tier.coal_configurations

    @property
    def constrained(self) -> bool:
        return self.projector is not None

    def within_limits(self, q: NDArray[np.float64]) -> bool:
        return bool((q >= self._lower).all() and (q <= self._upper).all())

    def satisfies_constraint(self, q: NDArray[np.float64]) -> bool:
        return self.projector is None or self.projector.satisfied(q)

    def project(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        """Projection onto the manifold (identity, always successful, when unconstrained)."""
        if self.projector is None:
            return np.clip(q, self.robot.lower, self.robot.upper), True
        return self.projector.project(q)

    def project_with_jacobian(self, q: NDArray[np.float64]
                              ) -> tuple[NDArray[np.float64], bool, NDArray[np.float64] | None]:
        """:meth:`project` plus the constraint Jacobian at the result (``None`` when
        unconstrained or not converged)."""
        if self.projector is None:
            return np.clip(q, self.robot.lower, self.robot.upper), True, None
        return self.projector.project_with_jacobian(q)

    def classify(self, q: NDArray[np.float64]) -> SampleTag:
        """The one tag of ``q``: limits → constraint → arm collision → object collision."""
        if not self.within_limits(q):
            return SampleTag.ROBOT_ENV_COLLISION
        if self.projector is not None and not self.projector.satisfied(q):
            return SampleTag.CONSTRAINT_VIOLATION
        return self.collision_tag(q)

    def collision_tag(self, q: NDArray[np.float64]) -> SampleTag:
        """The tag of ``q`` (within limits, on the manifold: the caller knows) from the
        collision checks alone: one forward kinematics, then arm (environment, self) and
        object, each group stopping at its first hit. Equal to :meth:`classify` for such
        a ``q`` (e.g. the output of a converged :meth:`project`)."""
        self.collision_checks += 1
        if self.two_tier is not None:
            return self.two_tier.tag(q)
        model, data = self._model, self._pin_data
        pin.forwardKinematics(model, data, q)
        for gm, gd in self._robot_groups:
            pin.updateGeometryPlacements(model, data, gm, gd)
            if pin.computeCollisions(gm, gd, True):
                return SampleTag.ROBOT_ENV_COLLISION
        if self._object_group is not None:
            gm, gd = self._object_group
            pin.updateGeometryPlacements(model, data, gm, gd)
            if pin.computeCollisions(gm, gd, True):
                return SampleTag.OBJECT_COLLISION
        return SampleTag.VALID

    def first_collision(self, Q: NDArray[np.float64]) -> tuple[int, SampleTag]:
        """``(k, tag)`` for rows of ``Q`` ``[n, dof]`` that are within limits and on the
        manifold (the caller knows): rows ``0 .. k-1`` are collision-free and row ``k`` has
        the collision ``tag`` (``k == n``, ``VALID`` when all are free). The same tags as
        :meth:`collision_tag` row by row, with one broadphase call for the batch; rows after
        ``k`` are not counted as checked."""
        if self.two_tier is not None:
            k, tag = self.two_tier.first_collision(Q)
            self.collision_checks += min(k + 1, len(Q))
            return k, tag
        for k, q in enumerate(Q):
            tag = self.collision_tag(q)
            if tag is not SampleTag.VALID:
                return k, tag
        return len(Q), SampleTag.VALID

    def is_valid(self, q: NDArray[np.float64]) -> bool:
        return self.classify(q) is SampleTag.VALID

    def edge_valid(self, q_a: NDArray[np.float64], q_b: NDArray[np.float64],
                   resolution: float | None = None) -> bool:
        """Whether the straight segment between two valid configurations stays valid.

        The end points themselves are not re-checked. Interior points are spaced at most
        ``resolution`` (rad, default the world's) apart.
        """
        res = self.resolution if resolution is None else resolution
        d = q_b - q_a
        n = int(np.ceil(float(np.sqrt(d @ d)) / res))
        if n < 2:
            return True
        if not (self.within_limits(q_a) and self.within_limits(q_b)):
            return False
        # The joint box is convex: interior points of a segment between two configurations
        # within limits are within limits, so only the constraint and collisions are left.
        return self.configurations_valid(q_a + np.outer(bisection_order(n), d))

    def configurations_valid(self, Q: NDArray[np.float64]) -> bool:
        """Whether every row of ``Q`` ``[m, dof]`` (within joint limits: the caller knows)
        is on the manifold and collision-free, i.e. would be tagged ``VALID``. Constraint
        first (one forward kinematics each), then each collision group over the whole
        batch in one call that stops at the first colliding row (rows in the given order,
        e.g. bisection order)."""
        projector = self.projector
        if projector is not None and not projector.all_satisfied(Q):
            return False
        self.collision_checks += len(Q)
        if self.two_tier is not None:
            return self.two_tier.all_free(Q)
        QT = np.asfortranarray(Q.T)
        return not any(pin.computeCollisionsInParallel(1, pool, QT, True, True).any()
                       for pool in self._pools)

    def path_valid(self, path: NDArray[np.float64], resolution: float | None = None) -> bool:
        """Every waypoint and every segment of ``path`` ``[n, dof]`` valid."""
        path = np.asarray(path, dtype=float)
        if len(path) == 0 or not np.all(np.isfinite(path)):
            return False
        if any(not self.is_valid(q) for q in path):
            return False
        return all(self.edge_valid(a, b, resolution)
                   for a, b in zip(path[:-1], path[1:], strict=True))
