"""Expected-cost planning: the hidden-obstacle model's features against brute force, the shipped
model on a held-out received map (ranking the obstacles the plain reading hides, with τ̂ itself
as the control), routes on the expected cost against plain routes on the same map, the
planner and MC-LBC on the same costs, and the model file's failure paths."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pathsc.allocation import AllocationParams, EpochInputs, LinkState, MCLBCAllocator
from pathsc.allocation.hidden_obstacles import (
    DISTANCE_CAP,
    FEATURES,
    SHIPPED_MODEL,
    HiddenObstaclesError,
    expected_costs,
    load_hidden_obstacles,
    obstacle_features,
)
from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.config import SystemConfig
from pathsc.link import Uplink
from pathsc.maps import generate_map
from pathsc.metrics import compare_paths
from pathsc.pipeline import send_map
from pathsc.planning import CostModel, choose_endpoints, shortest_path
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.ugv import PlannerConfig, UgvPlanner
from pathsc_apps.experiments.mlp_fit import roc_auc

COST = CostModel()
LINK = LinkState("path_sc", 12.0, "awgn")


def column(name: str) -> int:
    return FEATURES.index(name)


def test_features_match_brute_force():
    rng = np.random.default_rng(4)
    tau = rng.uniform(0.2, 1.0, (30, 40))
    tau[5, 7] = tau[20, 30] = 0.05  # two cells read as obstacles
    sigma = np.full(tau.shape, 0.25)
    features = obstacle_features(tau, sigma, COST.tau_min)
    assert features.shape == (30, 40, len(FEATURES))
    r, c = 12, 9
    nearest = min(np.hypot(r - 5, c - 7), np.hypot(r - 20, c - 30))
    assert features[r, c, column("log_distance")] == pytest.approx(np.log1p(nearest))
    assert features[5, 7, column("log_distance")] == 0.0
    assert features[5, 9, column("blocked_share_5")] == pytest.approx(1 / 25)
    assert features[5, 10, column("blocked_share_5")] == 0.0  # the obstacle is 3 columns off
    assert features[6, 8, column("min_tau_3")] == pytest.approx(0.05)
    assert features[r, c, column("min_tau_3")] == pytest.approx(
        tau[r - 1 : r + 2, c - 1 : c + 2].min()
    )
    window = tau[r - 2 : r + 3, c - 2 : c + 3]
    assert features[r, c, column("mean_tau_5")] == pytest.approx(window.mean())
    assert features[r, c, column("std_tau_5")] == pytest.approx(window.std(), abs=1e-7)
    assert features[r, c, column("log_sigma_tau")] == pytest.approx(np.log(0.25))
    # No obstacle in sight: the distance is capped, not infinite.
    clear = obstacle_features(np.full((8, 8), 0.7), np.full((8, 8), 0.25), COST.tau_min)
    assert np.all(clear[..., column("log_distance")] == np.log1p(DISTANCE_CAP))


def test_expected_cost_by_hand():
    costs = np.array([[1.0, 4.0], [25.0, 10_000.0]])
    p = np.array([[0.0, 0.5], [0.01, 0.0]])
    expected = expected_costs(costs, p, 10_000.0)
    np.testing.assert_allclose(expected, [[1.0, 5002.0], [0.99 * 25 + 100, 10_000.0]])


def receive(delta_value: float):
    """A held-out rural map (benchmark seed 7: neither a training nor a calibration map, with
    a river the codec hides) received through Path-SC with every tile at ``delta_value`` over
    12 dB AWGN: (grid, τ̂, reference τ, σ_τ per cell, δ, the received image)."""
    aerial = generate_map(1500, seed=7, preset="rural")
    grid = TileGrid(1500, 1500, 4)
    delta = np.full(grid.count, delta_value)
    uplink = Uplink(ChannelConfig("awgn", 12.0), "ldpc", 7)
    sent = send_map(load_transceiver("path_sc"), grid, aerial.image, delta, uplink, key=(7,))
    tau = estimate_traversability(sent.assembled.image, 10)
    reference = estimate_traversability(aerial.image, 10)
    planner = UgvPlanner(grid, PlannerConfig(adaptive=False))
    sigma = planner.cell_sigma(delta, LINK, tau.shape)
    return grid, tau, reference, sigma, delta, sent.assembled.image


@pytest.fixture(scope="module")
def received_low_delta():
    return receive(0.17)


@pytest.fixture(scope="module")
def received_mid_delta():
    return receive(0.5)


def test_the_model_ranks_the_obstacles_a_low_delta_map_hides(received_low_delta):
    _, tau, reference, sigma, _, _ = received_low_delta
    p = load_hidden_obstacles().probability(tau, sigma, COST.tau_min)
    open_ = tau >= COST.tau_min
    hidden = (reference < COST.tau_min)[open_]
    assert hidden.sum() >= 50  # the map does hide obstacles at this δ
    model_auc = roc_auc(p[open_][hidden], p[open_][~hidden])
    # Control: the plain reading, a lower τ̂ taken as more suspect.
    plain_auc = roc_auc(-tau[open_][hidden], -tau[open_][~hidden])
    assert model_auc >= 0.85 and model_auc >= plain_auc + 0.05
    assert np.all(p[~open_] == 0.0)  # cells read as obstacles are already priced as such
    # Calibrated in the mean: the predicted count of hidden obstacles is that observed, ±40 %.
    assert 0.6 * hidden.sum() <= p[open_].sum() <= 1.4 * hidden.sum()


def test_expected_cost_routes_cross_fewer_hidden_obstacles_than_plain_ones(received_mid_delta):
    # At δ 0.5 (at δ 0.17 every route of this map crosses the hidden river on either cost:
    # the held-out figures in hidden_obstacles.json show the same at δ ≤ 0.17).
    _, tau, reference, sigma, _, _ = received_mid_delta
    p = load_hidden_obstacles().probability(tau, sigma, COST.tau_min)
    original, blocked = COST.vertex_costs(reference), ~COST.traversable(reference)
    plain = COST.vertex_costs(tau)
    careful = expected_costs(plain, p, COST.blocked_cost)
    crossings = {"plain": 0, "expected": 0}
    errors: dict[str, list[float]] = {"plain": [], "expected": []}
    for pair in range(6):
        s, g = choose_endpoints(~blocked, 100 + pair)
        best = shortest_path(original, s, g).vertices
        for rule, costs in (("plain", plain), ("expected", careful)):
            row = compare_paths(original, blocked, best, shortest_path(costs, s, g).vertices)
            crossings[rule] += int(row.as_dict()["non_traversable_traversals"] > 0)
            errors[rule].append(float(row.as_dict()["weight_error"]))
    assert crossings["plain"] == 6  # the control: every plain route crosses here
    assert crossings["expected"] <= 4
    assert np.mean(errors["expected"]) < 0.8 * np.mean(errors["plain"])


def test_the_planner_and_mclbc_plan_on_the_same_expected_costs(received_low_delta):
    grid, tau, reference, sigma, delta, image = received_low_delta
    start, goal = choose_endpoints(COST.traversable(reference), 3)
    p = load_hidden_obstacles().probability(tau, sigma, COST.tau_min)
    careful = expected_costs(COST.vertex_costs(tau), p, COST.blocked_cost)
    expected_route = shortest_path(careful, start, goal)
    plain_route = shortest_path(COST.vertex_costs(tau), start, goal)
    assert expected_route.vertices.tolist() != plain_route.vertices.tolist()  # the control

    def plan(obstacle_risk: bool):
        config = PlannerConfig(obstacle_risk=obstacle_risk, start=start, goal=goal, seed=1)
        planner = UgvPlanner(grid, config)
        seen: list[EpochInputs] = []
        online = planner.allocator.online
        planner.allocator.online = lambda inputs: seen.append(inputs) or online(inputs)
        result = planner.plan(1, image, np.ones(grid.count, bool), delta, LINK)
        return result, seen[0]

    result, inputs = plan(True)
    assert result.path.vertices.tolist() == expected_route.vertices.tolist()
    np.testing.assert_allclose(inputs.costs, careful)  # MC-LBC samples on the same costs
    plain, plain_inputs = plan(False)
    assert plain.path.vertices.tolist() == plain_route.vertices.tolist()
    assert plain_inputs.costs is not None
    np.testing.assert_allclose(plain_inputs.costs, COST.vertex_costs(tau))


def test_mclbc_reads_given_costs_and_refuses_mis_shaped_ones(received_low_delta):
    grid, tau, reference, _, delta, _ = received_low_delta
    start, goal = choose_endpoints(COST.traversable(reference), 3)
    costs = COST.vertex_costs(tau)
    costs[:, 70:80] += 500.0  # a wall of dear ground the plain cost of τ̂ does not have

    def shortest(given):
        allocator = MCLBCAllocator(grid, COST, params=AllocationParams(n_paths=32), seed=1)
        return allocator.online(EpochInputs(tau, start, goal, delta, LINK, costs=given))

    assert shortest(costs).shortest_path.weight == pytest.approx(
        shortest_path(costs, start, goal).weight
    )
    assert shortest(None).shortest_path.weight == pytest.approx(
        shortest_path(COST.vertex_costs(tau), start, goal).weight
    )
    with pytest.raises(ValueError, match=r"costs have shape \(3, 3\), τ̂ has \(150, 150\)"):
        shortest(np.ones((3, 3)))


def test_the_system_setting_reaches_the_planner():
    assert SystemConfig(obstacle_risk=True).planner_config().obstacle_risk
    assert not SystemConfig().planner_config().obstacle_risk


def test_missing_or_malformed_model_files_raise_hidden_obstacle_errors(tmp_path):
    with pytest.raises(HiddenObstaclesError, match="no hidden-obstacle model at"):
        load_hidden_obstacles(tmp_path / "absent.json")
    broken = tmp_path / "broken.json"
    broken.write_text("[1, 2")
    with pytest.raises(HiddenObstaclesError, match="unreadable hidden-obstacle model") as caught:
        load_hidden_obstacles(broken)
    assert isinstance(caught.value.__cause__, json.JSONDecodeError)

    def variant(name: str, change) -> object:
        path = tmp_path / f"{name}.json"
        shutil.copy(SHIPPED_MODEL, path)
        document = json.loads(path.read_text())
        change(document["model"])
        path.write_text(json.dumps(document))
        return path

    stale = variant("stale", lambda m: m.update(features=m["features"][:-1]))
    with pytest.raises(HiddenObstaclesError, match="refit it"):
        load_hidden_obstacles(stale)
    reshaped = variant("reshaped", lambda m: m["networks"]["rgb"].update(out_bias=[0.0, 0.0]))
    with pytest.raises(HiddenObstaclesError, match=r"out_bias has shape \(2,\), expected \(1,\)"):
        load_hidden_obstacles(reshaped)
    empty = variant("empty", lambda m: m.update(networks={}))
    with pytest.raises(HiddenObstaclesError, match="holds no networks"):
        load_hidden_obstacles(empty)
    colour_only = load_hidden_obstacles(variant("colour", lambda m: m["networks"].pop("grey")))
    with pytest.raises(HiddenObstaclesError, match="no hidden-obstacle model for sensor 'grey'"):
        colour_only.probability(np.full((4, 4), 0.5), np.full((4, 4), 0.2), 0.1, "grey")
