"""MC-LBC allocation: Proposition 1, eq. (10), the sampler, Algorithm 1's window, eq. (19)."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.allocation import (
    AllocationParams,
    AnalyticPerturbation,
    CalibrationTable,
    EpochInputs,
    LinkState,
    MCLBCAllocator,
    oracle_delta,
    path_accuracy,
    path_only_delta,
    priority,
    uniform_delta,
)
from pathsc.allocation.frontier import NoiseLevels
from pathsc.allocation.mclbc import delta_from_importance, route_first_delta
from pathsc.allocation.sampler import Region, sample_paths
from pathsc.config import SystemConfig
from pathsc.maps import generate_map
from pathsc.planning import CostModel, choose_endpoints, shortest_path
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability

MODEL = CostModel()
TILES = TileGrid(1500, 1500)
LINK = LinkState("path_sc", 12.0, "awgn")


@pytest.fixture(scope="module")
def scene():
    # The hand-made estimator, as the frontier's noise tests (tests/test_closed_loop.py)
    aerial = generate_map(1500, seed=21)
    tau = estimate_traversability(aerial.image, estimator="handmade")
    start, goal = choose_endpoints(MODEL.traversable(tau), seed=1)
    return tau, start, goal


def _allocate(tau, start, goal, params=None, seed=0, kappa=1.0, delta=0.5):
    allocator = MCLBCAllocator(
        TILES,
        CostModel(kappa=kappa),
        params=params or AllocationParams(),
        seed=seed,
        noise_levels=NoiseLevels.shipped("handmade"),
    )
    return allocator, allocator.offline(EpochInputs(tau, start, goal, np.full(16, delta), LINK))


def test_priority_peaks_at_unit_z():
    z = np.linspace(-4, 4, 8001)
    xi = priority(z)
    assert abs(abs(z[np.argmax(xi)]) - 1.0) < 1e-3
    assert xi.max() == pytest.approx(np.exp(-0.5) / np.sqrt(2 * np.pi))
    assert priority(np.array([0.0]))[0] == 0.0


def test_proposition_1_holds_for_the_relative_sensitivity_and_we_record_the_absolute_one():
    # Proposition 1's proof maximises f(z) = |z|φ(z), which is (twice) the sensitivity of
    # Φ(Δw/√S) to a RELATIVE change of the total variance S = σ*² + σ²_j:
    # S·|∂Φ/∂S| = ½|z|φ(z). That peaks at σ²_j = Δw² − σ*², as the proposition says.
    # The ABSOLUTE derivative |∂Φ/∂σ²_j| carries another 1/S and peaks at Δw²/3 − σ*².
    from scipy.special import ndtr

    for gap, var_opt in [(-3.0, 2.0), (-10.0, 5.0), (-1.5, 0.25)]:
        var = np.linspace(1e-4, 4 * gap**2, 400001)
        total = var_opt + var
        f = ndtr(gap / np.sqrt(total))
        slope = np.abs(np.gradient(f, var))
        relative = total * slope
        assert var[np.argmax(relative)] == pytest.approx(gap**2 - var_opt, rel=2e-3)
        np.testing.assert_allclose(relative, 0.5 * priority(gap / np.sqrt(total)), atol=1e-4)
        if gap**2 / 3 > var_opt:
            assert var[np.argmax(slope)] == pytest.approx(gap**2 / 3 - var_opt, rel=2e-3)


def test_path_accuracy_of_eq_10():
    # One candidate 2σ heavier: Q = Φ(2); more and closer competitors lower Q.
    assert path_accuracy(np.array([-2.0]), 0.5, np.array([0.5])) == pytest.approx(0.97725, 1e-4)
    q_two = path_accuracy(np.array([-2.0, -0.5]), 0.5, np.array([0.5, 0.5]))
    assert q_two == pytest.approx(0.97725 * 0.69146, 1e-4)
    noisier = path_accuracy(np.array([-2.0]), 0.5, np.array([3.5]))
    assert noisier < 0.97725


def test_sampler_reaches_the_goal_with_distinct_near_optimal_paths(scene):
    tau, start, goal = scene
    costs = MODEL.vertex_costs(tau)
    optimal = shortest_path(costs, start, goal)
    paths = sample_paths(costs, start, goal, 128, np.random.default_rng(0), goal_pull=200.0)
    assert len(paths) >= 120
    distinct = {tuple(paths.path(j)) for j in range(len(paths))}
    assert len(distinct) > 100
    cols = costs.shape[1]
    for j in range(0, len(paths), 17):
        walk = np.stack(np.divmod(paths.path(j), cols), axis=1)
        assert tuple(walk[0]) == start and tuple(walk[-1]) == goal
        assert np.all(np.abs(np.diff(walk, axis=0)).max(axis=1) == 1)  # 8-neighbour steps
        assert len(np.unique(paths.path(j))) == len(walk)  # self-avoiding
    node_weight = paths.sums(costs)
    optimum = costs[optimal.vertices[:, 0], optimal.vertices[:, 1]].sum()
    assert np.all(node_weight >= optimum - 1e-6)
    assert np.median(node_weight / optimum) < 1.1


def test_sampler_with_no_goal_pull_is_eq_16_and_prefers_cheap_edges():
    # γ = 0: from the centre of a 3x3 grid the first step goes to each neighbour with
    # probability ∝ 1/(w + ι): the one cheap neighbour takes 4 times the share of the others.
    tau = np.full((3, 3), 0.5)
    tau[1, 2] = 1.0  # cost 1 instead of 4
    costs = MODEL.vertex_costs(tau)
    paths = sample_paths(costs, (1, 1), (1, 2), 4000, np.random.default_rng(0), goal_pull=0.0)
    first_steps = np.array([paths.path(j)[1] for j in range(len(paths))])
    direct = np.mean(first_steps == 5)
    # w(centre, cheap) = 4 + 1, w(centre, other) = 8: shares (1/5) / (1/5 + 7/8)
    assert direct == pytest.approx((1 / 5) / (1 / 5 + 7 / 8), abs=0.03)


def test_region_restricts_the_walks(scene):
    tau, start, goal = scene
    costs = MODEL.vertex_costs(tau)
    optimal = shortest_path(costs, start, goal).vertices
    mask = np.zeros(tau.shape, bool)
    mask[optimal[:, 0], optimal[:, 1]] = True
    mask = np.asarray(__import__("cv2").dilate(mask.astype(np.uint8), np.ones((5, 5))), bool)
    paths = sample_paths(
        costs,
        start,
        goal,
        64,
        np.random.default_rng(1),
        region=Region.of(tau.shape, mask),
        goal_pull=200.0,
    )
    assert len(paths) > 50
    assert mask.ravel()[paths.vertices].all()


def test_reference_path_tiles_get_delta_at_least_that_of_untouched_tiles(scene):
    tau, start, goal = scene
    _, result = _allocate(tau, start, goal)
    owners = TILES.cell_owners(*tau.shape)
    on_path = np.unique(
        owners[result.shortest_path.vertices[:, 0], result.shortest_path.vertices[:, 1]]
    )
    untouched = np.flatnonzero(result.tile_importance == 0)
    assert result.paths_kept > 0 and untouched.size > 0
    assert result.delta[on_path].min() >= result.delta[untouched].max()
    assert result.delta[on_path].max() > result.delta[untouched].max()


def test_more_samples_converge(scene):
    tau, start, goal = scene

    def spread(n_paths):
        runs = [
            _allocate(tau, start, goal, AllocationParams(n_paths=n_paths), seed=s)[1].psi
            for s in range(3)
        ]
        return np.mean([np.abs(runs[i] - runs[j]).sum() for i, j in ((0, 1), (0, 2), (1, 2))])

    assert spread(512) < 0.8 * spread(64)


def test_delta_is_invariant_to_kappa(scene):
    tau, start, goal = scene
    _, base = _allocate(tau, start, goal, kappa=1.0)
    _, scaled = _allocate(tau, start, goal, kappa=3.0)
    np.testing.assert_allclose(scaled.delta, base.delta, atol=1e-9)
    assert scaled.paths_kept == base.paths_kept


def test_delta_stays_within_bounds_and_meets_a_budget(scene):
    tau, start, goal = scene
    params = AllocationParams(delta_min=0.2, delta_max=0.9)
    _, free = _allocate(tau, start, goal, params)
    assert free.delta.min() >= 0.2 and free.delta.max() <= 0.9
    for budget in (0.3, 0.5, 0.7):
        _, result = _allocate(tau, start, goal, AllocationParams(delta_min=0.1, budget=budget))
        assert result.delta.mean() == pytest.approx(budget, abs=1e-3)
        assert result.delta.min() >= 0.1 and result.delta.max() <= 1.0
        assert np.argmax(result.delta) == np.argmax(result.tile_importance)


def test_delta_from_importance_is_scale_free_and_uniform_without_information():
    importance = np.array([0, 0, 5, 20, 1, 0, 0, 9, 0, 0, 0, 0, 0, 3, 0, 0], float)
    params = AllocationParams()
    np.testing.assert_allclose(
        delta_from_importance(importance * 7, params), delta_from_importance(importance, params)
    )
    flat = delta_from_importance(np.zeros(16), AllocationParams(budget=0.4))
    assert np.all(flat == 0.4)


def test_a_change_in_one_tile_enters_the_window_and_online_approaches_offline(scene):
    tau, start, goal = scene
    allocator, first = _allocate(tau, start, goal)
    # The UAVs keep δ = 0.5 against the command: a snapshot given from outside, which
    # carries no command (else every tile sent above it would be a refreshed one).
    allocator.remember(EpochInputs(tau, start, goal, np.full(16, 0.5), LINK))
    changed = tau.copy()
    rows, cols = TILES.bounds(5)  # a tile the path does not need to cross
    cell_rows = slice(rows.start // 10 + 5, rows.start // 10 + 20)
    cell_cols = slice(cols.start // 10 + 5, cols.start // 10 + 20)
    changed[cell_rows, cell_cols] = 0.05  # a new obstacle
    inputs = EpochInputs(changed, start, goal, np.full(16, 0.5), LINK)
    frontier = allocator.frontier(inputs)
    window = allocator.window(inputs, first.shortest_path.vertices)
    # beyond what channel noise alone reaches at δ 0.5, 12 dB (0.36, frontier_noise.json)
    big = np.abs(changed - tau) > 0.5
    assert big.sum() > 100 and frontier[big].all()
    outside = np.ones(tau.shape, bool)
    outside[cell_rows, cell_cols] = False
    assert not frontier[outside].any()  # nothing else changed: no cell, no tile
    assert window[big].all()
    online = allocator.online(inputs)
    assert online.mode == "online" and online.window_vertices < 0.5 * online.total_vertices
    _, full = _allocate(changed, start, goal, seed=5)
    assert np.abs(online.delta - full.delta).max() < 0.15
    assert np.corrcoef(online.tile_importance, full.tile_importance)[0, 1] > 0.9


def test_analytic_perturbation_and_calibration_table(tmp_path):
    model = AnalyticPerturbation()
    var = model.tau_variance("path_sc", np.array([0.2, 0.5, 1.0]), 12.0, "awgn")
    assert var[0] > var[1] > var[2] > 0
    assert model.tau_variance("path_sc", np.array([0.5]), 0.0, "awgn")[0] > var[1]
    assert model.tau_variance("path_sc", np.array([0.5]), 12.0, "rayleigh_block")[0] > var[1]

    table = CalibrationTable(
        np.array([0.1, 1.0]),
        np.array([0.0, 20.0]),
        {"path_sc/awgn": np.array([[0.04, 0.02], [0.01, 0.001]])},
    )
    table.save(tmp_path / "sigma2.json")
    loaded = CalibrationTable.load(tmp_path / "sigma2.json")
    assert loaded.tau_variance("path_sc", np.array([0.1]), 10.0, "awgn")[0] == pytest.approx(0.03)
    assert loaded.tau_variance("path_sc", np.array([5.0]), 40.0, "awgn")[0] == pytest.approx(0.001)
    with pytest.raises(KeyError, match="no calibration"):
        loaded.tau_variance("jpeg", np.array([0.5]), 10.0, "awgn")


def test_comparison_allocators(scene):
    tau, start, goal = scene
    path = shortest_path(MODEL.vertex_costs(tau), start, goal).vertices
    crossed = np.unique(TILES.cell_owners(*tau.shape)[path[:, 0], path[:, 1]])
    only = path_only_delta(TILES, path, tau.shape, 0.1, 1.0)
    assert set(np.flatnonzero(only == 1.0)) == set(crossed)
    assert np.all(only[np.setdiff1d(np.arange(16), crossed)] == 0.1)
    assert np.all(uniform_delta(16, 0.37) == 0.37)
    # At a given mean (the ablations spend what MC-LBC spent): the crossed tiles first.
    off = np.setdiff1d(np.arange(16), crossed)
    for mean in (0.2, 0.45, 0.9):
        spent = path_only_delta(TILES, path, tau.shape, 0.1, 1.0, mean=mean)
        assert spent.mean() == pytest.approx(mean)
        assert spent.min() >= 0.1 - 1e-12 and spent.max() <= 1.0 + 1e-12
        assert spent[crossed].min() >= spent[off].max()
    # Below the all-on-path spend the off-path tiles stay at δ_min; above it the path is full.
    small = path_only_delta(TILES, path, tau.shape, 0.1, 1.0, mean=0.2)
    assert np.all(small[off] == 0.1)
    large = path_only_delta(TILES, path, tau.shape, 0.1, 1.0, mean=0.9)
    assert np.all(large[crossed] == 1.0)
    assert oracle_delta(TILES, path, tau.shape, mean=0.45).mean() == pytest.approx(0.45)
    with pytest.raises(ValueError, match=r"mean δ 0\.05 outside"):
        path_only_delta(TILES, path, tau.shape, 0.1, 1.0, mean=0.05)


def _walk_law(costs, start, goal, goal_pull, renormalise=True):
    """Independent oracle: every self-avoiding walk from start to goal on the 8-neighbour
    grid and its probability under eq. (16) with the goal pull (h by networkx's Dijkstra),
    each step renormalised over the unvisited neighbours, conditioned on arriving.
    ``renormalise=False`` is the control's wrong law: a walk that draws a visited neighbour
    is dropped instead of drawing again."""
    import networkx as nx

    rows, cols = costs.shape
    graph = nx.Graph()
    for r in range(rows):
        for c in range(cols):
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (dr or dc) and 0 <= r + dr < rows and 0 <= c + dc < cols:
                        graph.add_edge(
                            (r, c), (r + dr, c + dc), w=costs[r, c] + costs[r + dr, c + dc]
                        )
    h = nx.single_source_dijkstra_path_length(graph, goal, weight="w")

    def weight(u, v):
        w = graph.edges[u, v]["w"]
        return 1.0 / (w + goal_pull * (w + h[v] - h[u]))

    law = {}

    def extend(walk, probability):
        here = walk[-1]
        if here == goal:
            law[tuple(r * cols + c for r, c in walk)] = probability
            return
        weights = {v: weight(here, v) for v in graph.neighbors(here)}
        options = [v for v in weights if v not in walk]
        total = sum(weights[v] for v in (options if renormalise else weights))
        for v in options:
            extend([*walk, v], probability * weights[v] / total)

    extend([start], 1.0)
    arrived = sum(law.values())
    return {walk: p / arrived for walk, p in law.items()}


@pytest.mark.parametrize("goal_pull", [0.0, 2.0])
def test_compiled_walks_follow_eq_16_renormalised_over_the_unvisited(goal_pull):
    # 3x3 grid, corner to corner: every complete walk's frequency against its exact
    # probability. Walks revisit-and-redraw often here (a 3x3 grid is all corners).
    tau = np.array([[1.0, 0.3, 0.6], [0.5, 0.2, 1.0], [0.9, 0.4, 0.7]])
    costs = MODEL.vertex_costs(tau)
    n = 40_000
    paths = sample_paths(
        costs, (0, 0), (2, 2), n, np.random.default_rng(5), goal_pull=goal_pull, max_steps=16
    )
    counts: dict[tuple, int] = {}
    for j in range(len(paths)):
        walk = tuple(int(v) for v in paths.path(j))
        counts[walk] = counts.get(walk, 0) + 1
    law = _walk_law(costs, (0, 0), (2, 2), goal_pull)
    assert set(counts) <= set(law)  # only self-avoiding 8-neighbour walks to the goal
    complete = len(paths)

    def worst_z(reference):
        frequent = [w for w, p in reference.items() if p >= 0.01]
        return max(
            abs(counts.get(w, 0) / complete - reference[w])
            / np.sqrt(reference[w] * (1 - reference[w]) / complete)
            for w in frequent
        )

    assert worst_z(law) < 4.5
    # Control: a sampler that dropped a walk on drawing a visited neighbour, instead of
    # drawing again among the unvisited, fails the same check.
    assert worst_z(_walk_law(costs, (0, 0), (2, 2), goal_pull, renormalise=False)) > 10


def test_the_compiled_cost_to_go_equals_scipys_dijkstra_inside_a_region():
    # Oracle: scipy's Dijkstra on the region's own CSR graph, w(u, v) = c_u + c_v. The
    # region is a disc with a wall across it, so part of it cannot reach the target.
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from pathsc.allocation.sampler import load_kernels

    rng = np.random.default_rng(2)
    costs = MODEL.vertex_costs(rng.uniform(0.2, 1.0, (40, 40)))
    rows, cols = np.mgrid[:40, :40]
    mask = (rows - 20) ** 2 + (cols - 20) ** 2 < 18**2
    mask[:, 25] = False  # the wall: columns beyond it are cut off from the target
    region = Region.of(costs.shape, mask)
    c = costs.ravel()[region.vertices].astype(np.float64)
    valid = region.neighbours >= 0
    graph = csr_matrix(
        (
            c[np.nonzero(valid)[0]] + c[region.neighbours[valid]],
            region.neighbours[valid],
            np.concatenate([[0], np.cumsum(valid.sum(axis=1))]),
        ),
        shape=(len(c),) * 2,
    )
    target = region.local_index(20 * 40 + 10)
    expected = dijkstra(graph, directed=True, indices=target)
    h = load_kernels().cost_to_go(c, np.require(region.neighbours, np.int32, ["C", "W"]), target)
    assert np.isinf(expected).sum() > 50  # the control: some of the region is cut off
    assert np.array_equal(np.isinf(h), np.isinf(expected))
    finite = np.isfinite(expected)
    assert np.allclose(h[finite], expected[finite], rtol=1e-12)


def test_route_first_sends_the_route_tiles_at_the_floor_and_leaves_the_rest(scene):
    tau, start, goal = scene
    _, plain = _allocate(tau, start, goal)
    _, routed = _allocate(tau, start, goal, AllocationParams(route_delta=1.0))
    owners = TILES.cell_owners(*tau.shape)
    vertices = routed.shortest_path.vertices
    on_route = np.zeros(16, dtype=bool)
    on_route[owners[vertices[:, 0], vertices[:, 1]]] = True
    assert plain.delta[on_route].min() < 1.0  # the control: eq. 19 alone does not do it
    np.testing.assert_array_equal(routed.delta[on_route], 1.0)
    np.testing.assert_allclose(routed.delta[~on_route], plain.delta[~on_route])


def test_route_first_under_a_budget_takes_from_the_other_tiles():
    importance = np.array([4.0, 3.0, 2.0, 1.0, 0.5, 0.2, 0.1, 0.0])
    on_route = np.array([0, 0, 0, 1, 0, 0, 0, 0], bool)  # a low-importance tile on the route
    params = AllocationParams(budget=0.4, route_delta=1.0)
    delta = route_first_delta(
        delta_from_importance(importance, params), importance, on_route, params
    )
    assert delta[3] == 1.0
    assert delta.mean() == pytest.approx(0.4, abs=1e-6)  # the budget holds
    # The others keep eq. 19's order at the budget's remainder.
    assert np.all(np.diff(delta[~on_route]) <= 0)
    # A budget the route at route_delta would exceed: the others fall to δ_min and the route's
    # tiles share the rest, (8 x 0.3 - 4 x 0.1) / 4 = 0.5, so the mean stays the budget's.
    tight = AllocationParams(budget=0.3, route_delta=1.0)
    wide_route = np.array([1, 1, 1, 1, 0, 0, 0, 0], bool)
    plain = delta_from_importance(importance, tight)
    delta = route_first_delta(plain, importance, wide_route, tight)
    np.testing.assert_allclose(delta, [0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1, 0.1])
    assert delta.mean() == pytest.approx(0.3)
    # Every tile on the route: nothing to prefer, eq. 19 at the budget is returned unchanged.
    every = np.ones(8, bool)
    np.testing.assert_array_equal(route_first_delta(plain, importance, every, tight), plain)


def test_route_delta_outside_the_delta_range_is_refused():
    with pytest.raises(ValueError, match=r"route_delta 1\.5 outside \[δ_min, δ_max\]"):
        AllocationParams(route_delta=1.5)
    with pytest.raises(ValueError, match=r"route_delta 0\.05 outside"):
        AllocationParams(route_delta=0.05)


def test_the_route_first_setting_reaches_the_allocator():
    assert SystemConfig(route_delta=0.9).planner_config().allocation.route_delta == 0.9
    assert SystemConfig().planner_config().allocation.route_delta is None


def test_a_map_cut_by_false_obstacles_still_ranks_the_tiles_of_its_route():
    # A band of false obstacles across the whole map, 20 cells deep but for one cell at a
    # narrow place: the route crosses that one cell, the walks cross the band where they
    # meet it, and none comes near enough the route's cost to be kept
    tau = np.full((150, 150), 0.8, np.float32)
    tau[60:80, :] = 0.02
    tau[60:80, 100:103] = 0.8
    tau[70, 100:103] = 0.02
    start, goal = (5, 20), (145, 30)
    _, fallback = _allocate(tau, start, goal)
    _, paper = _allocate(tau, start, goal, AllocationParams(route_when_none_kept=False))
    assert fallback.paths_kept == paper.paths_kept == 0
    # The control: with no path kept, eq. (19) gives every tile the same δ
    assert np.ptp(paper.delta) == 0.0 and not paper.tile_importance.any()
    owners = TILES.cell_owners(*tau.shape)
    route = fallback.shortest_path.vertices
    on_route = np.zeros(16, dtype=bool)
    on_route[owners[route[:, 0], route[:, 1]]] = True
    assert fallback.tile_importance[~on_route].max() == 0.0
    assert fallback.delta[on_route].min() > fallback.delta[~on_route].max()
    np.testing.assert_array_equal(fallback.psi[route[:, 0], route[:, 1]], 1.0)
