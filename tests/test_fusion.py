"""Fused planning: the precision-weighted mean by hand, restarts on changes beyond what two
receptions differ by (a change within it as the control), the obstacle probability pooled
with the same weights and restarts, tiles that did not arrive, the planner restarting a tile
its UAV reported changed, the fused map of real Path-SC receptions against each epoch alone,
and the failure paths."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.allocation import LinkState
from pathsc.allocation.perturbation import default_perturbation
from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.config import SystemConfig
from pathsc.link import Uplink
from pathsc.maps import generate_map
from pathsc.pipeline import send_map
from pathsc.planner import PlannerConfig, UgvPlanner
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.traversability.fusion import TraversabilityFusion
from pathsc_apps.experiments.map_sets import calibration_seed

# Two tiles side by side, two cells each: tile 0 owns column 0, tile 1 column 1.
OWNERS = np.array([[0, 1], [0, 1]])
ALL = np.ones(2, bool)
LINK = LinkState("path_sc", 12.0, "awgn")


def test_the_fused_value_is_the_precision_weighted_mean():
    fusion = TraversabilityFusion(OWNERS, 2, change_z=100.0)  # no change restarts here
    fusion.update(np.full((2, 2), 0.2), np.array([0.01, 0.04]), ALL)
    fused = fusion.update(np.full((2, 2), 0.8), np.array([0.03, 0.04]), ALL)
    # tile 0: (0.2/0.01 + 0.8/0.03) / (1/0.01 + 1/0.03) = 0.35; tile 1: equal weights
    np.testing.assert_allclose(fused[:, 0], 0.35)
    np.testing.assert_allclose(fused[:, 1], 0.5)


def test_a_change_beyond_what_receptions_differ_by_restarts_the_cell():
    fusion = TraversabilityFusion(OWNERS, 2)
    variance = np.full(2, 0.01)
    fusion.update(np.full((2, 2), 0.6), variance, ALL)
    # Two receptions differ by σ = sqrt(0.01 + 0.01) ≈ 0.141; 3.29 σ ≈ 0.465.
    tau = np.array([[0.05, 0.25], [0.6, 0.6]])  # cell (0, 0) flooded; (0, 1) within 3.29 σ
    fused = fusion.update(tau, variance, ALL)
    assert fused[0, 0] == pytest.approx(0.05)  # the flood, not its mean with the field
    assert fused[0, 1] == pytest.approx(0.425)  # the control: a difference it explains

    # The fused value's own spread narrows the test: a difference of 0.4 is within
    # 3.29 σ ≈ 0.465 after one reception, beyond 3.29 · sqrt(0.01 + 0.01 / 3) ≈ 0.380 after three.
    def after(receptions: int) -> float:
        fusion = TraversabilityFusion(OWNERS, 2)
        for _ in range(receptions):
            fusion.update(np.full((2, 2), 0.6), variance, ALL)
        return float(fusion.update(np.full((2, 2), 0.2), variance, ALL)[0, 0])

    assert after(1) == pytest.approx(0.4)  # averaged: (0.6 + 0.2) / 2
    assert after(3) == pytest.approx(0.2)  # restarted


def test_a_restarted_tile_forgets_and_a_missing_tile_keeps_its_fused_value():
    fusion = TraversabilityFusion(OWNERS, 2)
    variance = np.full(2, 0.01)
    first = fusion.update(np.full((2, 2), 0.7), variance, np.array([True, False]))
    assert np.isnan(first[:, 1]).all()  # tile 1 never arrived: nothing is known there
    fused = fusion.update(np.full((2, 2), 0.3), variance, np.array([False, True]), restart=ALL)
    np.testing.assert_allclose(fused[:, 0], 0.7)  # missing now: kept, restart or not
    np.testing.assert_allclose(fused[:, 1], 0.3)
    fused = fusion.update(np.full((2, 2), 0.5), variance, ALL, restart=np.array([1, 0]))
    np.testing.assert_allclose(fused[:, 0], 0.5)  # restarted: the new reception alone
    np.testing.assert_allclose(fused[:, 1], 0.4)  # the control: averaged


def test_the_obstacle_probability_is_pooled_with_the_same_weights_and_restarts():
    fusion = TraversabilityFusion(OWNERS, 2, change_z=100.0)  # no change restarts here
    fusion.update(np.full((2, 2), 0.6), np.array([0.01, 0.04]), ALL, p_blocked=np.full((2, 2), 0.1))
    fusion.update(np.full((2, 2), 0.6), np.array([0.03, 0.04]), ALL, p_blocked=np.full((2, 2), 0.5))
    # tile 0: (0.1/0.01 + 0.5/0.03) / (1/0.01 + 1/0.03) = 0.2; tile 1: equal weights, 0.3
    np.testing.assert_allclose(fusion.pooled_blocked()[:, 0], 0.2)
    np.testing.assert_allclose(fusion.pooled_blocked()[:, 1], 0.3)

    fusion = TraversabilityFusion(OWNERS, 2)
    variance = np.full(2, 0.01)
    fusion.update(np.full((2, 2), 0.6), variance, ALL, p_blocked=np.full((2, 2), 0.4))
    tau = np.array([[0.05, 0.6], [0.6, 0.6]])  # cell (0, 0) changed beyond noise: restarts
    fusion.update(tau, variance, np.array([True, False]), p_blocked=np.full((2, 2), 1.0))
    np.testing.assert_allclose(fusion.pooled_blocked(), [[1.0, 0.4], [0.7, 0.4]])
    # (0, 0) the new epoch's alone; (1, 0) the control, averaged; tile 1 did not arrive: kept


def test_malformed_inputs_are_refused_with_what_was_wrong():
    fusion = TraversabilityFusion(OWNERS, 2)
    good = dict(variance=np.full(2, 0.01), received=ALL)
    with pytest.raises(ValueError, match=r"received needs one value per tile \(2,\), got \(3,\)"):
        fusion.update(np.zeros((2, 2)), **{**good, "received": np.ones(3, bool)})
    with pytest.raises(ValueError, match=r"restart needs one value per tile \(2,\), got \(\)"):
        fusion.update(np.zeros((2, 2)), **good, restart=np.bool_(True))
    with pytest.raises(ValueError, match=r"tau has shape \(3, 2\), the grid \(2, 2\)"):
        fusion.update(np.zeros((3, 2)), **good)
    with pytest.raises(ValueError, match="variance must be positive on every tile"):
        fusion.update(np.zeros((2, 2)), **{**good, "variance": np.array([0.01, np.nan])})
    with pytest.raises(ValueError, match="cell owners must index 1 tiles"):
        TraversabilityFusion(OWNERS, 1)
    with pytest.raises(ValueError, match=r"change_z must be positive, not 0\.0"):
        TraversabilityFusion(OWNERS, 2, change_z=0.0)
    with pytest.raises(ValueError, match=r"p_blocked has shape \(1, 2\), the grid \(2, 2\)"):
        fusion.update(np.zeros((2, 2)), **good, p_blocked=np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"p_blocked must be in \[0, 1\] on every cell"):
        fusion.update(np.zeros((2, 2)), **good, p_blocked=np.full((2, 2), 1.5))
    with pytest.raises(ValueError, match="no p_blocked was given to pool"):
        fusion.pooled_blocked()
    assert np.isnan(fusion.estimate()).all()  # nothing refused was fused
    fusion.update(np.zeros((2, 2)), **good)
    with pytest.raises(ValueError, match="p_blocked must be given in every epoch or in none"):
        fusion.update(np.zeros((2, 2)), **good, p_blocked=np.zeros((2, 2)))
    pooled = TraversabilityFusion(OWNERS, 2)
    pooled.update(np.zeros((2, 2)), **good, p_blocked=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="p_blocked must be given in every epoch or in none"):
        pooled.update(np.zeros((2, 2)), **good)


def test_the_planner_restarts_a_tile_its_uav_reported_changed():
    image = generate_map(600, seed=calibration_seed(40), preset="mixed").image
    grid = TileGrid(600, 600, 4)
    changed = image.copy()
    changed[grid.bounds(0)] = image[grid.bounds(15)]  # tile 0's ground is another now
    owners = grid.cell_owners(60, 60)

    def fused_tile_zero(raised: bool) -> tuple[np.ndarray, np.ndarray]:
        config = PlannerConfig(fuse_epochs=True, start=(30, 2), goal=(30, 57), seed=2)
        planner = UgvPlanner(grid, config)
        first = planner.plan(0, image, np.ones(16, bool), np.full(16, 0.5), LINK)
        sent = first.delta_next.copy()
        if raised:
            sent[0] = min(1.0, sent[0] + 0.3)  # what a UAV that saw a change sends
        second = planner.plan(1, changed, np.ones(16, bool), sent, LINK)
        alone = estimate_traversability(changed, 10)
        return second.tau[owners == 0], alone[owners == 0]

    fused, alone = fused_tile_zero(raised=True)
    np.testing.assert_allclose(fused, alone, rtol=1e-6)
    fused, alone = fused_tile_zero(raised=False)  # the control: cells within noise average
    assert not np.allclose(fused, alone, rtol=1e-6)


def test_fused_receptions_estimate_the_ground_better_than_the_last_epoch_alone():
    """Real Path-SC receptions of a held-out map at three δ mixes: the fused τ̂ is closer (mean
    absolute error) to the original's τ than the last epoch's own, which the paper's UGV
    plans on; the control is that fusing one reception changes nothing."""
    image = generate_map(1500, seed=calibration_seed(41), preset="urban").image
    grid = TileGrid(1500, 1500, 4)
    truth = estimate_traversability(image, 10)
    codec = load_transceiver("path_sc")
    uplink = Uplink(ChannelConfig("awgn", 12.0), "ldpc", seed=7)
    fusion = TraversabilityFusion(grid.cell_owners(*truth.shape), grid.count)
    rng = np.random.default_rng(3)
    perturbation = default_perturbation()
    errors = []
    for epoch in range(3):
        delta = rng.choice([0.2, 0.5, 0.9], grid.count)
        received = send_map(codec, grid, image, delta, uplink, epoch, (0, "fusion-test"))
        tau = estimate_traversability(received.assembled.image, 10)
        fused = fusion.update(
            tau,
            perturbation.tau_variance("path_sc", delta, 12.0, "awgn"),
            np.ones(grid.count, bool),
        )
        errors.append((float(np.abs(tau - truth).mean()), float(np.abs(fused - truth).mean())))
    assert errors[0][1] == pytest.approx(errors[0][0])
    single, fused_error = errors[-1]
    assert fused_error < 0.97 * single, errors


def test_the_system_setting_reaches_the_planner():
    assert SystemConfig(fuse_epochs=True).planner_config().fuse_epochs
    assert not SystemConfig().planner_config().fuse_epochs
