"""Path-accuracy metrics on hand-built maps: a detour and a shortcut through an obstacle."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.metrics import (
    blocked_read_open,
    compare_paths,
    crossed_cells,
    discrete_frechet,
    mean_deviation,
    non_traversable_entries,
)
from pathsc.planning import CostModel, shortest_path

MODEL = CostModel(kappa=1.0, tau_min=0.1)


def _straight(row: int, length: int) -> np.ndarray:
    return np.array([(row, c) for c in range(length)])


def test_identical_paths_have_zero_error_and_match():
    tau = np.ones((5, 10))
    costs = MODEL.vertex_costs(tau)
    path = shortest_path(costs, (2, 0), (2, 9)).vertices
    result = compare_paths(costs, ~MODEL.traversable(tau), path, path)
    assert result.exact_match and result.weight_error == 0.0
    assert result.non_traversable_traversals == 0 and result.frechet_cells == 0.0


def test_a_detour_costs_its_extra_vertices():
    tau = np.ones((5, 10))
    costs = MODEL.vertex_costs(tau)
    reference = _straight(2, 10)  # 9 edges of weight 2: W = 18
    detour = np.array(
        [(2, 0), (2, 1), (1, 2), (0, 3), (0, 4), (0, 5), (0, 6), (1, 7), (2, 8), (2, 9)]
    )  # also 10 vertices: same weight on a uniform grid
    assert compare_paths(costs, ~MODEL.traversable(tau), reference, detour).weight_error == 0.0
    longer = np.concatenate([reference[:5], [(3, 5), (2, 6)], reference[6:]])  # 11 vertices
    result = compare_paths(costs, ~MODEL.traversable(tau), reference, longer)
    assert result.weight_error == pytest.approx(2.0)
    assert result.relative_weight_error == pytest.approx(2.0 / 18.0)
    assert not result.exact_match
    assert result.frechet_cells == pytest.approx(1.0)


def test_a_shortcut_through_an_obstacle_counts_entries_and_costs_the_penalty():
    tau = np.ones((7, 12))
    tau[0:6, 5] = 0.05  # wall with a gap at row 6
    tau[0:6, 8] = 0.05  # a second wall
    costs = MODEL.vertex_costs(tau)
    blocked = ~MODEL.traversable(tau)
    reference = shortest_path(costs, (0, 0), (0, 11)).vertices
    shortcut = _straight(0, 12)  # straight through both walls
    result = compare_paths(costs, blocked, reference, shortcut)
    assert result.non_traversable_traversals == 2
    assert result.non_traversable_vertices == 2
    blocked_cost = MODEL.blocked_factor * (1 / MODEL.tau_min) ** 2
    # W = 2Σc − c_s − c_t over 10 unit vertices and 2 wall vertices.
    w_shortcut = 2 * (10 * 1.0 + 2 * blocked_cost) - 1.0 - 1.0
    assert result.weight_error == pytest.approx(w_shortcut - _weight(costs, reference))


def _weight(costs: np.ndarray, vertices: np.ndarray) -> float:
    c = costs[vertices[:, 0], vertices[:, 1]]
    return float(np.sum(c[:-1] + c[1:]))


def test_entries_count_runs_not_vertices():
    blocked = np.zeros((1, 10), dtype=bool)
    blocked[0, [1, 2, 3, 6, 9]] = True
    assert non_traversable_entries(blocked, _straight(0, 10)) == (3, 5)


def test_geometric_distances_on_parallel_paths():
    a, b = _straight(0, 8), _straight(3, 8)
    assert mean_deviation(a, b) == pytest.approx(3.0)
    assert discrete_frechet(a, b) == pytest.approx(3.0)
    assert discrete_frechet(a, a[::-1]) == pytest.approx(7.0)


def test_crossed_cells_and_the_obstacles_a_reception_lost():
    blocked = np.zeros((3, 6), dtype=bool)
    blocked[0, [2, 4]] = True
    blocked[2, 0] = True
    path = _straight(0, 6)
    assert crossed_cells(blocked, path).tolist() == [[0, 2], [0, 4]]
    assert crossed_cells(blocked, _straight(1, 6)).shape == (0, 2)
    read_open = np.ones((3, 6), dtype=bool)
    read_open[0, 2] = False  # the reception kept one of the three obstacles
    assert blocked_read_open(blocked, read_open) == pytest.approx(2 / 3)
    assert blocked_read_open(blocked, ~blocked) == 0.0  # a faithful reception: the control
    assert blocked_read_open(np.zeros((3, 6), dtype=bool), read_open) is None
