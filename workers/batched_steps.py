"""The planner's batched steps: chains of constrained steps in one compiled call, and the
free arm's straight steps tagged in one broadphase call per chunk (issue 27).

A mixin of :class:`~folifarm.workers.search.Search` (it uses the search's ``world``,
``options``, ``log``, ``_tick`` and joint box). Both keep the step-by-step loop's steps,
stopping rules and tags: rows are collision-checked in order after they are computed and
cut before the first one in collision, which is logged with Coal's tag; nothing after it
is logged. Joint values in rad, step lengths L2 in joint space (rad).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.tags import SampleTag
from folifarm.workers.chain_kernel import BLOCKED, REACHED
from folifarm.workers.sample_log import SampleLog
from folifarm.workers.tree import Tree
from folifarm.workers.world import PlanningWorld

# Projected steps per compiled call (the time limit and cancellation are checked between
# calls), and how many rows with an uncertain sphere answer a call may return before Coal
# decides them (1: no step is computed beyond a row Coal has not confirmed).
CHAIN_STEPS = 32
CHAIN_UNCERTAIN = 1


class BatchedSteps:
    """Steps of a :class:`~folifarm.workers.search.Search` that run in batches."""

    world: PlanningWorld
    options: object
    log: SampleLog
    _lower: NDArray[np.float64]
    _upper: NDArray[np.float64]
    _tick: Callable[[], None]

    # -- constrained: compiled chains of steps, Coal on their uncertain rows ---------------
    def _chain(self, q: NDArray[np.float64], J: NDArray[np.float64] | None,
               target: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], int, bool]:
        """One compiled chain of projected steps from ``q`` toward ``target``
        (:meth:`PlanningWorld.projected_chain`), cut before its first configuration in
        collision (Coal decides the rows the spheres could not clear, in order). Every row
        up to and including that one is logged with its exact tag, as the step-by-step loop
        logged them. Returns the valid rows, their Jacobians, why the chain stopped and
        whether it was cut by a collision."""
        self._tick()
        Q, Js, U, why = self.world.projected_chain(q, J, target, self.options.step_size,
                                                   CHAIN_STEPS, CHAIN_UNCERTAIN)
        k, tag = self.world.chain_first_collision(Q, U)
        if k < len(Q):
            self.log.extend(Q[:k + 1], [SampleTag.VALID] * k + [tag])
            return Q[:k], Js[:k], why, True
        self.log.extend(Q, [SampleTag.VALID] * len(Q))
        return Q, Js, why, False

    def _extend_compiled(self, tree: Tree, i: int, target: NDArray[np.float64],
                         target_tag: SampleTag, target_jacobian: NDArray[np.float64] | None
                         ) -> tuple[int, bool]:
        """:meth:`_extend` on a grasp manifold with the steps compiled (the same steps,
        tests and tags as the loop there, a chain of up to :data:`CHAIN_STEPS` per call)."""
        J = tree.jacobians.get(i)
        q = tree.Q[i]
        while True:
            Q, Js, why, cut = self._chain(q, J, target)
            if len(Q):
                i = tree.add_chain(Q, i, Js)
                q, J = Q[-1], Js[-1]
            if cut or why == BLOCKED:
                return i, False
            if why == REACHED:
                if target_tag is not SampleTag.VALID:
                    return i, False
                return tree.add(target.copy(), i, jacobian=target_jacobian), True

    # -- free arm: straight steps, tagged in batches ---------------------------------------
    def _line(self, q_a: NDArray[np.float64], q_b: NDArray[np.float64]) -> NDArray[np.float64]:
        """The intermediate steps from ``q_a`` toward ``q_b`` without a constraint: what
        repeated :meth:`_step` calls give (0.9 step sizes along the straight line, clipped to
        the joint box) up to the first one within a step size of ``q_b``; ``[0, dof]`` when
        ``q_b`` is already that close."""
        step = self.options.step_size
        d = q_b - q_a
        dist = math.sqrt(d @ d)
        if dist <= step:
            return np.empty((0, len(q_a)))
        k = max(math.ceil((dist - step) / (0.9 * step) - 1e-12), 1)
        t = (0.9 * step / dist) * np.arange(1.0, k + 1.0)
        Q = t[:, None] * d
        Q += q_a
        return np.clip(Q, self._lower, self._upper, out=Q)

    def _line_prefix(self, Q: NDArray[np.float64]) -> int:
        """How many leading rows of ``Q`` (straight steps) are valid: tagged in chunks that
        double (4, 8, 16, ...) with one broadphase call each, every tagged row logged in
        order, stopping at the first collision (later rows are neither logged nor counted)."""
        done, chunk = 0, 4
        while done < len(Q):
            self._tick()
            block = Q[done:done + chunk]
            k, tag = self.world.first_collision(block)
            if k < len(block):
                self.log.extend(block[:k + 1], [SampleTag.VALID] * k + [tag])
                return done + k
            self.log.extend(block, [SampleTag.VALID] * len(block))
            done += len(block)
            chunk *= 2
        return done

    def _extend_line(self, tree: Tree, i: int, target: NDArray[np.float64],
                     target_tag: SampleTag) -> tuple[int, bool]:
        """:meth:`_extend` of the free arm: the straight steps from node ``i`` toward
        ``target`` as one batch, the valid prefix added as a chain."""
        Q = self._line(tree.Q[i], target)
        k = self._line_prefix(Q)
        last = tree.add_chain(Q[:k], i) if k > 0 else i
        if k < len(Q) or target_tag is not SampleTag.VALID:
            return last, False
        return tree.add(target.copy(), last), True

    def _steer_compiled(self, q_a: NDArray[np.float64], q_b: NDArray[np.float64]
                        ) -> list[NDArray[np.float64]] | None:
        """:meth:`_steer` on a grasp manifold with the steps compiled (the first step from
        ``q_a`` without a tangent, as there)."""
        out: list[NDArray[np.float64]] = []
        q, J = q_a, None
        while True:
            Q, Js, why, cut = self._chain(q, J, q_b)
            out.extend(Q)
            if cut or why == BLOCKED:
                return None
            if why == REACHED:
                out.append(q_b)
                return out
            q, J = Q[-1], Js[-1]

