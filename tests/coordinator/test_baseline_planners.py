"""The baseline task planners ``mtg`` and ``mdp`` over the intersections (SPEC §5,
"Baselines without the RepMap"), on a hand-made problem and on shipped problems.

Hand-made problem: placements P0 (start), P1, P2 (goal); grasps G0, G1, G2;
``S_P(P1, P2) = 0.5``, ``S_G(G0, G1) = 0.8``, every other off-diagonal similarity 0.
Intersections: I0 P0–G0, I1 P2–G0, I2 P0–G1, I3 P1–G1, I4 P1–G2, I5 P2–G2, so route A is
start →P0→ I0 →G0→ I1 →P2→ goal (3 tasks) and route B is
start →P0→ I2 →G1→ I3 →P1→ I4 →G2→ I5 →P2→ goal (5 tasks).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from folifarm.coordinator.baseline_graph import build_baseline_graph, check_sequence
from folifarm.coordinator.planner_mdp import MDPOptions, MDPPlanner
from folifarm.coordinator.planner_mtg import MTGOptions, MTGPlanner
from folifarm.coordinator.tasks import (
    End,
    EndKind,
    NoTaskSequenceError,
    Task,
    TaskFeedback,
    TaskPlanner,
    TaskSequence,
)
from folifarm.shared.errors import FolifarmError
from folifarm.shared.problem import (
    Endpoint,
    Foliation,
    FoliationKind,
    GraspConstraintSpec,
    Intersection,
    ManifoldRef,
    Problem,
)
from folifarm.shared.robot_presets import panda as panda_description
from folifarm.shared.scene import ManipulatedObject, Scene

PL, GR = 0, 1
P0, P1, P2 = (ManifoldRef(PL, i) for i in range(3))
G0, G1, G2 = (ManifoldRef(GR, i) for i in range(3))
S_P = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.5], [0.0, 0.5, 1.0]])
S_G = np.array([[1.0, 0.8, 0.0], [0.8, 1.0, 0.0], [0.0, 0.0, 1.0]])
PAIRS = [(P0, G0), (P2, G0), (P0, G1), (P1, G1), (P1, G2), (P2, G2)]

FAIL = TaskFeedback(False, np.zeros((0, 7)), np.zeros(0, np.uint8))
OK = TaskFeedback(True, np.zeros((0, 7)), np.zeros(0, np.uint8), np.zeros((2, 7)))


def _i(k: int) -> End:
    return End.intersection(k)


ROUTE_A = [(P0, End.start(), _i(0)), (G0, _i(0), _i(1)), (P2, _i(1), End.goal())]
ROUTE_B = [(P0, End.start(), _i(2)), (G1, _i(2), _i(3)), (P1, _i(3), _i(4)),
           (G2, _i(4), _i(5)), (P2, _i(5), End.goal())]


def make_problem(pairs=PAIRS, start: ManifoldRef = P0, goal: ManifoldRef = P2) -> Problem:
    """The hand-made problem (fake 7-D motions: pre-grasp k, grasp k + 0.5)."""
    eye = np.repeat(np.eye(4)[None], 3, axis=0)
    fols = (
        Foliation("places", FoliationKind.PLACEMENT, eye, S_P),
        Foliation("grasps", FoliationKind.GRASP, eye, S_G, constraint=GraspConstraintSpec()),
    )
    its = tuple(Intersection(p, g, np.stack([np.full(7, k * 0.1), np.full(7, k * 0.1 + 0.05)]))
                for k, (p, g) in enumerate(pairs))
    scene = Scene((), (), ManipulatedObject.cylinder("cup", 0.037, 0.106))
    return Problem(name="toy", robot=panda_description(), scene=scene, foliations=fols,
                   intersections=its,
                   start=Endpoint(start, np.zeros(7)), goal=Endpoint(goal, np.ones(7)))


def keys(seq: TaskSequence) -> list[tuple[ManifoldRef, End, End]]:
    return [t.key for t in seq.tasks]


def edge_of(planner, key) -> int:
    """The edge index of the task ``key`` (manifold, start End, goal End)."""
    g = planner.graph
    for e in range(g.n_edges):
        if g.task(e).key == key:
            return e
    raise KeyError(key)


def task_of(planner, key) -> Task:
    return planner.graph.task(edge_of(planner, key))


def independent_similarity(problem: Problem, t: Task, u: Task) -> float:
    """SPEC §5 edge similarity from the tasks' manifolds and ends alone (0 across shapes)."""

    def other(end: End, m: ManifoldRef) -> ManifoldRef | None:
        if end.kind is not EndKind.INTERSECTION:
            return None
        it = problem.intersections[end.index]
        return it.grasp if m == it.placement else it.placement

    trip_t = (t.manifold, other(t.start, t.manifold), other(t.goal, t.manifold))
    trip_u = (u.manifold, other(u.start, u.manifold), other(u.goal, u.manifold))
    S = 1.0
    for a, b in zip(trip_t, trip_u, strict=True):
        if (a is None) != (b is None):
            return 0.0
        if a is None:
            continue
        if a.foliation != b.foliation:
            return 0.0
        S *= problem.foliations[a.foliation].similarity[a.coparam, b.coparam]
    return S


# -- graph ------------------------------------------------------------------------------
def test_graph_structure() -> None:
    problem = make_problem()
    g = build_baseline_graph(problem)
    assert g.n_nodes == 2 * len(PAIRS) + 2
    tasks = [g.task(e) for e in range(g.n_edges)]
    # no task goes out and back through the same intersection
    assert all(not (t.start == t.goal and t.start.kind is EndKind.INTERSECTION) for t in tasks)
    starts = {t.key for t in tasks if t.start == End.start()}
    goals = {t.key for t in tasks if t.goal == End.goal()}
    assert starts == {(P0, End.start(), _i(0)), (P0, End.start(), _i(2))}
    assert goals == {(P2, _i(1), End.goal()), (P2, _i(5), End.goal())}
    # every task's ends lie in its manifold (intersection ends: one side is the manifold)
    for t in tasks:
        for end in (t.start, t.goal):
            if end.kind is EndKind.INTERSECTION:
                it = problem.intersections[end.index]
                assert t.manifold in (it.placement, it.grasp)
    # edge count: per manifold (#in) * (#out) minus the reversals
    deg = {m: sum(m in p for p in PAIRS) for m in (P0, P1, P2, G0, G1, G2)}
    expected = sum(d * d - d for d in deg.values()) + deg[P0] + deg[P2]
    assert g.n_edges == expected
    # edges sorted by (src, dst): the edge index is the CSR data position
    assert np.all(np.diff(g.edge_src) >= 0)
    adj = g.adjacency(np.arange(g.n_edges, dtype=float))
    assert adj[g.edge_src[5], g.edge_dst[5]] == 5.0
    assert np.array_equal(g.path_edges(np.array([g.edge_src[3], g.edge_dst[3]])), [3])


def test_similarity_vectorised_matches_spec() -> None:
    problem = make_problem()
    g = build_baseline_graph(problem)
    tasks = [g.task(e) for e in range(g.n_edges)]
    for e in range(g.n_edges):
        members, S = g.similar_edges(e)
        full = np.zeros(g.n_edges)
        full[members] = S
        expected = [independent_similarity(problem, tasks[e], u) for u in tasks]
        np.testing.assert_allclose(full, expected, err_msg=str(tasks[e]))
        assert full[e] == 1.0


def test_start_equals_goal_manifold_has_direct_edge() -> None:
    problem = make_problem(start=P0, goal=P0)
    for planner in (MTGPlanner(problem), MDPPlanner(problem)):
        seq = planner.plan()
        assert keys(seq) == [(P0, End.start(), End.goal())]
        check_sequence(problem, seq)


# -- MTG --------------------------------------------------------------------------------
def test_mtg_dijkstra_fewest_hops_then_failure_reroutes() -> None:
    problem = make_problem()
    mtg = MTGPlanner(problem)
    as_protocol: TaskPlanner = mtg
    assert as_protocol.name == "mtg" and MDPPlanner.name == "mdp"
    seq = mtg.plan()
    assert keys(seq) == ROUTE_A
    check_sequence(problem, seq)
    assert [t.handle for t in seq.tasks] == [edge_of(mtg, k) for k in ROUTE_A]

    before = mtg.weights.copy()
    mtg.update(seq.tasks[1], FAIL)  # G0 from I0 to I1 fails
    delta = mtg.weights - before
    a_mid, b_g1 = edge_of(mtg, ROUTE_A[1]), edge_of(mtg, ROUTE_B[1])
    assert delta[a_mid] == pytest.approx(1.0)
    assert delta[b_g1] == pytest.approx(0.8 * 1.0 * 0.5)  # S_G(G0,G1)·S_P(P0,P0)·S_P(P2,P1)
    others = np.ones(len(delta), bool)
    others[[a_mid, b_g1]] = False
    assert np.all(delta[others] == 0.0)  # dissimilar (G2) and start/goal edges untouched

    assert keys(mtg.plan()) == ROUTE_B  # 0.4 + 5ε < 1 + 3ε


def test_mtg_start_goal_edges_never_penalised() -> None:
    problem = make_problem()
    mtg = MTGPlanner(problem)
    seq = mtg.plan()
    mtg.update(seq.tasks[0], FAIL)
    mtg.update(seq.tasks[2], FAIL)
    assert np.all(mtg.weights == 0.0)
    for _ in range(3):
        mtg.update(seq.tasks[1], FAIL)
    terminal = mtg.graph.edge_terminal
    assert np.all(mtg.weights[terminal] == 0.0)
    assert np.all(mtg.weights[~terminal] >= 0.0) and mtg.weights.max() == pytest.approx(3.0)

    # opt-in: a failed start edge penalises the start edges of its shape
    mtg2 = MTGPlanner(problem, MTGOptions(penalise_start_goal=True))
    mtg2.update(seq.tasks[0], FAIL)
    e0 = edge_of(mtg2, ROUTE_A[0])
    e_alt = edge_of(mtg2, ROUTE_B[0])
    assert mtg2.weights[e0] == pytest.approx(1.0)
    assert mtg2.weights[e_alt] == pytest.approx(0.8)  # S_P(P0,P0)·S_G(G0,G1)
    assert mtg2.weights.sum() == pytest.approx(1.8)


def test_mtg_success_caching_semantics() -> None:
    problem = make_problem()
    mtg = MTGPlanner(problem)
    seq = mtg.plan()
    for t in seq.tasks:
        mtg.update(t, OK)
    handles = [t.handle for t in seq.tasks]
    expected = np.zeros(mtg.graph.n_edges)
    expected[handles] = 0.01
    np.testing.assert_allclose(mtg.weights, expected)  # exactly +0.01, nothing else moves
    # SPEC's +0.01 outweighs the hop constant: an untried route (B, 5 hops at 0) now beats
    # the solved one (A, 3 × 0.01); solved tasks are only replanned when nothing cheaper is
    # left, and then keep their keys so the loop's path cache hits
    assert keys(mtg.plan()) == ROUTE_B

    single = make_problem(pairs=PAIRS[:2])  # route A only
    mtg = MTGPlanner(single)
    seq = mtg.plan()
    mtg.update(seq.tasks[0], OK)
    mtg.update(seq.tasks[1], FAIL)
    again = mtg.plan()
    assert keys(again) == keys(seq) == ROUTE_A
    assert [t.handle for t in again.tasks] == [t.handle for t in seq.tasks]
    assert mtg.weights[seq.tasks[0].handle] == pytest.approx(0.01)
    assert mtg.weights[seq.tasks[1].handle] == pytest.approx(1.0)


def test_mtg_no_plan_and_bad_task() -> None:
    problem = make_problem(pairs=[(P0, G0), (P0, G0), (P1, G1)])  # goal P2 unreachable
    mtg = MTGPlanner(problem)
    with pytest.raises(NoTaskSequenceError):
        mtg.plan()
    with pytest.raises(FolifarmError):
        mtg.update(Task(P0, End.start(), _i(0), handle=10**6), FAIL)
    good = mtg.graph.task(0)
    with pytest.raises(FolifarmError):
        mtg.update(Task(G2, good.start, good.goal, handle=0), FAIL)


def test_options_are_frozen_and_validated() -> None:
    with pytest.raises(AttributeError):
        MTGOptions().hop_epsilon = 1.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        MDPOptions().gamma = 0.5  # type: ignore[misc]
    with pytest.raises(ValueError):
        MTGOptions(hop_epsilon=0.0)
    with pytest.raises(ValueError):
        MDPOptions(gamma=0.0)
    o = MDPOptions()
    assert (o.gamma, o.sweeps, o.tolerance, o.goal_reward, o.dead_end) == (0.9, 100, 0.01,
                                                                           100.0, -1.0)
    assert MTGOptions().success_increment == 0.01


# -- MDP --------------------------------------------------------------------------------
def _reference_values(planner: MDPPlanner, sweeps: int = 2000) -> np.ndarray:
    """Plain-loop value iteration to convergence (for comparison)."""
    g, o = planner.graph, planner.options
    V = np.zeros(g.n_nodes)
    V[g.goal_node] = o.goal_reward
    for _ in range(sweeps):
        new = V.copy()
        for n in range(g.n_nodes):
            if n == g.goal_node:
                continue
            out = range(g.indptr[n], g.indptr[n + 1])
            if len(out) == 0:
                new[n] = o.dead_end
            else:
                new[n] = o.gamma * (max(planner.probabilities[e] * (1 + V[g.edge_dst[e]])
                                        for e in out) - 1)
        V = new
    return V


def test_mdp_value_iteration_and_policy() -> None:
    problem = make_problem()
    mdp = MDPPlanner(problem)
    seq = mdp.plan()
    assert keys(seq) == ROUTE_A
    check_sequence(problem, seq)
    g = mdp.graph
    # hand-computed: V(I1 G0→P2) = 0.9·(0.5·101 − 1) = 44.55; V(I0 P0→G0) = 0.9·(0.5·45.55 − 1)
    n_i1 = int(g.edge_src[edge_of(mdp, ROUTE_A[2])])
    n_i0 = int(g.edge_src[edge_of(mdp, ROUTE_A[1])])
    assert mdp.values[n_i1] == pytest.approx(44.55, abs=0.05)
    assert mdp.values[n_i0] == pytest.approx(0.9 * (0.5 * 45.55 - 1), abs=0.05)
    np.testing.assert_allclose(mdp.values, _reference_values(mdp), atol=0.1)


def test_mdp_failure_lowers_similar_and_reroutes() -> None:
    problem = make_problem()
    mdp = MDPPlanner(problem)
    seq = mdp.plan()
    before = mdp.probabilities.copy()
    mdp.update(seq.tasks[1], FAIL)
    a_mid, b_g1 = edge_of(mdp, ROUTE_A[1]), edge_of(mdp, ROUTE_B[1])
    p = mdp.probabilities
    assert p[a_mid] == pytest.approx(0.5 * (1 - 1.0 / 2))
    assert p[b_g1] == pytest.approx(0.5 * (1 - 0.4 / 2))
    others = np.ones(len(p), bool)
    others[[a_mid, b_g1]] = False
    assert np.array_equal(p[others], before[others])
    # repeated failures of route A's grasp task eventually move the policy to route B
    for _ in range(10):
        if keys(mdp.plan()) == ROUTE_B:
            break
        mdp.update(task_of(mdp, ROUTE_A[1]), FAIL)
    assert keys(mdp.plan()) == ROUTE_B
    np.testing.assert_allclose(mdp.values, _reference_values(mdp), atol=0.1)


def test_mdp_success_raises_similar_and_sets_one() -> None:
    problem = make_problem()
    mdp = MDPPlanner(problem)
    before = mdp.probabilities.copy()
    mdp.update(task_of(mdp, ROUTE_B[1]), OK)  # G1 from I2 to I3 solved
    p = mdp.probabilities
    b_g1, a_mid = edge_of(mdp, ROUTE_B[1]), edge_of(mdp, ROUTE_A[1])
    assert p[b_g1] == 1.0
    assert p[a_mid] == pytest.approx(0.5 + 0.4 * 0.5 / 2)
    others = np.ones(len(p), bool)
    others[[a_mid, b_g1]] = False
    assert np.array_equal(p[others], before[others])
    # start/goal edges: no similarity update; a solved one gets p = 1
    mdp.update(task_of(mdp, ROUTE_A[1]), FAIL)
    mdp.update(task_of(mdp, ROUTE_A[0]), FAIL)
    e0 = edge_of(mdp, ROUTE_A[0])
    assert np.all(mdp.probabilities[mdp.graph.edge_terminal] == 0.5)
    mdp.update(task_of(mdp, ROUTE_A[0]), OK)
    assert mdp.probabilities[e0] == 1.0
    assert np.sum(mdp.probabilities[mdp.graph.edge_terminal] != 0.5) == 1


def test_mdp_loop_means_no_plan() -> None:
    # P0 and G0 joined twice, goal P2 unreachable: the greedy policy circles P0 ⇄ G0
    problem = make_problem(pairs=[(P0, G0), (P0, G0)])
    mdp = MDPPlanner(problem)
    with pytest.raises(NoTaskSequenceError):
        mdp.plan()
    # warm start: a second call converges at once
    with pytest.raises(NoTaskSequenceError):
        mdp.plan()
    assert mdp.last_sweeps == 1


def test_deterministic() -> None:
    problem = make_problem()
    runs = []
    for _ in range(2):
        mtg, mdp = MTGPlanner(problem), MDPPlanner(problem)
        out = []
        for _ in range(4):
            for pl in (mtg, mdp):
                seq = pl.plan()
                out.append(keys(seq))
                pl.update(seq.tasks[len(seq) // 2], FAIL)
        runs.append(out)
    assert runs[0] == runs[1]


# -- shipped problems -------------------------------------------------------------------
def _rounds(problem: Problem, planner, n: int = 15) -> list[float]:
    """Plan, then feed back success for every task but one failing task per round (the
    middle one); returns per-round plan+update seconds."""
    seconds = []
    for _ in range(n):
        t0 = time.perf_counter()
        try:
            seq = planner.plan()
        except NoTaskSequenceError:
            seconds.append(time.perf_counter() - t0)
            continue
        check_sequence(problem, seq)
        k = len(seq) // 2
        for i, task in enumerate(seq.tasks[:k + 1]):
            planner.update(task, FAIL if i == k else OK)
        seconds.append(time.perf_counter() - t0)
    return seconds


@pytest.mark.parametrize("name", ["simple", pytest.param("crossing", marks=[
    pytest.mark.slow, pytest.mark.timeout(900)])])  # crossing: the benchmark's size, timed
def test_shipped_problem_smoke(name: str, built_problems, capsys) -> None:
    problem: Problem = built_problems(name)
    for cls in (MTGPlanner, MDPPlanner):
        t0 = time.perf_counter()
        planner = cls(problem)
        build = time.perf_counter() - t0
        seq = planner.plan()
        check_sequence(problem, seq)
        assert seq.tasks[0].start == End.start()
        assert seq.tasks[0].manifold == problem.start.manifold
        assert seq.tasks[-1].goal == End.goal()
        assert seq.tasks[-1].manifold == problem.goal.manifold
        for t, u in zip(seq.tasks[:-1], seq.tasks[1:], strict=True):
            assert t.goal == u.start and t.goal.kind is EndKind.INTERSECTION
            it = problem.intersections[t.goal.index]
            assert {t.manifold, u.manifold} == {it.placement, it.grasp}
            # the ends' configurations exist in the tasks' manifolds
            assert t.goal.configuration(problem, t.manifold).shape == (7,)
            assert u.start.configuration(problem, u.manifold).shape == (7,)
        sec = np.array(_rounds(problem, planner))
        with capsys.disabled():
            print(f"\n[{name}] {cls.name}: {planner.graph.n_edges} edges, build {build:.3f} s, "
                  f"plan+update per round median {np.median(sec) * 1e3:.1f} ms, "
                  f"max {sec.max() * 1e3:.1f} ms")
