"""Expected-cost planning: the hidden-obstacle model's features against brute force (those of
τ̂ and those of the received image's colour), the shipped model on a held-out received map
(ranking the obstacles the plain reading hides, with τ̂ itself as the control), routes on the
expected cost against plain routes on the same nine maps, the planner and MC-LBC on the same
costs, the probabilities pooled over epochs when fused, and the failure paths of the model file
and of the image features."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pathsc.allocation import AllocationParams, EpochInputs, LinkState, MCLBCAllocator
from pathsc.allocation.hidden_obstacles import (
    DISTANCE_CAP,
    FEATURES,
    IMAGE_FEATURES,
    SHIPPED_MODEL,
    HiddenObstaclesError,
    expected_costs,
    image_features,
    load_hidden_obstacles,
    obstacle_features,
    unseen_obstacle_share,
)
from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.config import SystemConfig
from pathsc.link import Uplink
from pathsc.maps import generate_map
from pathsc.metrics import compare_paths
from pathsc.pipeline import send_map
from pathsc.planning import CostModel, choose_endpoints, path_weight, shortest_path
from pathsc.seeds import derive_seed
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.traversability.fusion import TraversabilityFusion
from pathsc.ugv import PlannerConfig, UgvPlanner
from pathsc_apps.experiments.mlp_fit import roc_auc

COST = CostModel()
LINK = LinkState("path_sc", 12.0, "awgn")
GREY_FIELD = np.full((300, 400, 3), 128, np.uint8)  # a received image of 30 x 40 cells


def column(name: str) -> int:
    return FEATURES.index(name)


def test_features_match_brute_force():
    rng = np.random.default_rng(4)
    tau = rng.uniform(0.2, 1.0, (30, 40))
    tau[5, 7] = tau[20, 30] = 0.05  # two cells read as obstacles
    sigma = np.full(tau.shape, 0.25)
    features = obstacle_features(tau, sigma, GREY_FIELD, COST.tau_min)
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
    clear = obstacle_features(
        np.full((8, 8), 0.7), np.full((8, 8), 0.25), GREY_FIELD[:80, :80], COST.tau_min
    )
    assert np.all(clear[..., column("log_distance")] == np.log1p(DISTANCE_CAP))


def test_image_features_read_each_cells_colour_and_its_neighbours():
    # A field of one colour with a pond of another in one 10 px cell, and a dark cell below it.
    image = np.full((100, 120, 3), (120, 140, 60), np.uint8)
    image[30:40, 50:60] = (40, 60, 90)  # cell (3, 5): dark blue water
    image[70:80, 50:60] = (20, 20, 20)  # cell (7, 5): a shadow
    features = image_features(image, (10, 12))
    assert features.shape == (10, 12, len(IMAGE_FEATURES))

    def at(cell: tuple[int, int], name: str) -> float:
        return float(features[cell][IMAGE_FEATURES.index(name)])

    water, field = np.array([40, 60, 90]) / 255, np.array([120, 140, 60]) / 255
    assert at((3, 5), "brightness") == pytest.approx(water.mean(), abs=1e-6)
    blue = (2 * water[2] - water[0] - water[1]) / water.sum()
    assert at((3, 5), "excess_blue") == pytest.approx(blue, abs=1e-6)
    green = (2 * field[1] - field[0] - field[2]) / field.sum()
    assert at((0, 0), "excess_green") == pytest.approx(green, abs=1e-6)
    assert at((3, 7), "excess_blue_max_3") == pytest.approx(
        (2 * field[2] - field[0] - field[1]) / field.sum(), abs=1e-6
    )  # two cells off: the control
    assert at((4, 6), "excess_blue_max_3") == pytest.approx(blue, abs=1e-6)
    assert at((6, 4), "brightness_min_3") == pytest.approx(20 / 255, abs=1e-6)
    expected_mean_5 = (23 * field.mean() + water.mean() + 20 / 255) / 25
    assert at((5, 5), "brightness_mean_5") == pytest.approx(expected_mean_5, abs=1e-6)
    # A grey camera has no colour to read, whatever colour the decoder painted.
    grey = image_features(image, (10, 12), sensor="grey")
    assert np.all(grey[..., IMAGE_FEATURES.index("excess_blue")] == 0.0)
    assert grey[3, 5, 0] == pytest.approx((0.299 * 40 + 0.587 * 60 + 0.114 * 90) / 255, abs=1 / 255)


def test_image_features_refuse_an_image_of_other_cells_than_the_map():
    with pytest.raises(ValueError, match=r"has \(10, 12\) cells of 10 px, τ̂ has \(10, 10\)"):
        image_features(np.zeros((100, 120, 3), np.uint8), (10, 10))
    with pytest.raises(ValueError, match="expected an \\(H, W, 3\\) uint8 image"):
        image_features(np.zeros((100, 120), np.uint8), (10, 12))
    with pytest.raises(ValueError, match="unknown sensor 'ir'"):
        image_features(np.zeros((100, 120, 3), np.uint8), (10, 12), sensor="ir")


def test_expected_cost_by_hand():
    costs = np.array([[1.0, 4.0], [25.0, 10_000.0]])
    p = np.array([[0.0, 0.5], [0.01, 0.0]])
    expected = expected_costs(costs, p, 10_000.0)
    np.testing.assert_allclose(expected, [[1.0, 5002.0], [0.99 * 25 + 100, 10_000.0]])


def receive(delta_value: float | np.ndarray):
    """A held-out rural map (benchmark seed 7: neither a training nor a calibration map, with
    a river the codec hides) received through Path-SC with every tile at ``delta_value`` (or
    each at its own) over 12 dB AWGN: (grid, τ̂, reference τ, σ_τ per cell, δ, the received
    image)."""
    aerial = generate_map(1500, seed=7, preset="rural")
    grid = TileGrid(1500, 1500, 4)
    delta = np.broadcast_to(np.asarray(delta_value, float), (grid.count,)).copy()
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


def test_the_model_ranks_the_obstacles_a_low_delta_map_hides(received_low_delta):
    _, tau, reference, sigma, _, image = received_low_delta
    p = load_hidden_obstacles().probability(tau, sigma, image, COST.tau_min)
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


def test_expected_cost_routes_cross_fewer_hidden_obstacle_cells_than_plain_ones():
    # Nine benchmark maps (neither training nor calibration maps), each tile at a δ drawn
    # from the fit's mix, 12 dB AWGN, 4 pairs each. The Bayes choice for the mean weight
    # avoids deep crossings, not every one: on these maps it crossed single edge cells in
    # 7 runs against the plain cost's 5, but 7 cells against 25, at a third of the mean error.
    codec = load_transceiver("path_sc")
    model = load_hidden_obstacles()
    cells = {"plain": 0, "expected": 0}
    errors: dict[str, list[float]] = {"plain": [], "expected": []}
    for k in range(9):
        preset, seed = ("rural", "urban", "mixed")[k % 3], 7 + 10 * k
        aerial = generate_map(1500, seed=seed, preset=preset)
        grid = TileGrid(1500, 1500, 4)
        delta = np.random.default_rng(seed).choice((0.1, 0.17, 0.3, 0.5, 0.75, 1.0), grid.count)
        uplink = Uplink(ChannelConfig("awgn", 12.0), "ldpc", seed)
        image = send_map(codec, grid, aerial.image, delta, uplink, key=(seed,)).assembled.image
        tau = estimate_traversability(image, 10)
        reference = estimate_traversability(aerial.image, 10)
        sigma = UgvPlanner(grid, PlannerConfig(adaptive=False)).cell_sigma(delta, LINK, tau.shape)
        p = model.probability(tau, sigma, image, COST.tau_min)
        original, blocked = COST.vertex_costs(reference), ~COST.traversable(reference)
        plain = COST.vertex_costs(tau)
        careful = expected_costs(plain, p, COST.blocked_cost)
        for pair in range(4):
            s, g = choose_endpoints(~blocked, 100 + pair)
            best = shortest_path(original, s, g).vertices
            for rule, costs in (("plain", plain), ("expected", careful)):
                row = compare_paths(original, blocked, best, shortest_path(costs, s, g).vertices)
                cells[rule] += row.non_traversable_vertices
                errors[rule].append(row.weight_error)
    assert cells["plain"] >= 15  # the control: the plain reading walks into hidden obstacles
    assert cells["expected"] <= 0.5 * cells["plain"]
    assert np.mean(errors["expected"]) < 0.5 * np.mean(errors["plain"])


def capture_mclbc_inputs(planner: UgvPlanner) -> list[EpochInputs]:
    """The inputs ``planner`` gives MC-LBC, one per epoch planned from now on."""
    seen: list[EpochInputs] = []
    online = planner.allocator.online
    planner.allocator.online = lambda inputs: seen.append(inputs) or online(inputs)
    return seen


def planned(grid, config, image, received, delta):
    """One epoch of a planner with ``config``: its result and the inputs MC-LBC was given."""
    planner = UgvPlanner(grid, config)
    seen = capture_mclbc_inputs(planner)
    result = planner.plan(1, image, received, delta, LINK)
    return result, seen[0]


def test_the_planner_and_mclbc_plan_on_the_same_expected_costs(received_low_delta):
    grid, tau, reference, sigma, delta, image = received_low_delta
    start, goal = choose_endpoints(COST.traversable(reference), 3)
    p = load_hidden_obstacles().probability(tau, sigma, image, COST.tau_min)
    careful = expected_costs(COST.vertex_costs(tau), p, COST.blocked_cost)
    expected_route = shortest_path(careful, start, goal)
    plain_route = shortest_path(COST.vertex_costs(tau), start, goal)
    assert expected_route.vertices.tolist() != plain_route.vertices.tolist()  # the control

    def plan(obstacle_risk: bool):
        config = PlannerConfig(obstacle_risk=obstacle_risk, start=start, goal=goal, seed=1)
        return planned(grid, config, image, np.ones(grid.count, bool), delta)

    result, inputs = plan(True)
    assert result.path.vertices.tolist() == expected_route.vertices.tolist()
    np.testing.assert_allclose(inputs.costs, careful)  # MC-LBC samples on the same costs
    plain, plain_inputs = plan(False)
    assert plain.path.vertices.tolist() == plain_route.vertices.tolist()
    assert plain_inputs.costs is not None
    np.testing.assert_allclose(plain_inputs.costs, COST.vertex_costs(tau))


def test_fused_expected_cost_pools_each_receptions_own_probability(received_low_delta):
    """Fused and expected cost together: the model is asked of each epoch's own reception
    (what it was fitted on), a cell that epoch reads as blocked counting 1, and those
    probabilities are pooled with the fusion's weights and restarts; the control is asking
    the model of the fused τ̂, which prices the map otherwise."""
    grid, tau_low, _, sigma_low, delta_low, image_low = received_low_delta
    config = PlannerConfig(obstacle_risk=True, fuse_epochs=True, start=(5, 5), goal=(145, 145))
    planner = UgvPlanner(grid, config)
    seen = capture_mclbc_inputs(planner)
    everything = np.ones(grid.count, bool)
    first = planner.plan(0, image_low, everything, delta_low, LINK)
    _, tau_mid, _, sigma_mid, delta_mid, image_mid = receive(first.delta_next)  # as commanded
    result = planner.plan(1, image_mid, everything, delta_mid, LINK)

    model = load_hidden_obstacles()
    oracle = TraversabilityFusion(grid.cell_owners(*tau_low.shape), grid.count)
    for tau, sigma, image, delta in (
        (tau_low, sigma_low, image_low, delta_low),
        (tau_mid, sigma_mid, image_mid, delta_mid),
    ):
        p = model.probability(tau, sigma, image, COST.tau_min)
        variance = planner.perturbation.tau_variance("path_sc", delta, 12.0, "awgn")
        fused = oracle.update(
            tau, variance, everything, p_blocked=np.where(tau < COST.tau_min, 1.0, p)
        )
    np.testing.assert_allclose(result.tau, fused)
    pooled = oracle.pooled_blocked()
    costs = expected_costs(COST.vertex_costs(fused), pooled, COST.blocked_cost)
    np.testing.assert_allclose(seen[1].costs, costs)
    asked_of_fused = model.probability(fused, sigma_mid, image_mid, COST.tau_min)
    control = expected_costs(COST.vertex_costs(fused), asked_of_fused, COST.blocked_cost)
    assert np.abs(control - costs).max() > 100.0
    # Cells epoch 0 read as blocked and the fused τ̂ calls open (14 here): the pooled p keeps
    # epoch 0's evidence (median 0.39 with the shipped model); asked of the averaged τ̂, the
    # model says 0.27 (the margin is the fitted model's: 0.47 against 0.21 before its refit)
    outvoted = (tau_low < COST.tau_min) & (fused >= COST.tau_min)
    assert outvoted.sum() >= 5
    assert np.median(pooled[outvoted]) > 1.3 * np.median(asked_of_fused[outvoted])


def test_unseen_obstacle_share_by_hand():
    tau = np.array([[0.05, 0.5, 0.9], [0.5, 0.02, 0.7]])  # two cells read as obstacles
    p = np.array([[0.0, 0.1, 0.3], [0.2, 0.0, 0.9]])
    seen = np.array([[True, True, True], [True, True, False]])  # (1, 2) was not received
    # 2 read-as-blocked cells count 1 each, the three open ones their p: (2 + 0.6) / 5
    assert unseen_obstacle_share(p, tau, COST.tau_min, seen) == pytest.approx(0.52)
    assert unseen_obstacle_share(p, tau, COST.tau_min, np.zeros_like(seen)) == 0.0


def test_a_lost_tile_is_priced_at_the_maps_expected_obstacle_share(received_low_delta):
    grid, tau, _, _, delta, image = received_low_delta
    start, goal = (5, 5), (145, 145)
    lost = 5  # a tile the diagonal route crosses
    received = np.ones(grid.count, bool)
    received[lost] = False
    sent = delta.copy()
    sent[lost] = np.nan
    unseen = grid.cell_owners(*tau.shape) == lost

    def costs(obstacle_risk: bool) -> np.ndarray:
        config = PlannerConfig(obstacle_risk=obstacle_risk, start=start, goal=goal, seed=1)
        return planned(grid, config, image, received, sent)[1].costs

    unknown_cost = COST.vertex_costs(np.array([[PlannerConfig.unknown_tau]]))[0, 0]
    np.testing.assert_allclose(costs(False)[unseen], unknown_cost)  # the paper's price: τ alone
    careful = costs(True)
    price = careful[unseen]
    assert np.ptp(price) == 0.0  # one price for all of the tile's cells
    share = (price[0] - unknown_cost) / (COST.blocked_cost - unknown_cost)
    # Recovered from the received cells' own expected costs: blocked ones count 1, open ones
    # the p that their expected cost implies
    open_ = ~unseen & (tau >= COST.tau_min)
    plain = COST.vertex_costs(tau)[open_]
    implied = (careful[open_] - plain) / (COST.blocked_cost - plain)
    expected_share = (np.sum(~unseen & ~open_) + implied.sum()) / np.sum(~unseen)
    assert share == pytest.approx(expected_share, rel=1e-6)
    assert share > 0.02  # the map has a river: unseen ground is not free of obstacles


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
    bounded = SystemConfig(obstacle_risk=True, crossing_chance=0.02).planner_config()
    assert bounded.crossing_chance == 0.02
    assert SystemConfig().planner_config().crossing_chance == 0.0


def chance_of(route: np.ndarray, p: np.ndarray, tau: np.ndarray) -> float:
    """1 − Π (1 − p) over the route's cells, those read as blocked counting p = 1."""
    on_route = np.where(tau < COST.tau_min, 1.0, p)[route[:, 0], route[:, 1]]
    return float(1.0 - np.prod(1.0 - on_route))


def test_the_chance_bound_reroutes_where_expected_cost_takes_the_risk(received_low_delta):
    grid, tau, reference, sigma, delta, image = received_low_delta
    start, goal = choose_endpoints(COST.traversable(reference), 3)
    everything = np.ones(grid.count, bool)
    p = load_hidden_obstacles().probability(tau, sigma, image, COST.tau_min)
    careful = expected_costs(COST.vertex_costs(tau), p, COST.blocked_cost)

    def plan(chance: float):
        config = PlannerConfig(
            obstacle_risk=True, crossing_chance=chance, start=start, goal=goal, seed=1
        )
        return planned(grid, config, image, everything, delta)

    free, free_inputs = plan(0.0)
    assert free.crossing_chance == pytest.approx(chance_of(free.path.vertices, p, tau))
    assert free.crossing_chance > 0.01  # the control: expected cost takes a real risk here
    np.testing.assert_allclose(free_inputs.costs, careful)
    # No route keeps a bound of 1e-6 (at δ 0.17 every cell keeps some p): the least-risk one,
    # 0.086 here against expected cost's 0.096
    least, least_inputs = plan(1e-6)
    assert least.crossing_chance < 0.95 * free.crossing_chance
    np.testing.assert_allclose(least_inputs.costs, careful)  # MC-LBC: the expected cost
    bound = (least.crossing_chance + free.crossing_chance) / 2
    bounded, inputs = plan(bound)
    assert bounded.crossing_chance == pytest.approx(chance_of(bounded.path.vertices, p, tau))
    assert bounded.crossing_chance <= bound
    assert path_weight(careful, bounded.path.vertices) > path_weight(careful, free.path.vertices)
    # MC-LBC samples on E[c] + λ·r, one λ > 0 for every cell
    risk = -np.log1p(-np.where(tau < COST.tau_min, 1 - 1e-9, p))
    added = (inputs.costs - careful)[risk > 1e-6] / risk[risk > 1e-6]
    assert added.min() > 0 and np.ptp(added) <= 1e-6 * added.max()


def test_the_chance_bound_needs_expected_cost_and_a_chance_below_one(received_low_delta):
    grid = received_low_delta[0]
    with pytest.raises(ValueError, match="crossing_chance bounds the hidden-obstacle model's p"):
        UgvPlanner(grid, PlannerConfig(crossing_chance=0.02))
    with pytest.raises(ValueError, match=r"crossing_chance must be in \[0, 1\), not 1.0"):
        UgvPlanner(grid, PlannerConfig(obstacle_risk=True, crossing_chance=1.0))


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
        colour_only.probability(
            np.full((4, 4), 0.5), np.full((4, 4), 0.2), GREY_FIELD[:40, :40], 0.1, "grey"
        )


def test_the_fit_takes_no_samples_from_tiles_that_did_not_arrive():
    from pathsc_apps.experiments.hidden_obstacles import Collection, Received

    tau = np.full((3, 4), 0.8)
    tau[0, 0] = 0.05  # read as blocked: no sample either way
    reference = np.full((3, 4), 0.8)
    reference[:, 3] = 0.02  # the right column is an obstacle on the original
    lost = np.zeros((3, 4), bool)
    lost[1:, 3] = True  # two of its cells belong to a tile that did not arrive
    seen = np.zeros((3, 4, len(IMAGE_FEATURES)), np.float32)

    def samples(arrived: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        received = Received("m", "rgb", "r", tau, reference, np.full((3, 4), 0.3), seen, arrived)
        return Collection([received]).samples("rgb", COST.tau_min)

    inputs, targets = samples(~lost)
    assert len(inputs) == len(targets) == 9 and targets.sum() == 1  # 11 open, 2 lost
    inputs, targets = samples(np.ones((3, 4), bool))  # control: every tile arrived
    assert len(inputs) == len(targets) == 11 and targets.sum() == 3


def drawn(logits: np.ndarray, slope: float, intercept: float, seed: int) -> np.ndarray:
    """0/1 outcomes whose chance is σ(slope · logit + intercept)."""
    chance = 1.0 / (1.0 + np.exp(-(slope * logits + intercept)))
    return (np.random.default_rng(seed).random(logits.shape) < chance).astype(np.float64)


def test_platt_recovers_the_over_confidence_it_is_fitted_on():
    from pathsc_apps.experiments.mlp_fit import fit_platt

    logits = np.random.default_rng(1).normal(-4.0, 2.5, 200_000)
    slope, intercept = fit_platt(logits, drawn(logits, 0.7, -0.5, 2))
    assert slope == pytest.approx(0.7, abs=0.03) and intercept == pytest.approx(-0.5, abs=0.1)
    # Control: outcomes the logits already describe leave them as they are.
    slope, intercept = fit_platt(logits, drawn(logits, 1.0, 0.0, 3))
    assert slope == pytest.approx(1.0, abs=0.03) and intercept == pytest.approx(0.0, abs=0.1)


def test_platt_weights_count_as_repeated_samples():
    from pathsc_apps.experiments.mlp_fit import fit_platt

    logits = np.random.default_rng(4).normal(-2.0, 1.5, 4_000)
    targets = drawn(logits, 0.6, 0.3, 5)
    twice = np.arange(4_000) < 1_000  # the first thousand weigh 2, as if sent twice
    weighted = fit_platt(logits, targets, np.where(twice, 2.0, 1.0))
    repeated = fit_platt(
        np.concatenate([logits, logits[twice]]), np.concatenate([targets, targets[twice]])
    )
    assert weighted == pytest.approx(repeated, rel=1e-4)
    assert weighted != pytest.approx(fit_platt(logits, targets), rel=1e-3)


def test_platt_needs_both_classes_and_matching_lengths():
    from pathsc_apps.experiments.mlp_fit import fit_platt

    logits = np.linspace(-5.0, 1.0, 50)
    with pytest.raises(ValueError, match="needs both classes"):
        fit_platt(logits, np.zeros(50))
    with pytest.raises(ValueError, match="needs both classes"):
        fit_platt(logits, np.ones(50))
    with pytest.raises(ValueError, match="50 logits, 49 targets and 50 weights"):
        fit_platt(logits, np.zeros(49))


def test_recalibration_folds_the_fitted_platt_map_into_each_network():
    from pathsc.allocation.hidden_obstacles import HiddenObstacleModel, model_inputs
    from pathsc.mlp import TanhMlp
    from pathsc_apps.experiments.hidden_obstacles import (
        Collection,
        Received,
        recalibrate,
        without_recalibration,
    )

    network = load_hidden_obstacles().networks["rgb"]
    rng = np.random.default_rng(6)
    tau = rng.uniform(COST.tau_min, 1.0, (200, 200))  # every cell open and arrived
    sigma = rng.uniform(0.05, 0.4, (200, 200))
    seen = rng.uniform(0.0, 0.6, (200, 200, len(IMAGE_FEATURES))).astype(np.float32)
    arrived = np.ones((200, 200), bool)
    reception = Received("m", "rgb", "r", tau, tau, sigma, seen, arrived)
    logits = network.logits(model_inputs(reception.features(COST.tau_min)))[..., 0]
    reference = np.where(drawn(logits, 0.6, -0.8, 7) > 0, 0.0, tau)  # blocked at σ(0.6 z − 0.8)
    reception = Received("m", "rgb", "r", tau, reference, sigma, seen, arrived)

    model, figures = recalibrate(HiddenObstacleModel({"rgb": network}), Collection([reception]))
    assert figures["rgb"]["cells"] == 40_000
    slope, intercept = figures["rgb"]["slope"], figures["rgb"]["intercept"]
    assert slope == pytest.approx(0.6, abs=0.03) and intercept == pytest.approx(-0.8, abs=0.1)
    p = model.probability_of(reception.features(COST.tau_min), tau, COST.tau_min, "rgb")
    np.testing.assert_allclose(p, 1.0 / (1.0 + np.exp(-(slope * logits + intercept))), rtol=1e-4)
    rescaled = model.networks["rgb"]
    assert isinstance(rescaled, TanhMlp) and rescaled.hidden_weight is network.hidden_weight
    # --measure-only undoes the fold to remeasure the network before it.
    undone = without_recalibration(model, figures).networks["rgb"]
    inputs = model_inputs(reception.features(COST.tau_min))
    np.testing.assert_allclose(undone.logits(inputs), network.logits(inputs), atol=1e-4)


def test_the_shipped_models_maps_are_apart_from_each_other_and_the_evaluation():
    from pathsc_apps.experiments.map_sets import EVALUATION_SEEDS

    document = json.loads(SHIPPED_MODEL.read_text())
    fitted, recalibrated = set(document["training_maps"]), set(document["recalibration_maps"])
    held_out = set(document["held_out_maps"])
    assert fitted and held_out and not (fitted & recalibrated or fitted & held_out)
    assert not recalibrated & held_out
    evaluated = {f"{preset}-{seed}" for preset, seeds in EVALUATION_SEEDS.items() for seed in seeds}
    assert not (fitted | recalibrated | held_out) & evaluated
    # Recalibrated on maps, per camera, or not at all (the shipped model: README says why).
    cameras = set(document["recalibration"])
    assert cameras == (set(document["model"]["networks"]) if recalibrated else set())


def test_sample_weights_keep_obstacles_and_routes_and_give_routes_their_share():
    from pathsc_apps.experiments.hidden_obstacles import NEGATIVE_SHARE, sample_weights

    rng = np.random.default_rng(8)
    targets = (rng.random(50_000) < 0.01).astype(np.float64)
    visits = np.where(rng.random(50_000) < 0.05, rng.integers(1, 6, 50_000), 0).astype(float)
    kept, plain = sample_weights(targets, np.zeros(50_000), np.random.default_rng(9))
    # Every cell alike: the weights sum to about the cells there are (Horvitz-Thompson).
    assert kept[targets > 0].all()
    assert plain.sum() == pytest.approx(50_000, rel=0.02)
    assert set(np.unique(plain)) == {1.0, 1.0 / NEGATIVE_SHARE}
    kept, weights = sample_weights(targets, visits, np.random.default_rng(9), route_share=0.4)
    assert kept[(targets > 0) | (visits > 0)].all()
    on_route = visits[kept] > 0
    base = np.where((targets[kept] > 0) | on_route, 1.0, 1.0 / NEGATIVE_SHARE)
    route = weights - 0.6 * base  # what the routes add, in proportion to their visits
    assert route[~on_route] == pytest.approx(0.0, abs=1e-12)
    assert route.sum() == pytest.approx(0.4 * weights.sum())
    ratio = route[on_route] / visits[kept][on_route]
    assert ratio == pytest.approx(np.full(on_route.sum(), ratio[0]))
    # Control: route_share 0 leaves the routes' cells at weight 1, not their visits.
    _, unweighted = sample_weights(targets, visits, np.random.default_rng(9))
    assert unweighted == pytest.approx(base)


def test_sample_weights_refuse_a_share_they_cannot_give():
    from pathsc_apps.experiments.hidden_obstacles import sample_weights

    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"route_share must lie in \[0, 1\), got 1.0"):
        sample_weights(np.zeros(10), np.ones(10), rng, route_share=1.0)
    with pytest.raises(ValueError, match="no sample lies on a route"):
        sample_weights(np.zeros(10), np.zeros(10), rng, route_share=0.5)


def test_route_visits_count_the_routes_through_a_fords_cell():
    from pathsc.allocation.hidden_obstacles import HiddenObstacleModel
    from pathsc_apps.experiments.hidden_obstacles import Received, route_visits

    # A river across the map, with one cell the reception shows open (a ford it painted
    # over); on the original the river has a bridge elsewhere, so start/goal pairs exist.
    tau = np.full((60, 60), 0.9)
    tau[30, :] = 0.05
    tau[30, 20] = 0.9  # the received ford
    reference = tau.copy()
    reference[30, 20] = 0.05
    reference[30, 45] = 0.9  # the original's bridge
    seen = np.full((60, 60, len(IMAGE_FEATURES)), 0.4, np.float32)
    arrived = np.ones((60, 60), bool)
    reception = Received("ford", "rgb", "r", tau, reference, np.full(tau.shape, 0.2), seen, arrived)
    # A guide that suspects nothing (every logit −20): expected cost plans as plain cost does.
    trusting = load_hidden_obstacles().networks["rgb"].rescaled(0.0, -20.0)
    visits = route_visits(HiddenObstacleModel({"rgb": trusting}), reception, COST, pairs=3)
    # Start and goal lie in opposite corners, across the river: every plain and expected-cost
    # route takes the received ford, none the bridge the reception does not show.
    assert visits[30, 20] == 6
    assert visits[30, 45] == 0
    # Each route counts each of its cells once: the plain routes, planned here, twice over.
    lengths = 0
    for pair in range(3):
        s, g = choose_endpoints(
            reference >= COST.tau_min, derive_seed("hidden-obstacles-route-pair", "ford", pair)
        )
        lengths += len(shortest_path(COST.vertex_costs(tau), s, g).vertices)
    assert visits.sum() == 2 * lengths
