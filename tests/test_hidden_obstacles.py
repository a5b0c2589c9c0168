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
from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.config import SystemConfig
from pathsc.link import Uplink
from pathsc.maps import generate_map
from pathsc.metrics import compare_paths
from pathsc.pipeline import send_map
from pathsc.planner import PlannerConfig, UgvPlanner
from pathsc.planner.hidden_obstacles import (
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
from pathsc.planning import CostModel, choose_endpoints, shortest_path
from pathsc.tiling import TileGrid
from pathsc.traversability import DEFAULT_ESTIMATOR, estimate_traversability
from pathsc.traversability.fusion import TraversabilityFusion
from pathsc.traversability.labels import label_traversability
from pathsc_apps.experiments.mlp_fit import roc_auc

COST = CostModel()
LINK = LinkState("path_sc", 12.0, "awgn")
GREY_FIELD = np.full((300, 400, 3), 128, np.uint8)  # a received image of 30 x 40 cells

# The shipped model: fitted on the learned estimator's τ̂ and σ² table, against the ground
# (scripts/fit_hidden_obstacles.py)
ESTIMATOR = DEFAULT_ESTIMATOR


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
    each at its own) over 12 dB AWGN: (grid, τ̂, the ground's τ*, σ_τ per cell, δ, the
    received image)."""
    aerial = generate_map(1500, seed=7, preset="rural")
    grid = TileGrid(1500, 1500, 4)
    delta = np.broadcast_to(np.asarray(delta_value, float), (grid.count,)).copy()
    uplink = Uplink(ChannelConfig("awgn", 12.0), "ldpc", 7)
    sent = send_map(load_transceiver("path_sc"), grid, aerial.image, delta, uplink, key=(7,))
    tau = estimate_traversability(sent.assembled.image, 10, estimator=ESTIMATOR)
    reference = label_traversability(aerial.labels, 10)
    planner = UgvPlanner(grid, PlannerConfig(estimator=ESTIMATOR, adaptive=False))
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
    # The learned τ̂ ranks them well itself (AUC 0.81 here); the model adds to it (0.84), of
    # 2,582 true obstacles the map reads open
    assert model_auc >= 0.80 and model_auc >= plain_auc + 0.02
    assert np.all(p[~open_] == 0.0)  # cells read as obstacles are already priced as such
    # Calibrated in the mean: the predicted count of hidden obstacles is that observed, ±10 %
    # (2,589 against 2,582 with the shipped model)
    assert 0.9 * hidden.sum() <= p[open_].sum() <= 1.1 * hidden.sum()


def test_expected_cost_routes_cross_fewer_hidden_obstacle_cells_than_plain_ones():
    # Nine benchmark maps (neither training nor calibration maps), each tile at a δ drawn
    # from the fit's mix, 12 dB AWGN, 4 pairs each, scored on the ground (one map, whose
    # corners dense woodland walls off, has no route). The Bayes choice for the mean weight
    # avoids deep crossings, not every one: on these maps its routes crossed 115 true
    # obstacle cells against the plain cost's 309, at 0.37x the mean error.
    codec = load_transceiver("path_sc")
    model = load_hidden_obstacles()
    cells = {"plain": 0, "expected": 0}
    errors: dict[str, list[float]] = {"plain": [], "expected": []}
    unroutable: list[int] = []
    for k in range(9):
        preset, seed = ("rural", "urban", "mixed")[k % 3], 7 + 10 * k
        aerial = generate_map(1500, seed=seed, preset=preset)
        grid = TileGrid(1500, 1500, 4)
        delta = np.random.default_rng(seed).choice((0.1, 0.17, 0.3, 0.5, 0.75, 1.0), grid.count)
        uplink = Uplink(ChannelConfig("awgn", 12.0), "ldpc", seed)
        image = send_map(codec, grid, aerial.image, delta, uplink, key=(seed,)).assembled.image
        tau = estimate_traversability(image, 10, estimator=ESTIMATOR)
        reference = label_traversability(aerial.labels, 10)
        sigma = UgvPlanner(grid, PlannerConfig(estimator=ESTIMATOR, adaptive=False)).cell_sigma(
            delta, LINK, tau.shape
        )
        p = model.probability(tau, sigma, image, COST.tau_min)
        original, blocked = COST.vertex_costs(reference), ~COST.traversable(reference)
        plain = COST.vertex_costs(tau)
        careful = expected_costs(plain, p, COST.blocked_cost)
        for pair in range(4):
            try:
                s, g = choose_endpoints(~blocked, 100 + pair)
            except ValueError:  # dense woodland walls every corner off: no route on the ground
                unroutable.append(seed)
                break
            best = shortest_path(original, s, g).vertices
            for rule, costs in (("plain", plain), ("expected", careful)):
                row = compare_paths(original, blocked, best, shortest_path(costs, s, g).vertices)
                cells[rule] += row.non_traversable_vertices
                errors[rule].append(row.weight_error)
    assert len(unroutable) <= 1 and len(errors["plain"]) >= 32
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
        config = PlannerConfig(
            estimator=ESTIMATOR, obstacle_risk=obstacle_risk, start=start, goal=goal, seed=1
        )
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
    config = PlannerConfig(
        estimator=ESTIMATOR, obstacle_risk=True, fuse_epochs=True, start=(5, 5), goal=(145, 145)
    )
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
    # Cells epoch 0 read as blocked and the fused τ̂ calls open (1,198 here): the pooled p
    # keeps epoch 0's evidence (median 0.57 with the shipped model); asked of the averaged
    # τ̂, the model says 0.44 (the margin is the fitted model's: 0.39 against 0.27 when it
    # was fitted on the hand-made estimator)
    outvoted = (tau_low < COST.tau_min) & (fused >= COST.tau_min)
    assert outvoted.sum() >= 5
    assert np.median(pooled[outvoted]) > 1.2 * np.median(asked_of_fused[outvoted])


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
        config = PlannerConfig(
            estimator=ESTIMATOR, obstacle_risk=obstacle_risk, start=start, goal=goal, seed=1
        )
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


def test_the_shipped_models_maps_are_apart_from_each_other_and_the_evaluation():
    from pathsc_apps.experiments.map_sets import EVALUATION_SEEDS

    document = json.loads(SHIPPED_MODEL.read_text())
    fitted, held_out = set(document["training_maps"]), set(document["held_out_maps"])
    assert fitted and held_out and not fitted & held_out
    evaluated = {f"{preset}-{seed}" for preset, seeds in EVALUATION_SEEDS.items() for seed in seeds}
    assert not (fitted | held_out) & evaluated


def test_sample_weights_keep_every_obstacle_and_weigh_the_rest_back_to_all_cells():
    from pathsc_apps.experiments.hidden_obstacles import NEGATIVE_SHARE, sample_weights

    rng = np.random.default_rng(8)
    targets = (rng.random(50_000) < 0.01).astype(np.float64)
    kept, weights = sample_weights(targets, np.random.default_rng(9))
    assert kept[targets > 0].all()
    # Control: the open cells are subsampled, not all kept.
    assert kept[targets == 0].mean() == pytest.approx(NEGATIVE_SHARE, rel=0.05)
    # The weights sum to about the cells there are (Horvitz-Thompson).
    assert weights.sum() == pytest.approx(50_000, rel=0.02)
    assert set(np.unique(weights)) == {1.0, 1.0 / NEGATIVE_SHARE}
