"""Grid graph weights (eq. 1), Dijkstra optimality against networkx, endpoints, the CLI."""

from __future__ import annotations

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
