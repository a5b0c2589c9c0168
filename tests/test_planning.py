"""Grid graph weights (eq. 1), Dijkstra optimality against networkx, endpoints, the CLI."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathsc.planning import (
    CostModel,
    choose_endpoints,
    constrained_shortest_path,
    cost_to_go,
    grid_graph,
    path_weight,
    shortest_path,
)

ROOT = Path(__file__).resolve().parents[1]


def test_edge_weight_is_eq_1_on_hand_computed_cases():
    tau = np.array([[1.0, 0.5], [0.25, 0.8]])
    costs = CostModel(kappa=2.0, tau_min=0.1).vertex_costs(tau)
    graph = grid_graph(costs)
    # (κ/τ_u)² + (κ/τ_v)² with κ = 2: (2/1)² + (2/0.5)² = 4 + 16
    assert graph[0, 1] == pytest.approx(20.0)
    # diagonal (0,0)-(1,1): 4 + (2/0.8)² = 4 + 6.25
    assert graph[0, 3] == pytest.approx(10.25)
    # (0,1)-(1,0): 16 + (2/0.25)² = 16 + 64
    assert graph[1, 2] == pytest.approx(80.0)
    assert graph.nnz == 12  # a 2x2 grid is a complete graph on 4 vertices, both directions


def test_non_traversable_vertices_get_the_prohibitive_cost():
    model = CostModel(kappa=1.0, tau_min=0.2, blocked_factor=50.0)
    costs = model.vertex_costs(np.array([[0.19, 0.2]]))
    assert costs[0, 0] == pytest.approx(50.0 * (1 / 0.2) ** 2)
    assert costs[0, 1] == pytest.approx(25.0)
    for bad in (0.0, np.nan, 1.5):  # τ is a probability-like score in (0, 1]
        with pytest.raises(ValueError, match=r"every value in \(0, 1\]"):
            model.vertex_costs(np.array([[bad, 1.0]]))


def _networkx_reference(costs: np.ndarray, start, goal) -> float:
    rows, cols = costs.shape
    graph = nx.Graph()
    for r in range(rows):
        for c in range(cols):
            for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
                nr, nc = r + dr, c + dc
                if 0 <= nr < rows and 0 <= nc < cols:
                    graph.add_edge((r, c), (nr, nc), weight=costs[r, c] + costs[nr, nc])
    return nx.dijkstra_path_length(graph, tuple(start), tuple(goal))


@settings(max_examples=40, deadline=None)
@given(
    rows=st.integers(2, 12),
    cols=st.integers(2, 12),
    seed=st.integers(0, 2**31),
    kappa=st.floats(0.1, 5.0),
)
def test_dijkstra_is_optimal_against_networkx(rows, cols, seed, kappa):
    rng = np.random.default_rng(seed)
    tau = rng.uniform(0.02, 1.0, (rows, cols))
    costs = CostModel(kappa=kappa, tau_min=0.1).vertex_costs(tau)
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))
    path = shortest_path(costs, start, goal)
    assert path.weight == pytest.approx(_networkx_reference(costs, start, goal), rel=1e-9)
    assert path.weight == pytest.approx(path_weight(costs, path.vertices), rel=1e-9)
    assert tuple(path.vertices[0]) == start and tuple(path.vertices[-1]) == goal
    steps = np.abs(np.diff(path.vertices, axis=0))
    assert np.all(steps.max(axis=1) == 1)  # 8-connected moves only


def test_path_weight_equals_the_node_cost_form():
    rng = np.random.default_rng(5)
    costs = CostModel().vertex_costs(rng.uniform(0.2, 1.0, (30, 30)))
    path = shortest_path(costs, (0, 0), (29, 17))
    c = costs[path.vertices[:, 0], path.vertices[:, 1]]
    assert path.weight == pytest.approx(2 * c.sum() - c[0] - c[-1])


def test_cost_to_go_matches_dijkstra_from_each_vertex():
    rng = np.random.default_rng(6)
    costs = CostModel().vertex_costs(rng.uniform(0.2, 1.0, (12, 9)))
    remaining = cost_to_go(costs, (11, 8))
    for cell in [(0, 0), (5, 4), (11, 0)]:
        assert remaining[cell] == pytest.approx(shortest_path(costs, cell, (11, 8)).weight)


def test_the_planner_goes_around_an_obstacle_and_through_it_only_when_walled_in():
    tau = np.ones((20, 20))
    tau[2:20, 10] = 0.05  # a wall with a gap at the top
    costs = CostModel().vertex_costs(tau)
    path = shortest_path(costs, (19, 0), (19, 19))
    assert not np.any(tau[path.vertices[:, 0], path.vertices[:, 1]] < 0.1)
    tau[0:2, 10] = 0.05  # closed: the only way is through the wall, once
    path = shortest_path(CostModel().vertex_costs(tau), (19, 0), (19, 19))
    assert int(np.sum(tau[path.vertices[:, 0], path.vertices[:, 1]] < 0.1)) == 1


def test_endpoints_are_deterministic_far_apart_and_connected():
    rng = np.random.default_rng(7)
    traversable = rng.random((150, 150)) > 0.2
    first = choose_endpoints(traversable, seed=3)
    assert first == choose_endpoints(traversable, seed=3)
    start, goal = first
    assert traversable[start] and traversable[goal]
    assert np.hypot(start[0] - goal[0], start[1] - goal[1]) > 150
    costs = CostModel().vertex_costs(np.where(traversable, 1.0, 0.01))
    path = shortest_path(costs, start, goal)
    assert np.all(traversable[path.vertices[:, 0], path.vertices[:, 1]])


def test_endpoints_refuse_a_map_with_no_connected_corners():
    traversable = np.zeros((40, 40), dtype=bool)
    traversable[:5, :5] = True
    with pytest.raises(ValueError, match="connected"):
        choose_endpoints(traversable)


def test_out_of_grid_endpoints_are_clear_errors():
    costs = np.ones((5, 5))
    with pytest.raises(ValueError, match="outside"):
        shortest_path(costs, (0, 0), (5, 0))


def test_plan_cli_prints_path_and_weight(tmp_path):
    tau = np.random.default_rng(8).uniform(0.2, 1.0, (25, 30)).astype(np.float32)
    np.save(tmp_path / "tau.npy", tau)
    command = [
        sys.executable,
        str(ROOT / "scripts" / "plan.py"),
        "--tau",
        str(tmp_path / "tau.npy"),
        "--start",
        "0,0",
        "--goal",
        "24,29",
        "--kappa",
        "2",
        "--json",
    ]
    output = json.loads(subprocess.run(command, capture_output=True, text=True, check=True).stdout)
    expected = shortest_path(CostModel(kappa=2.0).vertex_costs(tau), (0, 0), (24, 29))
    assert output["path"][0] == [0, 0] and output["path"][-1] == [24, 29]
    assert output["path"] == expected.as_list()
    assert output["weight"] == pytest.approx(expected.weight)

    bad = subprocess.run(
        [*command[:4], "--start", "0,0", "--goal", "99,0", "--json"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "outside" in bad.stderr


class _SigmaByDelta:
    """σ_τ² that is large for tiles sent at low δ, as the calibration table has it."""

    def tau_variance(self, codec, delta, snr_db, channel):
        return np.where(np.asarray(delta) < 0.5, 0.2**2, 0.01**2)


def test_risk_aware_planning_avoids_ground_a_low_delta_tile_may_only_seem_open():
    from pathsc.allocation import LinkState
    from pathsc.tiling import TileGrid
    from pathsc.ugv import PlannerConfig, UgvPlanner

    # 2x2 tiles over 20x20 cells; the route runs west to east along row 9, the top tiles'
    # last row. The top tiles look open (τ̂ 0.9), the bottom ones less so (τ̂ 0.6).
    tau = np.full((20, 20), 0.6)
    tau[:10, :] = 0.9
    delta_sent = np.array([0.1, 0.1, 1.0, 1.0])  # the top tiles came at δ 0.1
    link = LinkState("path_sc", 12.0, "awgn")
    unknown = np.zeros_like(tau, dtype=bool)
    grid = TileGrid(200, 200, 2)

    def route(risk_z):
        planner = UgvPlanner(grid, PlannerConfig(risk_z=risk_z), perturbation=_SigmaByDelta())
        sigma = planner.cell_sigma(delta_sent, link, tau.shape)
        planned = planner.risk_bound(tau, sigma, unknown) if risk_z else tau
        return planned, shortest_path(CostModel().vertex_costs(planned), (9, 0), (9, 19))

    _, plain = route(0.0)
    assert all(r <= 9 for r, _ in plain.vertices)  # on the top tiles
    bound, careful = route(2.0)
    np.testing.assert_allclose(bound[0, 5], 0.9 - 2 * 0.2)  # top tile, δ 0.1: τ̂ − 2σ
    np.testing.assert_allclose(bound[15, 5], 0.6 - 2 * 0.01)  # bottom tile, δ 1
    assert sum(r >= 10 for r, _ in careful.vertices) >= 15  # it crossed on the bottom tiles
    with pytest.raises(ValueError, match="risk_z must be in"):
        UgvPlanner(grid, PlannerConfig(risk_z=-1.0), perturbation=_SigmaByDelta())


# --- the chance constraint's path search (LARAC) --------------------------------------------


def resource_oracle(costs: np.ndarray, risk: np.ndarray, start, goal, bound: int):
    """The exact least weight of a path with Σ_v r_v ≤ bound for integer risks: networkx's
    Dijkstra on the layered graph of (vertex, risk spent) states. None when no path keeps
    the bound."""
    rows, cols = costs.shape
    layered = nx.DiGraph()
    for r in range(rows):
        for c in range(cols):
            for dr, dc in itertools.product((-1, 0, 1), repeat=2):
                nr, nc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= nr < rows and 0 <= nc < cols):
                    continue
                for spent in range(bound + 1):
                    after = spent + int(risk[nr, nc])
                    if after <= bound:
                        layered.add_edge(
                            ((r, c), spent), ((nr, nc), after), weight=costs[r, c] + costs[nr, nc]
                        )
    source = (tuple(start), int(risk[start]))
    if source[1] > bound or source not in layered:
        return None
    lengths = nx.single_source_dijkstra_path_length(layered, source)
    reached = [w for (vertex, _), w in lengths.items() if vertex == tuple(goal)]
    return min(reached) if reached else None


def test_the_constrained_path_keeps_its_bound_and_nearly_the_exact_optimum():
    rng = np.random.default_rng(11)
    exact = gaps = 0
    feasible_cases = 0
    for _ in range(40):
        costs = rng.uniform(1.0, 10.0, (6, 7))
        risk = rng.choice([0, 0, 0, 0, 1, 2, 4], size=costs.shape).astype(float)
        risk[0, 0] = risk[5, 6] = 0
        bound = int(rng.integers(0, 6))
        optimum = resource_oracle(costs, risk, (0, 0), (5, 6), bound)
        found = constrained_shortest_path(costs, risk, (0, 0), (5, 6), bound)
        assert found.feasible == (optimum is not None)
        assert found.path.weight == pytest.approx(path_weight(costs, found.path.vertices))
        rows, cols = found.path.vertices.T
        assert found.risk == pytest.approx(risk[rows, cols].sum())  # the returned path's own
        if optimum is None:
            continue
        feasible_cases += 1
        assert found.risk <= bound
        assert found.path.weight >= optimum - 1e-9
        exact += found.path.weight <= optimum + 1e-9
        gaps += (found.path.weight - optimum) / optimum
    assert feasible_cases >= 30  # the control: most draws have a path within the bound
    # A relaxation is not exact everywhere: on these draws it found the optimum in 31 of the
    # 36 feasible cases, the others within 6.2 % of it (mean gap 0.5 %)
    assert exact >= 0.8 * feasible_cases
    assert gaps / feasible_cases < 0.01


def ford_and_bridge() -> tuple[np.ndarray, np.ndarray]:
    """A river across a 9 x 9 grid (column 4): a ford on the straight line from (0, 0) to
    (0, 8) (row 0: cheap, risk 3) and a bridge at the far end (row 8: risk 0, a route twice
    as long); the rest of the river is read as blocked (dear, risk 10)."""
    costs = np.ones((9, 9))
    risk = np.zeros((9, 9))
    costs[:, 4], risk[:, 4] = 1e4, 10.0
    costs[0, 4], risk[0, 4] = 1.0, 3.0
    costs[8, 4], risk[8, 4] = 1.0, 0.0
    return costs, risk


def test_the_bound_takes_the_bridge_and_no_bound_the_ford():
    costs, risk = ford_and_bridge()
    start, goal = (0, 0), (0, 8)
    loose = constrained_shortest_path(costs, risk, start, goal, bound=3.0)
    assert loose.multiplier == 0.0 and loose.feasible  # the cheapest path keeps this bound
    cheapest = shortest_path(costs, start, goal)
    assert loose.path.vertices.tolist() == cheapest.vertices.tolist()
    assert [0, 4] in loose.path.vertices.tolist()  # through the ford
    tight = constrained_shortest_path(costs, risk, start, goal, bound=2.0)
    assert tight.feasible and tight.risk == 0.0 and tight.multiplier > 0.0
    assert [8, 4] in tight.path.vertices.tolist()  # over the bridge
    assert tight.path.weight == pytest.approx(resource_oracle(costs, risk, start, goal, 2))


def test_no_path_within_the_bound_gives_the_least_risk_path():
    costs, risk = ford_and_bridge()
    risk[8, 4] = 5.0  # the bridge is riskier than the ford now
    found = constrained_shortest_path(costs, risk, (0, 0), (0, 8), bound=2.0)
    assert not found.feasible
    assert found.risk == 3.0 and [0, 4] in found.path.vertices.tolist()


def test_the_constrained_path_refuses_bad_risks_and_bounds():
    costs, risk = ford_and_bridge()
    with pytest.raises(ValueError, match="risk must be a finite, non-negative array"):
        constrained_shortest_path(costs, risk[:3], (0, 0), (0, 8), 1.0)
    with pytest.raises(ValueError, match="risk must be a finite, non-negative array"):
        constrained_shortest_path(costs, -risk, (0, 0), (0, 8), 1.0)
    with pytest.raises(ValueError, match=r"the risk bound must be non-negative, not -1\.0"):
        constrained_shortest_path(costs, risk, (0, 0), (0, 8), -1.0)
