"""The OMPL peer of the benchmark: ``ProjectedStateSpace`` + ``RRTConnect`` (OMPL 2.0.1).

The constraint is a Python :class:`ompl.base.Constraint` whose ``function``/``jacobian`` are
the worker's residual and Jacobian and whose ``project()`` is the worker's Newton projection
(:class:`~folifarm.workers.constraints.ConstraintProjector`), the fastest set-up a user
has today (STACK.md). Validity is the same :meth:`PlanningWorld.is_valid` the worker uses;
the motion resolution is OMPL's default. On placement manifolds (no constraint) it is plain
``RRTConnect`` on the joint box.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from folifarm.workers.ompl_space import joint_space
from folifarm.workers.world import PlanningWorld


@dataclass(frozen=True)
class OmplResult:
    """``path`` ``[n, dof]`` (rad) after OMPL's own ``interpolate()`` (geodesic on the
    manifold), empty when unsolved; ``checks``: validity-checker calls."""

    solved: bool
    path: NDArray[np.float64]
    seconds: float
    checks: int


def seed_ompl(seed: int) -> None:
    """Seed OMPL's process-wide generator (refused once one exists; then kept) and quiet
    its logging."""
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    with contextlib.suppress(Exception):
        ou.RNG.setSeed(int(seed) + 1)


def _constraint_class():  # built lazily: importing OMPL costs ~0.3 s
    from ompl import base as ob

    class ProjectedConstraint(ob.Constraint):
        """OMPL view of the worker's :class:`ConstraintProjector`."""

        def __init__(self, world: PlanningWorld) -> None:
            assert world.projector is not None
            self.projector = world.projector
            super().__init__(7, self.projector.n_rows, self.projector.options.tolerance)

        def function(self, x, out) -> None:  # noqa: ANN001 - OMPL's signature
            out[:] = self.projector.residual(np.asarray(x))

        def jacobian(self, x, out) -> None:  # noqa: ANN001
            out[:, :] = self.projector.jacobian(np.asarray(x))

        def project(self, x) -> bool:  # noqa: ANN001
            q, ok = self.projector.project(np.array(x))
            x[:] = q
            return bool(ok)

    return ProjectedConstraint


class OmplPlanner:
    """RRTConnect in the manifold of ``world``; ``delta`` is the ProjectedStateSpace step
    (rad)."""

    def __init__(self, world: PlanningWorld, delta: float = 0.2) -> None:
        from ompl import base as ob
        from ompl import geometric as og

        self.world = world
        dof = world.robot.dof
        box = joint_space(world.robot)
        self._keep = [box]  # OMPL holds raw pointers: keep the Python objects alive
        if world.constrained:
            constraint = _constraint_class()(world)
            space = ob.ProjectedStateSpace(box, constraint)
            space.setDelta(delta)
            si = ob.ConstrainedSpaceInformation(space)
            self._keep.append(constraint)
        else:
            space = box
            si = ob.SpaceInformation(space)
        self.space, self.si = space, si
        self.checks = 0

        def valid(state) -> bool:  # noqa: ANN001
            self.checks += 1
            q = np.fromiter((state[i] for i in range(dof)), dtype=float, count=dof)
            return self.world.is_valid(q)

        self._valid = valid
        self.setup = og.SimpleSetup(si)
        self.setup.setStateValidityChecker(valid)
        self._og = og

    def _state(self, q: NDArray[np.float64]):  # noqa: ANN202
        s = self.space.allocState()
        if self.world.constrained:
            s.copy([float(v) for v in q])
        else:
            for i, v in enumerate(q):
                s[i] = float(v)
        return s

    def plan(self, q_start: NDArray[np.float64], q_goal: NDArray[np.float64],
             time_limit: float) -> OmplResult:
        """Solve from ``q_start`` to ``q_goal`` within ``time_limit`` seconds."""
        self.setup.clear()
        self.setup.setPlanner(self._og.RRTConnect(self.si))
        self.setup.setStartAndGoalStates(self._state(q_start), self._state(q_goal))
        self.checks = 0
        t0 = time.perf_counter()
        self.setup.solve(float(time_limit))
        seconds = time.perf_counter() - t0
        dof = self.world.robot.dof
        if not self.setup.haveExactSolutionPath():
            return OmplResult(False, np.empty((0, dof)), seconds, self.checks)
        path = self.setup.getSolutionPath()
        path.interpolate()
        Q = np.array([[s[i] for i in range(dof)] for s in path.getStates()], dtype=float)
        return OmplResult(True, Q, seconds, self.checks)
