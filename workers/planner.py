"""Constrained bidirectional RRT (CBiRRT) with ρ-biased sampling and tagged samples (SPEC §4).

One loop iteration: draw a configuration (:class:`BiasedSampler`), project it onto the
manifold, tag it, extend the active tree greedily toward it with projected steps, then
connect the other tree greedily toward the reached node; the trees swap roles each
iteration. The first iteration aims at the goal directly.

Every tree node is projected and tagged valid; the edges are checked **lazily**: when the
trees meet, the candidate path's unchecked edges are checked densely
(:attr:`PlannerOptions.resolution`, joint limits, constraint and collisions); a failing edge
removes its child's subtree and planning goes on. A path found in the first iteration (the
projected line from start to goal) is only checked; any other candidate is first shortcut
with node checks only (segments that stay on the manifold), then densely checked once; only
if the shortened path fails is the tree path checked and shortcut again (see
:class:`PlannerOptions`).

Steps (extension, connection, shortcuts) move 0.9 step sizes along the manifold's tangent
space at the node they start from (its constraint Jacobian is kept from the projection
that made it) and are then projected: a second-order distance off the manifold, so the
Newton projection needs one or two iterations. A projected configuration is tagged by the
collision checks alone (it is within limits and on the manifold by construction).

Guarantees of a solved result: consecutive waypoints at most ``step_size`` apart (L2, rad);
every waypoint and every segment valid at ``resolution`` in the planning world.
Cancellation (a callable returning true, or a :class:`threading.Event`) and the time limit
are checked at every extension step and between edge checks.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from folifarm.shared.collision import PLANNING_CLEARANCE, ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.motion_result import MotionResult
from folifarm.shared.robot import Robot
from folifarm.shared.scene import Scene
from folifarm.workers.constraints import ProjectionOptions
from folifarm.workers.sample_log import SampleLog
from folifarm.workers.sampler import BiasedSampler, Gaussian
from folifarm.workers.search import Cancel, Search
from folifarm.workers.world import DEFAULT_RESOLUTION, NO_OBJECT, PlanningWorld

__all__ = ["Cancel", "MotionPlanner", "PlannerOptions", "SampleLog"]


@dataclass(frozen=True)
class PlannerOptions:
    """Options of :class:`MotionPlanner`.

    ``rho``: probability of sampling from the Gaussians (0 = uniform). ``step_size``: largest
    joint-space step between waypoints (rad, L2). ``projection_tolerance`` /
    ``projection_iterations``: Newton projection stop (residual norm) and bound.
    ``max_iterations``: loop iterations at most. ``time_limit``: wall-clock budget (s).
    ``clearance``: collision margin (m). ``seed``: of the planner's random generator.
    ``resolution``: dense edge-check spacing (rad, L2). ``lazy_shortcuts`` /
    ``dense_shortcuts``: shortcut attempts (node checks only) on a candidate path before its
    one dense check (both counts together), and, if that shortened path fails the check,
    ``dense_shortcuts`` attempts on the checked tree path (new segments densely checked at
    the end; the checked path is kept if one fails); counts, not time, so that a seeded run
    is reproducible (the time limit still applies).
    """

    rho: float = 0.0
    step_size: float = 0.1
    projection_tolerance: float = 1e-4
    projection_iterations: int = 30
    max_iterations: int = 1_000_000
    time_limit: float = 2.0
    clearance: float = PLANNING_CLEARANCE
    seed: int = 0
    resolution: float = DEFAULT_RESOLUTION
    lazy_shortcuts: int = 40
    dense_shortcuts: int = 10
    broadphase: bool = True  # two-tier collision checks (spheres, then Coal); False: Coal only

    def __post_init__(self) -> None:
        if not (isinstance(self.rho, int | float) and math.isfinite(self.rho)
                and 0.0 <= self.rho <= 1.0):
            raise ValueError(f"rho must be a number in [0, 1], got {self.rho!r}")
        for name in ("step_size", "projection_tolerance", "time_limit", "resolution"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        for name in ("clearance",):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        if self.projection_iterations < 1 or self.max_iterations < 1:
            raise ValueError("projection_iterations and max_iterations must be at least 1")
        if self.lazy_shortcuts < 0 or self.dense_shortcuts < 0:
            raise ValueError("shortcut attempts must not be negative")
        if self.resolution > self.step_size:
            raise ValueError("resolution must not exceed step_size")

    @property
    def projection(self) -> ProjectionOptions:
        return ProjectionOptions(tolerance=self.projection_tolerance,
                                 max_iterations=self.projection_iterations)


class MotionPlanner:
    """CBiRRT in one manifold: the object at ``object_state``, ``constraint`` ``None`` for a
    free arm (placement manifolds). Builds its :class:`PlanningWorld` (``self.world``) from
    the options' clearance, projection and resolution. One call at a time; the random
    generator (seeded by ``options.seed``, reseeded by :meth:`reset`) lives as long as the
    planner; each call's state lives in its own :class:`Search`."""

    def __init__(self, robot: Robot, scene: Scene, object_state: ObjectState = NO_OBJECT,
                 constraint: ManifoldConstraint | None = None,
                 options: PlannerOptions | None = None) -> None:
        options = PlannerOptions() if options is None else options
        self.robot = robot
        self.options = options
        self.world = PlanningWorld(robot, scene, object_state, constraint,
                                   clearance=options.clearance, projection=options.projection,
                                   resolution=options.resolution, broadphase=options.broadphase)
        self.rng = np.random.default_rng(options.seed)

    # -- public ---------------------------------------------------------------------------
    def plan(self, start: ArrayLike, goal: ArrayLike,
             gaussians: Sequence[Gaussian | tuple[ArrayLike, ArrayLike]] = (),
             cancel: Cancel = None, sink: SampleLog | None = None) -> MotionResult:
        """Plan from ``start`` to ``goal`` (configurations, rad) inside the manifold.

        ``gaussians``: the task's distribution list (sampled with probability ``rho``).
        Malformed options/distributions raise :class:`ValueError`; a bad start or goal
        (NaN, wrong size, out of limits, in collision, off the manifold) gives the status
        ``INVALID_START``/``INVALID_GOAL``. ``sink``: the :class:`SampleLog` every sample is
        appended to as it is drawn (thread-safe: another thread may stream from it while
        this call runs); a fresh one if ``None``. The result holds the call's samples.
        """
        t0 = time.perf_counter()
        sampler = BiasedSampler(self.robot.lower, self.robot.upper, self.options.rho,
                                gaussians, self.rng)
        log = SampleLog(self.robot.dof) if sink is None else sink
        return self.search(log, t0 + self.options.time_limit, cancel).run(start, goal,
                                                                          sampler, t0)

    def search(self, log: SampleLog, deadline: float, cancel: Cancel = None) -> Search:
        """A fresh per-call :class:`Search` on this planner's world, options and generator
        (what :meth:`plan` runs; exposed for tests of its steps)."""
        return Search(self.robot, self.world, self.options, self.rng, log, deadline, cancel)

    def reset(self, options: PlannerOptions) -> None:
        """Use ``options`` for the next calls and reseed the generator with
        ``options.seed`` (how a cached planner serves a new job). The planning world is
        kept, so ``clearance``, ``projection_*`` and ``resolution`` must not change."""
        world_fields = ("clearance", "projection_tolerance", "projection_iterations",
                        "resolution")
        changed = [f for f in world_fields
                   if getattr(options, f) != getattr(self.options, f)]
        if changed:
            raise ValueError(f"reset cannot change the planning world's {', '.join(changed)}")
        self.options = options
        self.rng = np.random.default_rng(options.seed)
