"""RepMap task planners on a hand-made roadmap and problem: sequences, feedback, informed
initialisation (SPEC §5, §7)."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.coordinator.foliated_repmap import FoliatedRepMap
from folifarm.coordinator.informed_init import InformedInitOptions, informed_init
from folifarm.coordinator.planner_repmap import (
    MDPRepMapOptions,
    MDPRepMapPlanner,
    MTGRepMapPlanner,
)
from folifarm.coordinator.repmap_scores import ProbabilityPrior
from folifarm.coordinator.roadmap import Roadmap, RoadmapMetadata
from folifarm.coordinator.roadmap_gmm import GaussianComponents, precision_cholesky_of
from folifarm.coordinator.roadmap_graph import ComponentGraph
from folifarm.coordinator.tasks import End, EndKind, TaskFeedback
from folifarm.shared.problem import (
    Endpoint,
    Foliation,
    FoliationKind,
    GraspConstraintSpec,
    Intersection,
    ManifoldRef,
    Problem,
)
from folifarm.shared.robot import home_configuration, load_panda
from folifarm.shared.robot_presets import panda as panda_preset
from folifarm.shared.scene import scene_from_dict
from folifarm.shared.similarity import similarity_matrix
from folifarm.shared.tags import SampleTag
from folifarm.shared.transforms import make_pose

# six components on a line in joint 1 (rad), chained 0-1-2-3-4-5, plus a shortcut 0-5
MEANS = np.stack([home_configuration() + np.eye(7)[0] * (0.4 * k - 1.0) for k in range(6)])
EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]], dtype=np.int32)


def tiny_roadmap(edges: np.ndarray = EDGES) -> Roadmap:
    K, d = len(MEANS), 7
    cov = np.stack([np.eye(d) * 0.01] * K)
    P = precision_cholesky_of(cov)
    comps = GaussianComponents(MEANS.copy(), cov, P, np.full(K, 1 / K),
                               np.sum(np.log(np.diagonal(P, axis1=1, axis2=2)), axis=1),
                               np.zeros(K))
    graph = ComponentGraph(K, edges.astype(np.int32), np.ones(len(edges), np.int32))
    robot = load_panda()
    meta = RoadmapMetadata("panda", tuple(robot.joint_names), tuple(robot.lower),
                           tuple(robot.upper), 1, K, 0, 0, 1, K, K, True, 1, {})
    return Roadmap(comps, graph, np.arange(K), np.array([0, K]), meta)


def grasp(yaw: float) -> np.ndarray:
    return make_pose((0.0, 0.0, 0.05), np.array([[np.cos(yaw), -np.sin(yaw), 0],
                                                  [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]))


def problem(scene_raw: dict | None = None) -> Problem:
    """Start placement P0 → grasps G0 (similar to G1), G1, G2 (dissimilar) → goal P1.
    Every grasp meets both placements at component 0 (start side) and 5 (goal side)."""
    P = [np.stack([make_pose((0.5, -0.2, 0.0))]), np.stack([make_pose((0.5, 0.2, 0.0))])]
    G = np.stack([grasp(0.0), grasp(0.1), grasp(3.0)])
    fols = (Foliation("start", FoliationKind.PLACEMENT, P[0], similarity_matrix(P[0])),
            Foliation("grasps", FoliationKind.GRASP, G, similarity_matrix(G),
                      GraspConstraintSpec(0.1)),
            Foliation("goal", FoliationKind.PLACEMENT, P[1], similarity_matrix(P[1])))
    its = []
    for g in range(3):
        its.append(Intersection(ManifoldRef(0, 0), ManifoldRef(1, g), MEANS[[1, 1]]))
        its.append(Intersection(ManifoldRef(2, 0), ManifoldRef(1, g), MEANS[[4, 4]]))
    raw = scene_raw or {"obstacles": [], "supports": [],
                        "object": {"radius": 0.035, "height": 0.1}}
    return Problem("tiny", panda_preset(), scene_from_dict(raw), fols, tuple(its),
                   Endpoint(ManifoldRef(0, 0), MEANS[0]), Endpoint(ManifoldRef(2, 0), MEANS[5]),
                   cache_key="tiny")


def check_sequence(seq, prob: Problem) -> None:
    assert seq.tasks[0].start == End.start() and seq.tasks[0].manifold == prob.start.manifold
    assert seq.tasks[-1].goal == End.goal() and seq.tasks[-1].manifold == prob.goal.manifold
    for a, b in zip(seq.tasks, seq.tasks[1:], strict=False):
        assert a.goal == b.start and a.goal.kind is EndKind.INTERSECTION
        it = prob.intersections[a.goal.index]
        assert {a.manifold, b.manifold} == {it.placement, it.grasp}


def intra_value(planner, values: np.ndarray, grasp_index: int, j1: int, j2: int) -> float:
    """``values`` (per undirected edge) of the edge between components ``j1`` and ``j2``
    in the grasp manifold ``grasps[grasp_index]``."""
    rm = planner.repmap
    a, b = sorted((int(rm.node_id(1, grasp_index, j1)), int(rm.node_id(1, grasp_index, j2))))
    hit = np.flatnonzero((planner.graph.edges[:, 0] == a) & (planner.graph.edges[:, 1] == b))
    assert len(hit) == 1
    return float(values[hit[0]])


@pytest.mark.parametrize("cls", [MTGRepMapPlanner, MDPRepMapPlanner])
def test_sequence_crosses_start_grasp_goal(cls) -> None:
    prob = problem()
    planner = cls(FoliatedRepMap(prob, tiny_roadmap()))
    seq = planner.plan()
    check_sequence(seq, prob)
    assert [t.manifold.foliation for t in seq.tasks] == [0, 1, 2]
    # the start task moves from component 0 to the intersection's component 1
    np.testing.assert_array_equal(seq.tasks[0].components, [0, 1])
    np.testing.assert_array_equal(seq.tasks[1].components, [1, 2, 3, 4])
    np.testing.assert_array_equal(seq.tasks[2].components, [4, 5])


def test_dijkstra_prefers_the_shortcut_edge() -> None:
    prob = problem()
    rm = tiny_roadmap(np.vstack([EDGES, [[1, 4]]]))
    seq = MTGRepMapPlanner(FoliatedRepMap(prob, rm)).plan()
    np.testing.assert_array_equal(seq.tasks[1].components, [1, 4])


def _fail(planner, seq, tag: SampleTag, n: int = 50) -> None:
    """Report a failure of the sequence's grasp task, moved to grasp 0."""
    from dataclasses import replace

    task = replace(seq.tasks[1], manifold=ManifoldRef(1, 0))
    q = np.repeat(MEANS[[2]], n, axis=0)
    planner.observe(task, q, np.full(n, tag, np.uint8))
    planner.update(task, TaskFeedback(False, q, np.full(n, tag, np.uint8)))


def test_failure_moves_mtg_to_a_dissimilar_grasp() -> None:
    prob = problem()
    planner = MTGRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    seq = planner.plan()
    g0 = 0
    w_before = planner.edge_weights().copy()
    _fail(planner, seq, SampleTag.OBJECT_COLLISION)
    w_after = planner.edge_weights()

    def w(weights, g: int) -> float:
        return intra_value(planner, weights, g, 2, 3)

    assert w(w_after, g0) > w(w_after, 1) > w(w_before, 1)
    assert w(w_after, 2) == pytest.approx(w(w_before, 2))
    seq2 = planner.plan()
    assert seq2.tasks[1].manifold.coparam == 2  # the dissimilar grasp


def test_failure_lowers_mdp_probabilities_of_similar_manifolds_only() -> None:
    prob = problem()
    # length_decay 0: the counts' probabilities alone (untouched: exactly 0.5)
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()),
                               MDPRepMapOptions(length_decay=0.0))
    seq = planner.plan()
    g0 = 0
    p0 = planner.edge_probabilities().copy()
    _fail(planner, seq, SampleTag.CONSTRAINT_VIOLATION)
    p1 = planner.edge_probabilities()

    def p(probs, g: int) -> float:
        return intra_value(planner, probs, g, 2, 3)

    assert p(p1, g0) < p(p0, g0) == 0.5
    assert p(p1, 1 - g0) < 0.5
    assert p(p1, 2) == 0.5
    assert planner.plan().tasks[1].manifold.coparam == 2


def test_robot_collisions_are_shared_by_every_manifold() -> None:
    prob = problem()
    planner = MTGRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    seq = planner.plan()
    task = seq.tasks[1]
    planner.observe(task, MEANS[[3]], np.array([SampleTag.ROBOT_ENV_COLLISION], np.uint8))
    assert planner.repmap.c_robot[3] == 1
    assert all(c.sum() == 0 for c in planner.repmap.c_obj)


def test_informed_init_penalises_a_component_inside_an_obstacle() -> None:
    robot = load_panda()
    # a box around the hand at component 2's mean
    X = robot.fk(MEANS[2])
    raw = {"obstacles": [{"name": "box", "box": [0.08, 0.08, 0.08], "xyz": X[:3, 3].tolist()}],
           "supports": [], "object": {"radius": 0.035, "height": 0.1}}
    prob = problem(raw)
    repmap = FoliatedRepMap(prob, tiny_roadmap())
    report = informed_init(repmap, InformedInitOptions(samples_per_component=6))
    assert report.robot_hits > 0
    assert repmap.c_robot[2] > 0
    assert repmap.c_robot[0] == 0 and repmap.c_robot[5] == 0
    planner = MTGRepMapPlanner(repmap)
    w = planner.edge_weights()
    inside = intra_value(planner, w, 0, 1, 2)
    outside = intra_value(planner, w, 0, 4, 5)
    assert inside > outside


def test_mdp_failure_with_valid_samples_still_lowers_the_probability() -> None:
    """A timed-out task reports mostly valid samples; it must not look better afterwards."""
    prob = problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    seq = planner.plan()
    task = seq.tasks[1]
    g = task.manifold.coparam
    q = np.repeat(MEANS[[2, 3]], 100, axis=0)
    tags = np.zeros(len(q), np.uint8)
    planner.observe(task, q, tags)
    planner.update(task, TaskFeedback(False, q, tags))
    p = planner.edge_probabilities()
    assert intra_value(planner, p, g, 2, 3) < 0.5
    assert planner.plan().tasks[1].manifold.coparam != g


# -- mdp-repmap: no loops, no detours (issue 10) -------------------------------------------
LONG_K = 14
LONG_MEANS = np.stack([home_configuration() + np.eye(7)[0] * (0.2 * k - 1.3)
                       for k in range(LONG_K)])


def long_problem(also_meet_p0_at: tuple[int, ...] = ()) -> tuple[Problem, Roadmap]:
    """A 14-component chain roadmap; start P0 at component 0, the grasps meet P0 at
    component 1 (and ``also_meet_p0_at``) and the goal placement P1 at component 12, goal
    at 13: 12 uncertain intra-manifold hops (p = ½ each) between start and goal."""
    K, d = LONG_K, 7
    cov = np.stack([np.eye(d) * 0.005] * K)
    P = precision_cholesky_of(cov)
    comps = GaussianComponents(LONG_MEANS.copy(), cov, P, np.full(K, 1 / K),
                               np.sum(np.log(np.diagonal(P, axis1=1, axis2=2)), axis=1),
                               np.zeros(K))
    edges = np.stack([np.arange(K - 1), np.arange(1, K)], axis=1).astype(np.int32)
    graph = ComponentGraph(K, edges, np.ones(len(edges), np.int32))
    robot = load_panda()
    meta = RoadmapMetadata("panda", tuple(robot.joint_names), tuple(robot.lower),
                           tuple(robot.upper), 1, K, 0, 0, 1, K, K, True, 1, {})
    roadmap = Roadmap(comps, graph, np.arange(K), np.array([0, K]), meta)
    base = problem()
    its = []
    for g in range(3):
        its.append(Intersection(ManifoldRef(0, 0), ManifoldRef(1, g), LONG_MEANS[[1, 1]]))
        its.append(Intersection(ManifoldRef(2, 0), ManifoldRef(1, g), LONG_MEANS[[K - 2] * 2]))
        its += [Intersection(ManifoldRef(0, 0), ManifoldRef(1, g), LONG_MEANS[[j, j]])
                for j in also_meet_p0_at]
    prob = Problem("long", panda_preset(), base.scene, base.foliations, tuple(its),
                   Endpoint(ManifoldRef(0, 0), LONG_MEANS[0]),
                   Endpoint(ManifoldRef(2, 0), LONG_MEANS[K - 1]), cache_key="long")
    return prob, roadmap


def spec_greedy_path(planner: MDPRepMapPlanner) -> list[int]:
    """SPEC §5's backup ``V = γ (max p (1 + V) − 1)`` (intersection edges p = 1), iterated
    to convergence, and its greedy policy from the start until a node repeats."""
    g, r = planner.graph, planner.repmap
    p = planner.edge_probabilities()
    p[g.is_inter] = 1.0
    p_entry = p[g.entry_edge]
    starts = g.indptr[:-1]
    V = np.zeros(g.n_nodes)
    for _ in range(5000):
        new = 0.99 * (np.maximum.reduceat(p_entry * (1.0 + V[g.indices]), starts) - 1.0)
        new[r.goal_node] = 100.0
        V = new
    q = p_entry * (1.0 + V[g.indices])
    path = [r.start_node]
    while path[-1] != r.goal_node and path.count(path[-1]) == 1:
        lo, hi = g.indptr[path[-1]], g.indptr[path[-1] + 1]
        path.append(int(g.indices[lo + int(np.argmax(q[lo:hi]))]))
    return path


def test_mdp_finds_the_sequence_where_the_spec_greedy_policy_looped() -> None:
    prob, roadmap = long_problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, roadmap))
    old = spec_greedy_path(planner)
    assert old[-1] != planner.repmap.goal_node and len(old) > len(set(old))  # it looped
    seq = planner.plan()
    check_sequence(seq, prob)
    assert [t.manifold.foliation for t in seq.tasks] == [0, 1, 2]
    assert planner.values[planner.repmap.start_node] > 0.0
    # the values strictly increase along the policy (so it cannot loop)
    np.testing.assert_array_equal(seq.tasks[1].components, np.arange(1, LONG_K - 1))


def test_mdp_after_a_million_counted_samples_still_returns_a_sequence() -> None:
    """Behaviour only (the timing is in the report / bench): 1 M synthetic samples, mostly
    valid, counted in one grasp manifold made SPEC's values loop there (p → 1)."""
    prob, roadmap = long_problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, roadmap))
    rng = np.random.default_rng(0)
    n = 1_000_000
    tags = rng.choice([SampleTag.VALID, SampleTag.OBJECT_COLLISION], n, p=[0.9, 0.1])
    planner.repmap.add_counts(ManifoldRef(1, 0), rng.integers(0, LONG_K, n),
                              tags.astype(np.uint8))
    seq = planner.plan()
    check_sequence(seq, prob)
    assert len(seq) == 3  # one grasp, no detour through other manifolds
    assert seq.tasks[1].manifold in (ManifoldRef(1, 0), ManifoldRef(1, 1))  # well explored


@pytest.mark.parametrize("cls", [MTGRepMapPlanner, MDPRepMapPlanner])
def test_no_detour_back_through_the_start_placement_unless_the_counts_say_so(cls) -> None:
    """The grasps also meet the start placement at components 6 and 10: a route back
    through P0 between them avoids the grasps' components 7–9 (P0's components 2–5 are
    known to be bad, so the grasp is taken at component 1). A few object collisions
    counted at 7–9 are not worth two more tasks to MTG; many are, to both."""
    prob, roadmap = long_problem(also_meet_p0_at=(6, 10))
    planner = cls(FoliatedRepMap(prob, roadmap))
    planner.repmap.add_counts(ManifoldRef(0, 0), np.repeat([2, 3, 4, 5], 100),
                              np.full(400, SampleTag.OBJECT_COLLISION, np.uint8))

    def count(n: int) -> None:
        for g in range(3):
            planner.repmap.add_counts(ManifoldRef(1, g), np.repeat([7, 8, 9], n),
                                      np.full(3 * n, SampleTag.OBJECT_COLLISION, np.uint8))

    assert [t.manifold.foliation for t in planner.plan().tasks] == [0, 1, 2]
    count(1)
    if cls is MTGRepMapPlanner:  # a re-grasp costs MTG ten collisions (task_cost)
        assert [t.manifold.foliation for t in planner.plan().tasks] == [0, 1, 2]
    # (mdp-repmap, regrasp_probability 0.9: two more tasks cost −4 log 0.9 ≈ 0.42, less
    # than the first collisions counted on 7–9 add to the grasps' edges there; at 0.5 the
    # threshold was 2 collisions per component)
    count(50)
    detour = planner.plan()
    check_sequence(detour, prob)
    assert [t.manifold.foliation for t in detour.tasks] == [0, 1, 0, 1, 2]


@pytest.mark.parametrize("cls", [MTGRepMapPlanner, MDPRepMapPlanner])
def test_a_solved_task_is_proven_and_kept(cls) -> None:
    """A solved task's many valid (and a few invalid) samples must not make its route look
    worse than an untried one: its section is proven (the route that worked is kept, e.g.
    by the next run that loads this experience)."""
    prob = problem()
    planner = cls(FoliatedRepMap(prob, tiny_roadmap()))
    task = planner.plan().tasks[1]
    q = np.repeat(MEANS[[2, 3]], 500, axis=0)
    tags = np.zeros(len(q), np.uint8)
    tags[::50] = SampleTag.OBJECT_COLLISION
    planner.observe(task, q, tags)
    planner.update(task, TaskFeedback(True, q, tags, path=q[:2]))
    assert planner.proven_edges().sum() == 3  # the grasp's section 1-2-3-4
    again = planner.plan()
    assert again.tasks[1].key == task.key
    np.testing.assert_array_equal(again.tasks[1].components, task.components)
    if cls is MTGRepMapPlanner:
        w = planner.edge_weights()
        assert intra_value(planner, w, task.manifold.coparam, 2, 3) == pytest.approx(1e-3)
        others = [intra_value(planner, w, g, 2, 3) for g in range(3)
                  if g != task.manifold.coparam]
        assert max(others) > 0.01  # the samples still count (by similarity) elsewhere


@pytest.mark.parametrize("name", ["mtg-repmap-uniform", "mdp-repmap-uniform"])
def test_uniform_variants_turn_informed_init_off(name: str) -> None:
    from folifarm.coordinator.planners import (
        PLANNER_NAMES,
        base_planner,
        make_task_planner,
        uses_roadmap,
    )

    assert name in PLANNER_NAMES and uses_roadmap(name)
    assert not uses_roadmap("mtg") and not uses_roadmap("mdp")
    robot = load_panda()
    X = robot.fk(MEANS[2])  # a box around the hand at component 2: informed init hits it
    raw = {"obstacles": [{"name": "box", "box": [0.08, 0.08, 0.08], "xyz": X[:3, 3].tolist()}],
           "supports": [], "object": {"radius": 0.035, "height": 0.1}}
    prob = problem(raw)
    uniform = make_task_planner(name, prob, tiny_roadmap(), informed_init=True)
    informed = make_task_planner(base_planner(name), prob, tiny_roadmap())
    assert uniform.name == name and informed.name == base_planner(name)
    assert type(uniform) is type(informed)
    assert sum(uniform.repmap.total_counts().values()) == 0
    assert informed.repmap.c_robot[2] > 0


def test_pair_sums_match_the_edge_list() -> None:
    planner = MTGRepMapPlanner(FoliatedRepMap(*long_problem(also_meet_p0_at=(6,))))
    g = planner.graph
    x = np.random.default_rng(0).random(g.n_nodes)
    np.testing.assert_array_equal(g.pair_sums(x), x[g.edges[:, 0]] + x[g.edges[:, 1]])


def test_the_bounded_search_finds_the_same_shortest_path() -> None:
    from folifarm.coordinator.tasks import NoTaskSequenceError

    planner = MTGRepMapPlanner(FoliatedRepMap(*long_problem(also_meet_p0_at=(6, 10))))
    g, r = planner.graph, planner.repmap
    rng = np.random.default_rng(1)
    hint = None
    for _ in range(20):
        costs = rng.random(len(g.edges)) + 1e-3
        full, dist = g.shortest_path(costs, r.start_node, r.goal_node)
        bounded, _ = g.shortest_path(costs, r.start_node, r.goal_node, hint)
        assert bounded == full
        assert costs[g.path_edges(full)].sum() == pytest.approx(dist[r.goal_node])
        hint = full
    with pytest.raises(KeyError):
        g.path_edges([r.start_node, r.goal_node])
    costs = np.ones(len(g.edges))
    costs[g.n_intra:] = np.inf  # no crossing at all
    with pytest.raises(NoTaskSequenceError):
        g.shortest_path(costs, r.start_node, r.goal_node, hint)


def test_mdp_failures_keep_lowering_the_probability() -> None:
    """Each failed (timed-out) task halves its section's edge probabilities again, so the
    cost of a route that keeps failing grows without bound (the count ratio alone
    saturates near 1/3 and the same route was proposed loop after loop)."""
    prob = problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    task = planner.plan().tasks[1]
    g = task.manifold.coparam
    seen = []
    for _ in range(3):
        q = np.repeat(MEANS[[2, 3]], 100, axis=0)
        tags = np.zeros(len(q), np.uint8)
        tags[::10] = SampleTag.OBJECT_COLLISION
        planner.observe(task, q, tags)
        planner.update(task, TaskFeedback(False, q, tags))
        seen.append(intra_value(planner, planner.edge_probabilities(), g, 2, 3))
    assert seen[0] < 0.5 and seen[1] < seen[0] / 3 and seen[2] < seen[1] / 3
    costs = planner.edge_costs()
    np.testing.assert_allclose(costs, -np.log(0.99 * planner.edge_probabilities()))


@pytest.mark.parametrize("decay", [0.0, 0.1])
@pytest.mark.parametrize("prior", list(ProbabilityPrior))
def test_mdp_costs_are_minus_log_of_the_probabilities_for_either_prior(
        prior: ProbabilityPrior, decay: float) -> None:
    """edge_costs() computes -log(γ p) in fewer passes; it must agree with
    edge_probabilities() for every count formula, with and without the length decay,
    untouched and counted edges alike."""
    prob = problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()),
                               MDPRepMapOptions(prior=prior, length_decay=decay))
    task = planner.plan().tasks[1]
    q = np.repeat(MEANS[[2, 3]], 20, axis=0)
    tags = np.zeros(len(q), np.uint8)
    tags[::4] = SampleTag.OBJECT_COLLISION
    planner.observe(task, q, tags)
    p = planner.edge_probabilities()
    untouched = 0.5 * np.exp(-decay * planner.graph.edge_length)
    intra = slice(0, planner.graph.n_intra)
    assert np.isclose(p[intra], untouched[intra]).any()
    assert (~np.isclose(p[intra], untouched[intra])).any()
    np.testing.assert_allclose(planner.edge_costs(), -np.log(0.99 * p))


def test_mdp_options_refuse_an_unknown_prior() -> None:
    with pytest.raises(ValueError, match="prior"):
        MDPRepMapOptions(prior="laplace")  # type: ignore[arg-type]


def test_a_proven_section_that_fails_is_no_longer_proven() -> None:
    prob = problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    task = planner.plan().tasks[1]
    q = np.repeat(MEANS[[2, 3]], 10, axis=0)
    tags = np.zeros(len(q), np.uint8)
    planner.update(task, TaskFeedback(True, q, tags, path=q[:2]))
    assert planner.proven_edges() is not None
    planner.update(task, TaskFeedback(False, q, tags))  # e.g. the next run's attempt
    assert planner.proven_edges() is None
    assert planner.plan().tasks[1].manifold != task.manifold


def test_mtg_failure_that_reports_only_robot_collisions_still_moves_on() -> None:
    """A failed task whose invalid samples are all arm-vs-scene hits (``C_robot``, shared by
    every manifold) used to leave every grasp's score alike, so ``mtg-repmap`` proposed the
    same failing grasp again (the hard ``sequential``: one drag, loop after loop)."""
    prob = problem()
    planner = MTGRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()))
    task = planner.plan().tasks[1]
    q = np.repeat(MEANS[[2]], 50, axis=0)
    tags = np.full(50, SampleTag.ROBOT_ENV_COLLISION, np.uint8)
    planner.observe(task, q, tags)
    planner.update(task, TaskFeedback(False, q, tags))
    assert all(c.sum() == 0 for c in planner.repmap.c_obj)  # nothing manifold-specific
    assert planner.c_fail[task.manifold.foliation][task.manifold.coparam].sum() > 0
    assert planner.plan().tasks[1].manifold != task.manifold


def branched_roadmap() -> Roadmap:
    """The tiny roadmap's chain 0-…-5 plus a second branch 1-6-7-4 (components 6 and 7 off
    the line, in joint 2), so a manifold has two routes between its intersections."""
    global MEANS
    saved = MEANS
    extra = np.stack([home_configuration() + np.eye(7)[1] * 0.5 + np.eye(7)[0] * x
                      for x in (-0.4, 0.2)])
    MEANS = np.vstack([saved, extra])
    try:
        return tiny_roadmap(np.vstack([EDGES, [[1, 6], [6, 7], [7, 4]]]))
    finally:
        MEANS = saved


@pytest.mark.parametrize("weight", [0.0, 1.0])
def test_mdp_failed_task_valid_samples_are_no_success_evidence(weight: float) -> None:
    """A timed-out task streams valid samples over much of its manifold, not only its
    section (issue 10, ``simple``: slide[4]'s search left 5 606 of 7 633 edges above the
    0.5 prior). Counted as success they made the failed grasp's other route — and every
    similar grasp's — look better than an untried one (p = 1 here, and the next loop
    tried the similar grasp); now they count nothing in ``s⁺`` (and ``weight`` each in
    ``s⁻``), so that route is no better than untried, its section worse, and the next
    loop tries the dissimilar grasp."""
    prob = problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, branched_roadmap()),
                               MDPRepMapOptions(failed_valid_weight=weight, length_decay=0.0),
                               seed=0)
    task = planner.plan().tasks[1]
    g = task.manifold.coparam
    assert g != 2
    section = set(task.components.tolist())
    other = [6, 7] if 2 in section else [2, 3]
    q = np.repeat(planner.repmap.roadmap.components.means[[2, 3, 6, 7]], 100, axis=0)
    tags = np.zeros(len(q), np.uint8)  # all valid: a time-out, not a collision
    planner.observe(task, q, tags)
    planner.update(task, TaskFeedback(False, q, tags))
    np.testing.assert_allclose(planner.c_fail_valid[1][g, [2, 3, 6, 7]], 100.0)
    p = planner.edge_probabilities()
    inside = [2, 3] if 2 in section else [6, 7]
    for grasp_index in (0, 1):  # the failed grasp and its similar neighbour
        assert intra_value(planner, p, grasp_index, *inside) < 0.5
        if weight == 0.0:
            assert intra_value(planner, p, grasp_index, *other) == pytest.approx(0.5)
        else:
            assert intra_value(planner, p, grasp_index, *other) < 0.5
    assert intra_value(planner, p, 2, *other) == 0.5
    assert planner.plan().tasks[1].manifold.coparam == 2


def test_a_solved_task_valid_samples_stay_success_evidence() -> None:
    prob = problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, branched_roadmap()), seed=0)
    task = planner.plan().tasks[1]
    q = np.repeat(planner.repmap.roadmap.components.means[[6, 7]], 50, axis=0)
    tags = np.zeros(len(q), np.uint8)
    planner.observe(task, q, tags)
    planner.update(task, TaskFeedback(True, q, tags, path=q[:2]))
    assert all(c.sum() == 0 for c in planner.c_fail_valid)
    p = planner.edge_probabilities()
    assert intra_value(planner, p, task.manifold.coparam, 6, 7) > 0.5


@pytest.mark.parametrize("cls", [MDPRepMapPlanner, MTGRepMapPlanner])
def test_counted_feedback_gives_the_planner_the_same_evidence_as_samples(cls) -> None:
    """A farm's workers classify and count their samples (issue 14); those counts reach the
    planner through ``capabilities(planner).observe_counts``, and must leave it exactly as
    the raw samples through ``observe`` do, including a failed task's valid samples
    (``c_fail_valid``, issue 10) — not only the FoliatedRepMap's counts."""
    from folifarm.coordinator.tasks import capabilities
    from folifarm.shared.tags import SampleTag

    prob = problem()
    by_samples = cls(FoliatedRepMap(prob, branched_roadmap()), seed=0)
    by_counts = cls(FoliatedRepMap(prob, branched_roadmap()), seed=0)
    task = by_samples.plan().tasks[1]
    assert by_counts.plan().tasks[1] == task
    q = np.repeat(by_samples.repmap.roadmap.components.means[[2, 3, 6, 7]], 100, axis=0)
    tags = np.zeros(len(q), np.uint8)
    tags[::7] = SampleTag.OBJECT_COLLISION
    by_samples.observe(task, q, tags)
    comps = by_samples.repmap.roadmap.lookup(q)
    counts = np.zeros((by_counts.repmap.n_components, len(SampleTag)), np.int64)
    np.add.at(counts, (comps, tags.astype(np.int64)), 1)
    capabilities(by_counts).observe_counts(task, counts)
    for planner in (by_samples, by_counts):
        planner.update(task, TaskFeedback(False, q, tags))
    for a, b in zip(by_samples.c_fail_valid, by_counts.c_fail_valid, strict=True):
        np.testing.assert_array_equal(a, b)
    assert by_samples.c_fail_valid[task.manifold.foliation].sum() > 0
    for a, b in zip(by_samples.repmap.c_valid, by_counts.repmap.c_valid, strict=True):
        np.testing.assert_array_equal(a, b)
    assert by_samples.plan() == by_counts.plan()


def one_node_problem() -> Problem:
    """As :func:`problem`, but every grasp meets both placements at component 2, so each
    grasp task's section is the single node (grasp, 2): its route crosses no intra-manifold
    edge of the grasp manifold, only the two intersection edges."""
    base = problem()
    its = tuple(Intersection(it.placement, it.grasp, MEANS[[2, 2]])
                for it in base.intersections)
    return Problem("tiny1", panda_preset(), base.scene, base.foliations, its, base.start, base.goal,
                   cache_key="tiny1")


@pytest.mark.parametrize("cls", [MTGRepMapPlanner, MDPRepMapPlanner])
def test_a_failed_one_node_section_is_not_proposed_again(cls) -> None:
    """A grasp task whose start and goal intersections lie in one component has no
    intra-manifold edge: its failure (``c_fail`` at that one node) must still cost the
    intersection edges into it. It did not (they were overwritten with the constant re-grasp
    cost / probability), and ``mdp-repmap`` proposed the same failing slide of the hard
    ``crossing`` 25 times in a row (quick bench, seed 0: ``c_fail`` 25 at one node)."""
    prob = one_node_problem()
    planner = cls(FoliatedRepMap(prob, tiny_roadmap()))
    seen = []
    for _ in range(2):
        task = planner.plan().tasks[1]
        np.testing.assert_array_equal(task.components, [2])
        seen.append(task.manifold)
        q = np.repeat(MEANS[[2]], 100, axis=0)
        tags = np.zeros(len(q), np.uint8)  # a time-out: valid samples only
        planner.observe(task, q, tags)
        planner.update(task, TaskFeedback(False, q, tags))
    assert seen[1] != seen[0]
    # the third proposal is the grasp dissimilar to both that failed (G0 and G1 are similar)
    assert planner.plan().tasks[1].manifold not in seen


def test_mdp_failure_lowers_the_end_intersections_of_similar_grasps() -> None:
    """A failed grasp task halves (``end_failure_weight`` per similarity-weighted failure)
    the probability of the intersections at its two end placements for grasps like its
    own, whatever section they lead to: on the redesigned ``crossing`` the same start cell
    -> cells[6] slide was proposed in 15 of 26 loops with one similar grasp after another,
    each through a section the failures had not reached."""
    prob = problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()),
                               MDPRepMapOptions(end_failure_weight=1.0))
    seq = planner.plan()
    task = seq.tasks[1]
    g = task.manifold.coparam
    p0 = planner.edge_probabilities().copy()
    planner.update(task, TaskFeedback(False, np.zeros((0, 7)), np.zeros(0, np.uint8)))
    p1 = planner.edge_probabilities()
    graph = planner.graph
    S = planner.repmap.similarity[task.manifold.foliation]
    for k, it in enumerate(prob.intersections):  # both placements are the task's ends
        e = graph.intersection_edge[k]
        assert planner.end_failures[k] == pytest.approx(S[g, it.grasp.coparam])
        # (the section's own failure term, c_fail, may lower it further)
        assert p1[e] <= p0[e] * 2.0 ** -S[g, it.grasp.coparam] + 1e-12, k
    # the failed grasp's own ends are at least halved, the dissimilar grasp's barely move
    own = [graph.intersection_edge[k] for k, it in enumerate(prob.intersections)
           if it.grasp.coparam == g]
    far = [graph.intersection_edge[k] for k, it in enumerate(prob.intersections)
           if S[g, it.grasp.coparam] < 0.05]
    assert own and all(p1[e] <= p0[e] / 2 + 1e-12 for e in own)
    assert far and all(p1[e] >= 0.95 * p0[e] for e in far)
    # off: the intersections keep the re-grasp probability
    off = MDPRepMapPlanner(FoliatedRepMap(prob, tiny_roadmap()),
                           MDPRepMapOptions(end_failure_weight=0.0))
    t = off.plan().tasks[1]
    off.update(t, TaskFeedback(False, np.zeros((0, 7)), np.zeros(0, np.uint8)))
    assert not off.end_failures.any()
    with pytest.raises(ValueError, match="end_failure_weight"):
        MDPRepMapOptions(end_failure_weight=-1.0)


def _null_detour_planner(p0_evidence: bool) -> tuple[Problem, MDPRepMapPlanner]:
    """``long_problem`` with the grasps also meeting P0 at components 6 and 10; the grasps'
    components 1–6 well explored (valid), 7–9 blocked (object collisions), P0's 6–10
    explored (valid) and 1–6 untried: the cheapest MDP route takes a grasp at 1, puts the
    cup back on P0 at 6 (a null section: it moved nothing), and re-grasps at 10."""
    prob, roadmap = long_problem(also_meet_p0_at=(6, 10))
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, roadmap))
    rm = planner.repmap
    for g in range(3):
        rm.add_counts(ManifoldRef(1, g), np.repeat([1, 2, 3, 4, 5, 6], 200),
                      np.full(1200, SampleTag.VALID, np.uint8))
        rm.add_counts(ManifoldRef(1, g), np.repeat([7, 8, 9], 50),
                      np.full(150, SampleTag.OBJECT_COLLISION, np.uint8))
    rm.add_counts(ManifoldRef(0, 0), np.repeat([6, 7, 8, 9, 10], 200),
                  np.full(1000, SampleTag.VALID, np.uint8))
    if p0_evidence:
        rm.add_counts(ManifoldRef(0, 0), np.repeat([3, 4], 20),
                      np.full(40, SampleTag.OBJECT_COLLISION, np.uint8))
    return prob, planner


def test_a_regrasp_in_place_is_no_detour_unless_the_counts_say_so() -> None:
    """A grasp section that leaves P0 and comes back to P0 moves nothing: it is replaced by
    the transit inside P0 between its two ends, unless collisions counted on that transit
    say the detour is needed."""
    prob, planner = _null_detour_planner(p0_evidence=False)
    g = planner.graph
    costs = planner.edge_costs()
    raw, _ = g.shortest_path(costs, planner.repmap.start_node, planner.repmap.goal_node)
    assert [t.manifold.foliation for t in g.sequence(raw).tasks] == [0, 1, 0, 1, 2]
    seq = planner.plan()
    check_sequence(seq, prob)
    assert [t.manifold.foliation for t in seq.tasks] == [0, 1, 2]
    np.testing.assert_array_equal(seq.tasks[0].components, np.arange(11))  # P0 0 → 10
    # collisions counted on P0's components 3-4: the detour around them is kept
    prob, planner = _null_detour_planner(p0_evidence=True)
    seq = planner.plan()
    check_sequence(seq, prob)
    assert [t.manifold.foliation for t in seq.tasks] == [0, 1, 0, 1, 2]


@pytest.mark.slow  # ~30 s: ten planners of `simple`, up to six 2 s time-outs
def test_the_length_term_makes_the_first_slide_of_simple_one_that_solves(
        built_problems) -> None:
    """On ``simple`` a third of the slides longer than 3 rad (joint space, end to end) time
    out in 2 s and every shorter one solves. Without the length term (the paper's weights)
    the informed counts' near-ties picked a slide that times out as the first plan's for
    seeds 0-4 (measured 2026-12-20: 0 of 5 solved); with it 4 of 5 solve."""
    from dataclasses import replace

    from folifarm.coordinator.loop import LoopOptions, _job
    from folifarm.coordinator.planners import make_task_planner
    from folifarm.local_backend import LocalBackend

    prob = built_problems("simple")
    backend = LocalBackend()

    def first_slide_solves(seed: int, length_cost: float | None) -> bool:
        planner = make_task_planner("mtg-repmap", prob, seed=seed)
        if length_cost is not None:
            planner.options = replace(planner.options, length_cost=length_cost)
        k, task = next((k, t) for k, t in enumerate(planner.plan().tasks)
                       if prob.foliations[t.manifold.foliation].kind is FoliationKind.GRASP)
        job = _job(prob, task, 1, k, LoopOptions(rho=0.0, seed=seed), None)
        return backend.plan_job(prob, job).solved

    with_term = sum(first_slide_solves(s, None) for s in range(5))
    without = sum(first_slide_solves(s, 0.0) for s in range(5))
    assert with_term >= 4 and without <= 2, (with_term, without)


@pytest.mark.parametrize("cls", [MDPRepMapPlanner, MTGRepMapPlanner])
def test_a_failed_job_keeps_its_valid_samples_across_a_replan(cls) -> None:
    """Issue 25, item 1: speculative dispatch re-plans while jobs run. A job's valid samples
    are held until its own outcome: ``plan()`` in between no longer drops them, so a failed
    job's samples reach ``c_fail_valid`` (50 with or without a re-plan; it was 0 with)."""
    prob = problem()
    planner = cls(FoliatedRepMap(prob, branched_roadmap()), seed=0)
    task = planner.plan().tasks[1]
    q = np.repeat(planner.repmap.roadmap.components.means[[6]], 50, axis=0)
    tags = np.zeros(len(q), np.uint8)
    planner.observe(task, q, tags, job="j1")
    planner.plan()  # the next round, planned while j1 still runs
    planner.update(task, TaskFeedback(False, q, tags, job="j1"))
    f = task.manifold.foliation
    assert planner.c_fail_valid[f].sum() == 50


def test_a_cancelled_job_and_a_relaunch_of_its_task_keep_their_evidence_apart() -> None:
    """Held evidence is keyed by job id: a cancelled job still streaming (abandoned by the
    loop) neither adds its samples to a relaunch that fails nor takes the relaunch's."""
    from folifarm.coordinator.tasks import capabilities

    prob = problem()
    planner = MDPRepMapPlanner(FoliatedRepMap(prob, branched_roadmap()), seed=0)
    caps = capabilities(planner)
    task = planner.plan().tasks[1]
    q = np.repeat(planner.repmap.roadmap.components.means[[6]], 30, axis=0)
    tags = np.zeros(len(q), np.uint8)
    caps.observe(task, q, tags, job="old")  # cancelled on purpose, still streaming
    caps.observe(task, q[:20], tags[:20], job="new")
    caps.abandon(task, "old")
    planner.update(task, TaskFeedback(False, q[:20], tags[:20], job="new"))
    assert planner.c_fail_valid[task.manifold.foliation].sum() == 20
    assert planner._valid_of == {}
