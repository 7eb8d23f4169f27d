"""Task planners over the FoliatedRepMap: ``mtg-repmap`` and ``mdp-repmap`` (paper Sec.
IV-C/D, SPEC §5).

Both keep the experience counts in a :class:`FoliatedRepMap` (fed by :meth:`observe` with
every tagged sample of every task, as the samples stream in) and search one sparse graph
(:class:`RepMapGraph`):

* MTG: node scores ``S @ (v⁻ C_valid + v⁺ (C_obj + C_const)) + v⁺ C_robot`` (plus
  ``failure_cost · S @ c_fail``, the failed tasks: a departure, see the options), edge weight
  ``s_m + s_n + hop_cost``; an intersection edge costs ``task_cost`` (one more task in the
  sequence) plus the failure terms of its two nodes, so a detour through other manifolds
  must be paid for by the counts.
  Dijkstra from the start node to the goal node.
* MDP: ``s⁺``/``s⁻`` → edge probabilities ``p`` (the paper's formula by default,
  :class:`~folifarm.coordinator.repmap_scores.ProbabilityPrior`; intersection edges:
  ``regrasp_probability``; a failed task halves the ``p`` of every edge at its section's
  nodes, intersection edges included, and its valid samples leave ``s⁺``, departures
  explained in :class:`MDPRepMapPlanner`). A step succeeds
  with ``p`` and then continues, fails with ``1 − p`` (value 0), and is discounted by
  ``γ``; ``V(goal) = reward``::

      V(n) = max_v γ · p(n, v) · V(v)

  i.e. ``V(n) = reward · max over paths of Π γ p``. Its fixed point is computed exactly, not
  by sweeps: ``−log V`` is the shortest-path distance to the goal under edge costs
  ``−log(γ p) > 0`` (one C Dijkstra run over the CSR graph), and the greedy policy is
  the shortest-path tree. Along it ``V`` strictly increases, so the policy can never loop,
  and it reaches the goal whenever the graph holds any start → goal path.

  Departure from SPEC §5 (``V(n) = γ (max_v p (1 + V(v)) − 1)``, greedy by ``p (1 + V)``):
  there every successful step earns ``+1`` against a step cost of ``−1``, so bouncing
  across any edge with ``p = 1`` (every intersection edge, and intra edges whose counts are
  nearly all valid) is worth ``V = γ·(1·(1 + 0) − 1) = 0`` for ever, while a real route to
  the goal over ``k`` edges at ``p ≈ ½`` is worth about ``100·2⁻ᵏ − 1 < 0`` for ``k ≳ 7``:
  the looping policy was the *optimum* of that MDP, so more sweeps could not fix it (and
  the extra forced sweeps made ``plan()`` take seconds).

Both: the intra-manifold edges inside the section of a solved task are *proven*
(:meth:`_RepMapPlanner.proven_edges`: cost ``hop_cost`` / ``p = 1``), so the route that
worked is kept within a run and by later runs that load its experience
(:mod:`folifarm.coordinator.experience`); and every search is bounded by the cost of the
last round's path (:meth:`RepMapGraph.shortest_path`), so ``plan()`` takes ~10–25 ms on
the hard ``crossing`` (42 k nodes, 0.98 M edges) with any counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.foliated_repmap import FoliatedRepMap
from folifarm.coordinator.repmap_graph import RepMapGraph
from folifarm.coordinator.repmap_scores import (
    V_MINUS,
    V_PLUS,
    MTGScoreOptions,
    ProbabilityPrior,
    mdp_edge_probabilities,
    mdp_node_scores,
    mtg_node_scores,
    prior_count,
    similarity_sum,
)
from folifarm.coordinator.tasks import (
    EndKind,
    Task,
    TaskFeedback,
    TaskSequence,
    tie_breaks,
)
from folifarm.shared.tags import SampleTag


@dataclass(frozen=True)
class MTGRepMapOptions:
    """``v_minus``/``v_plus``: SPEC §5 score weights; ``hop_cost``: added to every edge
    (untouched regions prefer fewer hops); ``task_cost``: weight of an inter-manifold edge,
    i.e. of one more task (re-grasp) in the sequence, in units of one invalid sample
    (``v_plus``): a detour through another manifold must save more than that (informed
    initialisation seeds scores of a few units; one failed task adds hundreds).
    ``length_cost``: score per radian of an intra-manifold edge's joint-space length (the
    distance between its two components' means), in the same units; not on proven edges.
    A departure from the paper (whose edge weight is ``s_m + s_n``): a long constrained
    motion is less likely to be planned in time, and the counts alone do not say so before
    it fails. On ``simple`` 226 of 269 (grasp, IK pair) slides solve in 2 s: all 162
    shorter than 3 rad between their ends, 64 of 107 longer (median 6.3 rad for those that
    time out, 1.6 rad for those that solve); with ``length_cost = 0`` the first plan's
    slide was one that times out for 6 of 10 seeds (informed initialisation; 3 of 10
    uniform: informed initialisation's ~10² seeds differ between candidate paths by a
    count or so, as a coin would), with 0.1 for 1 of 10 (0 of 10 uniform).
    ``failure_cost``: score added (similarity-weighted) at every node of a failed task's
    section, in the same units: a departure from the paper, whose MTG score has no failure
    term — a failed task's invalid samples are mostly arm-vs-scene hits, which go to
    ``C_robot`` (shared by every manifold) and so penalise every grasp through those
    components alike; without it ``mtg-repmap`` proposed the same failing drag of the hard
    ``sequential`` loop after loop (seed 1: drag[2] 7 times in a row)."""

    v_minus: float = V_MINUS
    v_plus: float = V_PLUS
    hop_cost: float = 1e-3
    task_cost: float = 10.0
    failure_cost: float = 100.0
    length_cost: float = 0.1

    def __post_init__(self) -> None:
        if not (np.isfinite(self.length_cost) and self.length_cost >= 0.0):
            raise ValueError("length_cost must be a non-negative number")


@dataclass(frozen=True)
class MDPRepMapOptions:
    """``gamma``: discount per edge (SPEC: 0.99); ``goal_reward``: ``V(goal)`` (SPEC: 100);
    ``regrasp_probability``: success probability of an inter-manifold edge, i.e. of one
    more task in the sequence (the authors' code: 0.5; 0.9 here, a departure: an
    intersection is a configuration checked valid in both manifolds when the problem is
    built, and the risk of the tasks on either side is already in their intra edges; at 0.5
    one re-grasp cost as much as two failure halvings, and on the hard ``crossing`` the
    planner kept proposing two-slide plans whose first slide failed, 21 of 27 plans in one
    traced run; seeds 10-19, 60 s each on 2 workers: 7/10 solved, median 22.5 loops at 0.5,
    9/10 and 9 loops at 0.9, against ``mtg-repmap``'s 5/5 and 10 on seeds 10-14; the
    re-grasps in place that cheap re-grasps invite are removed by
    :meth:`RepMapGraph.without_null_sections`); ``failure_weight``: halvings of an
    edge's probability per (similarity-weighted) failed task at each of its two nodes;
    ``failed_valid_weight``: what one valid sample of a failed task counts in ``s⁻`` (it
    never counts in ``s⁺``; see :func:`mdp_node_scores`); ``end_failure_weight``:
    halvings, per similarity-weighted failed task, of the probability of the intersections
    at a failed task's two end placements for grasps like its own (a departure from the
    paper, see :class:`MDPRepMapPlanner`); ``length_decay``: an intra-manifold edge's
    probability is also multiplied by ``exp(−length_decay · length)`` (length in rad, the
    joint-space distance between its components' means; not on proven edges): each
    radian of constrained motion is a risk (a departure, measured under
    :class:`MTGRepMapOptions` ``length_cost``; 0.1: 0.905 per radian; first plans of
    ``simple`` with a slide that times out: 6 of 10 seeds at 0, 1 of 10 at 0.1);
    ``prior``: the count → probability formula,
    :class:`~folifarm.coordinator.repmap_scores.ProbabilityPrior` (default ``PAPER``; the
    alternatives, which stop informed initialisation's collision seeds from *raising* the
    probability of the edges they reach, measured no better)."""

    gamma: float = 0.99
    goal_reward: float = 100.0
    regrasp_probability: float = 0.9
    failure_weight: float = 1.0
    failed_valid_weight: float = 0.0
    end_failure_weight: float = 3.0
    prior: ProbabilityPrior = ProbabilityPrior.PAPER
    length_decay: float = 0.1

    def __post_init__(self) -> None:
        if not (np.isfinite(self.length_decay) and self.length_decay >= 0.0):
            raise ValueError("length_decay must be a non-negative number")
        if not isinstance(self.prior, ProbabilityPrior):
            raise ValueError(f"prior must be one of {[p.value for p in ProbabilityPrior]}")
        if not (np.isfinite(self.end_failure_weight) and self.end_failure_weight >= 0.0):
            raise ValueError("end_failure_weight must be a non-negative number")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError("gamma must be in (0, 1)")
        if not 0.0 < self.regrasp_probability <= 1.0:
            raise ValueError("regrasp_probability must be in (0, 1]")


class _RepMapPlanner:
    name = ""

    def __init__(self, repmap: FoliatedRepMap, seed: int | None = None,
                 tie_scale: float = 0.0) -> None:
        self.repmap = repmap
        self.graph = RepMapGraph(repmap)
        #: per-edge tie-breaks added to the search costs (``None``: ties by edge order)
        self._ties = tie_breaks(len(self.graph.edges), seed, tie_scale)
        #: the last round's node path (start … goal): it bounds the next search
        self._path: list[int] | None = None
        #: failed tasks through each node, per foliation ``[n_coparams, K]`` (experience
        #: files keep it)
        self.c_fail = tuple(np.zeros_like(c, dtype=float) for c in repmap.c_valid)
        #: valid samples streamed by failed tasks, per node ``[n_coparams, K]`` (also in
        #: ``repmap.c_valid``; ``mdp-repmap`` counts them as failure evidence; experience
        #: files keep it)
        self.c_fail_valid = tuple(np.zeros_like(c, dtype=float) for c in repmap.c_valid)
        #: valid samples per component of each task in flight (by task key), until its
        #: outcome (:meth:`update`) says whether they were evidence of success or failure
        self._valid_of: dict[tuple | str, NDArray[np.int64]] = {}

    def observe(self, task: Task, samples: NDArray[np.float64], tags: NDArray[np.uint8],
                job: str | None = None) -> None:
        """Count a batch of tagged samples planned in ``task``'s manifold (SPEC §5), and
        hold the valid samples per component until the outcome of the job that streamed
        them (``job``: its id; ``None``: the task's key) is known."""
        if not len(tags):
            return
        comps = self.repmap.add_feedback(task.manifold, samples, tags)
        valid = comps[np.asarray(tags).reshape(-1) == SampleTag.VALID]
        if len(valid):
            self._hold_valid(task, job,
                             np.bincount(valid, minlength=self.repmap.n_components))

    def observe_counts(self, task: Task, counts: NDArray[np.int64],
                       job: str | None = None) -> None:
        """The same as :meth:`observe`, for samples a worker already classified and counted
        (``counts[j, t]``, ``[K, n_tags]``, :mod:`folifarm.shared.components`)."""
        self.repmap.add_tag_counts(task.manifold, counts)
        valid = np.asarray(counts, dtype=np.int64)[:, SampleTag.VALID]
        if valid.any():
            self._hold_valid(task, job, valid.copy())

    def _hold_valid(self, task: Task, job: str | None, valid: NDArray[np.int64]) -> None:
        """Add ``valid`` (valid samples per component, ``[K]``) to what ``job`` streamed so
        far, until :meth:`update` says whether it was evidence of success or failure (or
        :meth:`abandon` that it never will)."""
        key = task.key if job is None else job
        prev = self._valid_of.get(key)
        self._valid_of[key] = valid if prev is None else prev + valid

    def abandon(self, task: Task, job: str | None = None) -> None:
        """The job ``job`` of ``task`` ended with no outcome (not run, could not run,
        cancelled on purpose): forget its held valid samples (they stay in ``s⁺``).

        Held evidence lives until its own job's outcome: :meth:`plan` never clears it, so
        a job still running across a re-plan (speculative dispatch) that then fails moves
        its valid samples to :attr:`c_fail_valid` (issue 25), and a cancelled job still
        streaming never merges with a relaunch of its task."""
        self._valid_of.pop(task.key if job is None else job, None)

    def update(self, task: Task, feedback: TaskFeedback) -> None:
        """Counts come through :meth:`observe`; a solved task's section becomes proven
        (:meth:`proven_edges`) until a task through it fails; a failed task counts one
        failure at every node of its section (:attr:`c_fail`; each planner turns it into a
        cost on every edge at those nodes, the intersection edges included: a task whose two
        ends lie in one component has a one-node section and crosses no intra-manifold
        edge, so with the failure on intra edges only it was invisible, and ``mdp-repmap``
        proposed one such slide of the hard ``crossing`` 25 times in a 60 s run), and the
        next round crosses the task's node pairs through their other
        intersections, if any. The valid samples a failed task streamed (wherever they
        lie, not only in its section) go to :attr:`c_fail_valid`."""
        m = task.manifold
        valid = self._valid_of.pop(task.key if feedback.job is None else feedback.job, None)
        if not feedback.solved and valid is not None:
            self.c_fail_valid[m.foliation][m.coparam] += valid
        if not feedback.solved and len(task.components):
            self.c_fail[m.foliation][m.coparam, np.unique(task.components)] += 1.0
        if feedback.solved:
            if len(task.components):
                self.repmap.add_solved(task.manifold, task.components)
            return
        if len(task.components):
            self.repmap.clear_solved(task.manifold, task.components)
        for end in (task.start, task.goal):
            if end.kind is EndKind.INTERSECTION:
                self.graph.rotate(end.index)

    def proven_edges(self) -> NDArray[np.bool_] | None:
        """Intra-manifold edges between two nodes of one manifold that a solved task passed
        through and no failed task since (``None``: none): motion planning found a path
        there, whatever else was counted nearby, so they cost no more than an untouched
        edge (MTG) / succeed (MDP). Without this a route that worked looks *worse* than an
        untried one (MTG charges ``v⁻`` per valid sample), and experience loaded from an
        earlier run steers away from its plan; clearing on failure keeps a route that
        worked once by chance from being proposed for ever."""
        solved = self.repmap.solved_nodes()
        if not solved.any():
            return None
        g = self.graph
        proven = g.pair_sums(solved.astype(float)) > 1.5
        proven[g.n_intra:] = False
        return proven

    def _manifold_evidence(self) -> NDArray[np.bool_]:
        """Flat ``[n_nodes]``: nodes whose own manifold counted an object collision, a
        constraint violation or a failed task there (arm-vs-scene hits, shared by every
        manifold, are not manifold-specific): what justifies a detour through another
        manifold (:meth:`RepMapGraph.without_null_sections`)."""
        r = self.repmap
        return self._flat([(r.c_obj[i] + r.c_const[i] + self.c_fail[i]) > 0
                           for i in range(r.n_foliations)]).astype(bool)

    @property
    def last_path(self) -> list[int] | None:
        """Graph nodes of the last :meth:`plan`'s path, start to goal (a copy; ``None``
        before the first): speculative dispatch deviates from it."""
        return None if self._path is None else list(self._path)

    def _flat(self, per_foliation: list[NDArray[np.float64]]) -> NDArray[np.float64]:
        return np.concatenate([a.reshape(-1) for a in per_foliation])


class MTGRepMapPlanner(_RepMapPlanner):
    """``mtg-repmap``: Dijkstra over similarity-weighted count scores."""

    name = "mtg-repmap"

    def __init__(self, repmap: FoliatedRepMap, options: MTGRepMapOptions = MTGRepMapOptions(),
                 seed: int | None = None) -> None:
        """``seed``: breaks ties between equal-weight paths at random (``None``: by edge
        order); see :func:`~folifarm.coordinator.tasks.tie_breaks`."""
        super().__init__(repmap, seed, 1e-3 * options.hop_cost)
        self.options = options

    def edge_weights(self) -> NDArray[np.float64]:
        r = self.repmap
        so = MTGScoreOptions(self.options.v_minus, self.options.v_plus)
        scores = self._flat([mtg_node_scores(r.similarity[i], r.c_valid[i], r.c_obj[i],
                                             r.c_const[i], r.c_robot, so)
                             for i in range(r.n_foliations)])
        fails = self._flat([similarity_sum(r.similarity[i], self.c_fail[i])
                            for i in range(r.n_foliations)])
        g = self.graph
        w = g.pair_sums(scores)
        w[g.n_intra:] = self.options.task_cost
        if fails.any():
            # every edge, intersection edges too: a task whose section is one node
            # crosses no intra edge of its manifold (see _RepMapPlanner.update)
            w += self.options.failure_cost * g.pair_sums(fails)
        if self.options.length_cost:
            w += self.options.length_cost * g.edge_length
        proven = self.proven_edges()
        if proven is not None:
            w[proven] = 0.0
        w += self.options.hop_cost
        if self._ties is not None:
            w += self._ties
        return w

    def plan(self) -> TaskSequence:
        start, goal = self.repmap.start_node, self.repmap.goal_node
        w = self.edge_weights()
        path, _ = self.graph.shortest_path(w, start, goal, self._path)
        self._path = self.graph.without_null_sections(path, w, self._manifold_evidence())
        return self.graph.sequence(self._path)

    def path_costs(self) -> NDArray[np.float64]:
        """The per-edge costs whose shortest path :meth:`plan` takes (:meth:`edge_weights`);
        speculative dispatch ranks alternative sequences by them."""
        return self.edge_weights()


class MDPRepMapPlanner(_RepMapPlanner):
    """``mdp-repmap``: the values of the count-based MDP, solved exactly (see module doc)."""

    name = "mdp-repmap"

    def __init__(self, repmap: FoliatedRepMap, options: MDPRepMapOptions = MDPRepMapOptions(),
                 seed: int | None = None) -> None:
        """``seed``: breaks ties between equal-cost paths at random (``None``: by edge
        order); see :func:`~folifarm.coordinator.tasks.tie_breaks`."""
        super().__init__(repmap, seed, -1e-4 * np.log(options.gamma))
        self.options = options
        #: ``V(n)`` of every node after the last :meth:`plan` (0: the goal is unreachable)
        self.values = np.zeros(repmap.n_nodes)
        # The failures of :attr:`c_fail`, similarity-weighted, halve (``failure_weight`` =
        # 1) the probability of the edges at their node — the baseline MDP's
        # ``p ← p (1 − S/2)`` (SPEC §5) on RepMap nodes. Without it the count ratio
        # ``(1 + s⁺)/(1 + s⁺ + s⁻)`` barely moves when a task fails (a time-out reports
        # mostly valid samples: it even rises), so the same failing route is proposed loop
        # after loop. A departure from the paper's formulas, which only count tags.
        # Likewise the valid samples a failed task streamed (:attr:`c_fail_valid`) are not
        # counted in ``s⁺`` (:func:`mdp_node_scores`): the halving only reaches the failed
        # section's nodes, while a timed-out search's valid samples cover much more of the
        # manifold (``simple``, slide[4]: 5 606 of 7 633 edges ended above the 0.5 prior),
        # and the planner kept proposing grasps next to the one that failed. Counting them
        # in ``s⁻`` too (``failed_valid_weight = 1``) was too strong: tens of thousands of
        # them outweigh every informed-initialisation seed, and the explored free space
        # looked worse than walls (crossing seed 0, sequential seed 2: 60 s time-outs in a
        # 3-seed bench); so by default a failed region is only as good as an untried one.
        # A failed task also halves (``end_failure_weight``) the probability of the
        # intersections at its two end placements for every grasp of its foliation,
        # weighted by the grasps' similarity to its own: on the redesigned ``crossing``
        # (issue 10 quick bench, 0/5 solved in 60 s) the slide start cell -> cells[6] was
        # proposed in 15 of 26 loops, with slide[85] 9 times and then with one similar
        # grasp after another, each through another section (the other IK solution of an
        # end, other components), while the valid samples of solved slides in similar
        # grasps (``s⁺ = S @ C_valid``) kept those sections near p = 1: the failure halving
        # reached only the nodes of the section that failed, and failures, unlike
        # successes, did not carry over to similar grasps. (A quarter of a failure at every
        # node of the failed manifold did not stop it: slide[89] was proposed 10 times.)
        self.end_failures = np.zeros(len(repmap.problem.intersections))
        its = repmap.problem.intersections
        self._it_place = np.array([[i.placement.foliation, i.placement.coparam] for i in its],
                                  dtype=np.int64).reshape(-1, 2)
        self._it_grasp = np.array([[i.grasp.foliation, i.grasp.coparam] for i in its],
                                  dtype=np.int64).reshape(-1, 2)

    def update(self, task: Task, feedback: TaskFeedback) -> None:
        """:meth:`_RepMapPlanner.update`, and a failed task's end intersections: see
        :attr:`end_failures` (the comment in ``__init__``)."""
        if not feedback.solved and self.options.end_failure_weight:
            S = self.repmap.similarity[task.manifold.foliation]
            for end in (task.start, task.goal):
                if end.kind is not EndKind.INTERSECTION:
                    continue
                p = self._it_place[end.index]
                mask = ((self._it_place[:, 0] == p[0]) & (self._it_place[:, 1] == p[1])
                        & (self._it_grasp[:, 0] == task.manifold.foliation))
                self.end_failures[mask] += S[task.manifold.coparam, self._it_grasp[mask, 1]]
        super().update(task, feedback)

    def _node_scores(self) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                    NDArray[np.float64]]:
        """Flat ``(s⁺, s⁻, f)`` of every node, ``f`` the similarity-weighted failures."""
        r = self.repmap
        sp, sm, sf = [], [], []
        for i in range(r.n_foliations):
            a, b = mdp_node_scores(r.similarity[i], r.c_valid[i], r.c_obj[i], r.c_const[i],
                                   r.c_robot, self.c_fail_valid[i],
                                   self.options.failed_valid_weight)
            sp.append(a)
            sm.append(b)
            sf.append(similarity_sum(r.similarity[i], self.c_fail[i]))
        return self._flat(sp), self._flat(sm), self._flat(sf)

    def edge_probabilities(self) -> NDArray[np.float64]:
        """Success probability of every undirected edge (intersection edges:
        ``regrasp_probability``)."""
        s_plus, s_minus, fails = self._node_scores()
        p = mdp_edge_probabilities(s_plus, s_minus, self.graph.edges, self.options.prior)
        p[self.graph.is_inter] = self.options.regrasp_probability
        p *= np.exp2(-self.options.failure_weight * self.graph.pair_sums(fails))
        p *= np.exp2(-self.options.end_failure_weight * self._end_failure_per_edge())
        if self.options.length_decay:
            p *= np.exp(-self.options.length_decay * self.graph.edge_length)
        proven = self.proven_edges()
        if proven is not None:
            p[proven] = 1.0
        return p

    def edge_costs(self) -> NDArray[np.float64]:
        """``−log(γ·p)`` of every undirected edge (> 0: every step costs at least ``−log γ``);
        the same numbers as ``-log(gamma * edge_probabilities())``, in fewer passes."""
        g, o = self.graph, self.options
        s_plus, s_minus, fails = self._node_scores()
        plus = g.pair_sums(s_plus)
        total = g.pair_sums(s_minus)
        total += plus
        untouched = total == 0.0
        total += prior_count(plus, o.prior)  # p = (1 + s⁺) / (a + s⁺ + s⁻)
        cost = np.log(total)
        cost -= np.log1p(plus)
        cost -= np.log(o.gamma)
        if o.prior is ProbabilityPrior.PAPER:
            cost[untouched] = -np.log(0.5 * o.gamma)  # SPEC: 0.5 where all four sums are 0
        cost[g.n_intra:] = -np.log(o.regrasp_probability * o.gamma)
        if fails.any():  # on intersection edges too (see _RepMapPlanner.update)
            cost += (o.failure_weight * np.log(2.0)) * g.pair_sums(fails)
        if self.end_failures.any():
            cost += (o.end_failure_weight * np.log(2.0)) * self._end_failure_per_edge()
        if o.length_decay:
            cost += o.length_decay * g.edge_length
        proven = self.proven_edges()
        if proven is not None:
            cost[proven] = -np.log(o.gamma)  # p = 1
        return cost

    def _end_failure_per_edge(self) -> NDArray[np.float64]:
        """:attr:`end_failures` on the graph's edges (an inter edge shared by several
        intersections takes the largest)."""
        out = np.zeros(len(self.graph.edges))
        np.maximum.at(out, self.graph.intersection_edge, self.end_failures)
        return out

    def plan(self) -> TaskSequence:
        """The greedy policy of the exact values: the shortest path to the goal under
        :meth:`edge_costs`, from one Dijkstra run rooted at the goal (the graph is
        symmetric; bounded by the last round's path, see
        :meth:`RepMapGraph.shortest_path`); ``V = goal_reward · exp(−distance)`` (0 for
        nodes beyond that bound)."""
        start, goal = self.repmap.start_node, self.repmap.goal_node
        hint = None if self._path is None else self._path[::-1]
        costs = self.edge_costs()
        if self._ties is not None:
            costs += self._ties
        path, dist = self.graph.shortest_path(costs, goal, start, hint)
        self.values = self.options.goal_reward * np.exp(-dist)  # exp(−inf) = 0
        self._path = self.graph.without_null_sections(path[::-1], costs,
                                                      self._manifold_evidence())
        return self.graph.sequence(self._path)

    def path_costs(self) -> NDArray[np.float64]:
        """The per-edge costs whose shortest path :meth:`plan` takes (:meth:`edge_costs`
        plus the seeded tie breaks); speculative dispatch ranks alternatives by them."""
        costs = self.edge_costs()
        return costs if self._ties is None else costs + self._ties
