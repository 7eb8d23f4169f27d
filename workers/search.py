"""One call of :class:`~folifarm.workers.planner.MotionPlanner.plan`: the CBiRRT search
with its per-call state (deadline, cancellation, iteration count, sample log) in one
object, so that the planner itself holds only what outlives a call (its planning world,
options and random generator). See :mod:`folifarm.workers.planner` for the algorithm.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from folifarm.shared.motion_result import MotionResult, MotionStatus, path_length
from folifarm.shared.robot import Robot
from folifarm.shared.tags import SampleTag
from folifarm.workers.sample_log import SampleLog
from folifarm.workers.sampler import BiasedSampler
from folifarm.workers.tree import Tree
from folifarm.workers.world import PlanningWorld

Cancel = Callable[[], bool] | threading.Event | None


class _StopError(Exception):
    """Raised inside the loop when the time is up or the caller cancelled."""

    def __init__(self, status: MotionStatus) -> None:
        self.status = status


def cancel_check(cancel: Cancel) -> Callable[[], bool]:
    """A function telling whether ``cancel`` (``None``, a callable or an event) is set."""
    if cancel is None:
        return lambda: False
    if isinstance(cancel, threading.Event):
        return cancel.is_set
    if callable(cancel):
        return cancel
    raise TypeError("cancel must be a callable, a threading.Event or None")


class Search:
    """The state of one planning call. ``options``: a
    :class:`~folifarm.workers.planner.PlannerOptions`; ``rng``: the planner's generator
    (shared: consecutive calls continue its stream); ``log``: where every sample goes (read
    concurrently by a streamer); ``deadline``: ``time.perf_counter()`` value at which the
    call times out."""

    def __init__(self, robot: Robot, world: PlanningWorld, options: object,
                 rng: np.random.Generator, log: SampleLog, deadline: float,
                 cancel: Cancel = None) -> None:
        self.robot, self.world, self.options, self.rng = robot, world, options, rng
        self.log = log
        self.deadline = deadline
        self.should_cancel = cancel_check(cancel)
        self.iterations = 0
        self._lower, self._upper = robot.lower, robot.upper  # joint box (rad), read once
        self.shortened = False  # whether the search returned an already shortcut path

    def run(self, start: ArrayLike, goal: ArrayLike, sampler: BiasedSampler, t0: float
            ) -> MotionResult:
        """Plan from ``start`` to ``goal``; ``t0``: ``perf_counter`` at the call's start."""
        q_start, why = self._endpoint(start, "start")
        if q_start is None:
            return self._result(MotionStatus.INVALID_START, None, t0, why)
        q_goal, why = self._endpoint(goal, "goal")
        if q_goal is None:
            return self._result(MotionStatus.INVALID_GOAL, None, t0, why)
        try:
            path = self._search(q_start, q_goal, sampler)
            if path is None:
                return self._result(MotionStatus.TIMEOUT, None, t0,
                                    f"no path within {self.options.max_iterations} iterations")
        except _StopError as stop:
            return self._result(stop.status, None, t0, stop.status.value)
        if not self.shortened:
            path = self._shortcut(path, dense=True, attempts=self.options.dense_shortcuts)
        return self._result(MotionStatus.SOLVED, path, t0, "")

    def _result(self, status: MotionStatus, path: NDArray[np.float64] | None, t0: float,
                message: str) -> MotionResult:
        dof = self.robot.dof
        samples, tags = self.log.arrays()
        p = np.empty((0, dof)) if path is None else path
        return MotionResult(status=status, path=p, path_length=path_length(p),
                            iterations=self.iterations,
                            planning_seconds=time.perf_counter() - t0, samples=samples,
                            tags=tags, message=message)

    # -- bookkeeping ----------------------------------------------------------------------
    def _endpoint(self, q: ArrayLike, name: str) -> tuple[NDArray[np.float64] | None, str]:
        try:
            arr = np.asarray(q, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return None, f"{name}: not a numeric vector"
        if arr.shape != (self.robot.dof,):
            return None, f"{name}: expected {self.robot.dof} joint values, got {arr.size}"
        if not np.all(np.isfinite(arr)):
            return None, f"{name}: contains NaN or inf"
        tag = self._tag(arr)
        if tag is not SampleTag.VALID:
            return None, f"{name}: {tag.name.lower()}"
        return arr, ""

    def _tag(self, q: NDArray[np.float64]) -> SampleTag:
        tag = self.world.classify(q)
        self.log.append(q, tag)
        return tag

    def _tick(self) -> None:
        if self.should_cancel():
            raise _StopError(MotionStatus.CANCELLED)
        if time.perf_counter() > self.deadline:
            raise _StopError(MotionStatus.TIMEOUT)

    # -- search ---------------------------------------------------------------------------
    def _search(self, q_start: NDArray[np.float64], q_goal: NDArray[np.float64],
                sampler: BiasedSampler) -> NDArray[np.float64] | None:
        trees = [Tree(q_start), Tree(q_goal)]
        a = 0
        target, target_tag, target_jac = q_goal, SampleTag.VALID, None
        for it in range(self.options.max_iterations):
            self.iterations = it + 1
            self._tick()
            if it > 0:
                target, target_tag, target_jac = self._draw(sampler)
            ta, tb = trees[a], trees[1 - a]
            ia, reached = self._extend(ta, target, target_tag, target_jac)
            if ia > 0 or reached:
                ib, met = self._extend(tb, ta.Q[ia], SampleTag.VALID, ta.jacobians.get(ia))
                if met:
                    path = self._candidate(trees, a, ia, ib, direct=it == 0)
                    if path is not None:
                        return path
            a = 1 - a
        return None

    def _tag_projected(self, q: NDArray[np.float64]) -> SampleTag:
        """:meth:`_tag` of the output of a converged projection (within limits and on the
        manifold by construction): the collision checks alone decide."""
        tag = self.world.collision_tag(q)
        self.log.append(q, tag)
        return tag

    def _draw(self, sampler: BiasedSampler
              ) -> tuple[NDArray[np.float64], SampleTag, NDArray[np.float64] | None]:
        q = sampler.sample()
        q_proj, ok, J = self.world.project_with_jacobian(q)
        if not ok:
            self.log.append(q, SampleTag.CONSTRAINT_VIOLATION)
            return q_proj, SampleTag.CONSTRAINT_VIOLATION, None
        return q_proj, self._tag_projected(q_proj), J

    def _step(self, q: NDArray[np.float64], d: NDArray[np.float64], dist: float,
              J: NDArray[np.float64] | None
              ) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """One projected step from ``q`` (on the manifold) along ``d`` (``dist`` = ‖d‖ >
        step size): a move of 0.9 step sizes, along the manifold's tangent space when the
        constraint Jacobian ``J`` at ``q`` is known (the projection then starts a
        second-order distance away and needs fewer Newton iterations), then projected.
        Returns the new configuration and its Jacobian, or ``(None, None)`` when the
        projection fails or lands more than a step size away."""
        step = self.options.step_size
        s = d * (0.9 * step / dist)
        if J is not None:
            assert self.world.projector is not None
            t = self.world.projector.tangent(J, s)
            nt = math.sqrt(t @ t)
            if nt > 1e-9:
                s = t * (0.9 * step / nt)
        q_new, ok, J_new = self.world.project_with_jacobian(q + s)
        if not ok:
            return None, None
        dn = q_new - q
        if dn @ dn > step * step:
            return None, None
        return q_new, J_new

    def _extend(self, tree: Tree, target: NDArray[np.float64], target_tag: SampleTag,
                target_jacobian: NDArray[np.float64] | None = None) -> tuple[int, bool]:
        """Grow ``tree`` from its node nearest to ``target`` toward it in projected steps.

        Returns the last node added (or the start node) and whether ``target`` was reached.
        """
        step = self.options.step_size
        i = tree.nearest(target)
        q = tree.Q[i]
        if self.world.projector is None:
            return self._extend_line(tree, i, target, target_tag)
        J = tree.jacobians.get(i)
        d = target - q
        dist = math.sqrt(d @ d)
        while True:
            self._tick()
            if dist <= step:
                if target_tag is not SampleTag.VALID:
                    return i, False
                return tree.add(target.copy(), i, jacobian=target_jacobian), True
            q_new, J_new = self._step(q, d, dist, J)
            if q_new is None:
                return i, False
            d_new = target - q_new
            dist_new = math.sqrt(d_new @ d_new)
            if dist_new >= dist - 1e-9:
                return i, False
            if self._tag_projected(q_new) is not SampleTag.VALID:
                return i, False
            i = tree.add(q_new, i, jacobian=J_new)
            q, d, dist, J = q_new, d_new, dist_new, J_new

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

    def _candidate(self, trees: list[Tree], a: int, ia: int, ib: int, direct: bool = False
                   ) -> NDArray[np.float64] | None:
        """The start-to-goal path through node ``ia`` of tree ``a`` and node ``ib`` of the
        other tree (same configuration), with every edge densely checked, or ``None``.

        The tree path is first shortcut with node checks only; if the shorter path passes
        the dense check it is returned (and not shortcut again), otherwise the tree edges
        themselves are checked (the first failing edge's subtree is pruned).

        ``direct``: the trees met in the first iteration, i.e. the path is the projected
        straight line from start to goal (what :meth:`_steer` would give between them):
        shortcuts between its own waypoints cannot gain, so it is only checked."""
        branch_a = trees[a].branch(ia)
        branch_b = trees[1 - a].branch(ib)
        raw = np.vstack([trees[a].Q[branch_a], trees[1 - a].Q[branch_b[::-1]][1:]])
        if a == 1:
            raw = raw[::-1].copy()
        # The trees meet at a copy of one node: drop repeated waypoints.
        keep = np.ones(len(raw), dtype=bool)
        keep[1:] = np.any(raw[1:] != raw[:-1], axis=1)
        raw = raw[keep]
        if direct:
            short = raw
        else:
            opts = self.options
            short = self._shortcut(raw, dense=False,
                                   attempts=opts.lazy_shortcuts + opts.dense_shortcuts)
        if path_length(short) < path_length(raw) - 1e-9 and self._edges_valid(short):
            self.shortened = True
            return short
        for tree, leaf in ((trees[a], ia), (trees[1 - a], ib)):
            for k in reversed(tree.branch(leaf)[1:]):
                if tree.verified[k]:
                    continue
                self._tick()
                if not self.world.edge_valid(tree.Q[tree.parent[k]], tree.Q[k]):
                    tree.remove_subtree(k)
                    return None
                tree.verified[k] = True
        self.shortened = direct
        return raw

    def _edges_valid(self, path: NDArray[np.float64]) -> bool:
        """Dense check of every segment of ``path`` (its waypoints are already valid)."""
        for q_a, q_b in zip(path[:-1], path[1:], strict=True):
            self._tick()
            if not self.world.edge_valid(q_a, q_b):
                return False
        return True

    # -- shortcutting ---------------------------------------------------------------------
    def _steer(self, q_a: NDArray[np.float64], q_b: NDArray[np.float64]
               ) -> list[NDArray[np.float64]] | None:
        """Configurations after ``q_a`` up to and including ``q_b`` (both valid) along the
        manifold (projected steps of at most ``step_size`` toward ``q_b``, as in
        :meth:`_extend`), each new one tagged valid; ``None`` if blocked. Segments are not
        densely checked here."""
        if self.world.projector is None:
            Q = self._line(q_a, q_b)
            if self._line_prefix(Q) < len(Q):
                return None
            return [*Q, q_b]
        step = self.options.step_size
        out: list[NDArray[np.float64]] = []
        q = q_a
        J = None
        d = q_b - q
        dist = math.sqrt(d @ d)
        while dist > step:
            self._tick()
            q_new, J = self._step(q, d, dist, J)
            if q_new is None:
                return None
            d = q_b - q_new
            dist_new = math.sqrt(d @ d)
            if dist_new >= dist - 1e-9:
                return None
            if self._tag_projected(q_new) is not SampleTag.VALID:
                return None
            out.append(q_new)
            q, dist = q_new, dist_new
        out.append(q_b)
        return out

    def _shortcut(self, path: NDArray[np.float64], dense: bool, attempts: int
                  ) -> NDArray[np.float64]:
        """Random shortcuts between two waypoints, kept when shorter: ``attempts`` at most,
        fewer when the path is nearly straight or ``max(4, n / 4)`` attempts in a row
        failed (``n`` waypoints). Each shortcut's new waypoints are tagged valid.

        ``dense``: ``path`` is densely checked; the new segments of the shortened path are
        checked densely once, at the end (segments replaced by a later shortcut never are),
        and ``path`` itself is returned if one of them fails or time runs out first."""
        pts = list(path)
        checked = [True] * (len(pts) - 1)  # whether segment k → k+1 is densely checked
        failures = 0
        direct = float(np.linalg.norm(path[-1] - path[0]))
        try:
            for _ in range(attempts):
                if (len(pts) <= 2 or failures >= max(4, len(pts) // 4)
                        or path_length(np.array(pts)) <= 1.01 * direct):
                    break
                i, j = sorted(self.rng.choice(len(pts), size=2, replace=False))
                if j - i < 2:
                    failures += 1
                    continue
                seg = self._steer(pts[i], pts[j])
                old = path_length(np.array(pts[i:j + 1]))
                if seg is None:
                    failures += 1
                    continue
                new = path_length(np.array([pts[i], *seg]))
                if new >= old - 1e-6:
                    failures += 1
                    continue
                failures = 0
                pts = pts[:i + 1] + seg + pts[j + 1:]
                checked = checked[:i] + [False] * len(seg) + checked[j:]
        except _StopError:
            pass  # out of time or cancelled: the path found so far is valid at its nodes
        if dense:
            try:
                for k, ok in enumerate(checked):
                    if not ok:
                        self._tick()
                        if not self.world.edge_valid(pts[k], pts[k + 1]):
                            return path
            except _StopError:
                return path
        return np.array(pts)
