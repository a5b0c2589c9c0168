"""The UGV planner's stages, one by one, and the order the configuration puts them in."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.allocation import LinkState
from pathsc.planner import PlannerConfig, planner_stages
from pathsc.planner.hidden_obstacles import expected_costs, load_hidden_obstacles
from pathsc.planner.stages import (
    CERTAIN,
    EpochFusion,
    ExpectedCost,
    ObstacleChance,
    ObstacleHints,
    PlanningState,
    UnseenCells,
    cell_sigma,
)
from pathsc.planning import CostModel
from pathsc.tiling import TileGrid
from pathsc.traversability.hints import HINT_BLOCKED, HINT_OPEN, HINT_UNKNOWN

LINK = LinkState("path_sc", 12.0, "awgn")
GRID = TileGrid(40, 40, 2)  # 2 x 2 tiles over 4 x 4 cells of 10 px
OWNERS = GRID.cell_owners(4, 4)


class _SigmaByDelta:
    """σ_τ 0.2 below δ 0.5, 0.01 above: a perturbation model with known answers."""

    def tau_variance(self, codec, delta, snr_db, channel):
        return np.where(np.asarray(delta) < 0.5, 0.2**2, 0.01**2)


def _state(tau: np.ndarray, arrived=(True, True, True, True), **fields) -> PlanningState:
    arrived = np.asarray(arrived)
    delta = np.where(arrived, fields.pop("delta", 1.0), np.nan)
    return PlanningState(
        np.zeros((40, 40, 3), np.uint8),
        arrived,
        delta,
        LINK,
        OWNERS,
        np.asarray(tau, np.float64).copy(),
        ~arrived[OWNERS],
        **fields,
    )


def test_hints_override_the_reading_and_no_hints_change_nothing():
    tau = np.full((4, 4), 0.8)
    tau[0, 0] = 0.05
    hints = np.full((4, 4), HINT_UNKNOWN, np.int8)
    hints[1, 1] = HINT_BLOCKED
    hints[0, 0] = HINT_OPEN
    state = _state(tau, hints=hints)
    ObstacleHints(0.1).apply(state)
    assert state.tau[1, 1] < 0.1 and state.tau[0, 0] == pytest.approx(0.1)
    assert state.tau[2, 2] == 0.8
    control = _state(tau)
    ObstacleHints(0.1).apply(control)
    np.testing.assert_array_equal(control.tau, tau)


def test_unseen_cells_take_unknown_tau_and_seen_ones_keep_theirs():
    state = _state(np.full((4, 4), 0.9), arrived=(True, False, True, True))
    UnseenCells(0.5).apply(state)
    assert np.all(state.tau[OWNERS == 1] == 0.5)
    assert np.all(state.tau[OWNERS != 1] == 0.9)


def test_cell_sigma_reads_each_cells_tile_as_sent():
    delta = np.array([0.1, 1.0, 1.0, np.nan])  # tile 3 lost: read as sent at δ = 1
    sigma = cell_sigma(_SigmaByDelta(), OWNERS, delta, LINK)
    np.testing.assert_allclose(sigma, np.where(OWNERS == 0, 0.2, 0.01))


def test_the_obstacle_chance_is_the_shipped_models_on_this_reception():
    image = np.random.default_rng(3).integers(0, 256, (40, 40, 3), dtype=np.uint8)
    tau = np.random.default_rng(4).uniform(0.2, 1.0, (4, 4))
    model = load_hidden_obstacles()

    def chance(delta: float) -> np.ndarray:
        state = _state(tau, delta=delta)
        state.image = image
        ObstacleChance(model, _SigmaByDelta(), 0.1, "rgb", 10).apply(state)
        return state.p_blocked

    # σ_τ of the tile as sent: 0.2 at δ 0.1 (the perturbation model's answer)
    expected = model.probability(tau, np.full((4, 4), 0.2), image, 0.1, "rgb", 10)
    np.testing.assert_allclose(chance(0.1), expected)
    # Control: the same map sent at δ 1 (σ_τ 0.01) reads other chances
    assert not np.allclose(chance(1.0), expected)


def test_expected_cost_prices_hidden_and_unseen_obstacles():
    cost = CostModel()
    tau = np.full((4, 4), 0.8)
    tau[3, 3] = 0.05  # read as blocked
    state = _state(tau, arrived=(False, True, True, True))
    state.p_blocked = np.full((4, 4), 0.1)
    state.costs = cost.vertex_costs(tau)
    plain = state.costs.copy()
    ExpectedCost(cost).apply(state)
    seen = OWNERS != 0
    # Unseen cells: the seen cells' expected obstacle share (blocked ones count 1)
    share = np.mean(np.where(tau[seen] < cost.tau_min, 1.0, 0.1))
    assert state.p_blocked[0, 0] == pytest.approx(share)
    expected = expected_costs(plain, state.p_blocked, cost.blocked_cost)
    np.testing.assert_allclose(state.costs, expected)
    assert state.risk[3, 3] == pytest.approx(-np.log1p(-CERTAIN))
    assert state.risk[2, 2] == pytest.approx(-np.log1p(-0.1))


def test_expected_cost_without_an_obstacle_chance_is_refused():
    state = _state(np.full((4, 4), 0.8))
    state.costs = CostModel().vertex_costs(state.tau)
    with pytest.raises(ValueError, match="expected cost needs an ObstacleChance stage before it"):
        ExpectedCost(CostModel()).apply(state)


def test_fusion_averages_epochs_by_precision_and_pools_the_obstacle_chance():
    fusion = EpochFusion(GRID, _SigmaByDelta(), 0.1, 0.5)
    first = _state(np.full((4, 4), 0.6), delta=1.0)  # σ 0.01
    first.p_blocked = np.full((4, 4), 0.2)
    fusion.apply(first)
    np.testing.assert_allclose(first.tau, 0.6)
    second = _state(np.full((4, 4), 0.61), delta=1.0)
    second.p_blocked = np.full((4, 4), 0.4)
    fusion.apply(second)
    # Equal precisions: the mean of the two readings and of the two chances
    np.testing.assert_allclose(second.tau, 0.605)
    np.testing.assert_allclose(second.p_blocked, 0.3)
    # A tile neither epoch delivered is unknown, at unknown_tau
    fresh = EpochFusion(GRID, _SigmaByDelta(), 0.1, 0.5)
    lost = _state(np.full((4, 4), 0.6), arrived=(True, True, True, False))
    fresh.apply(lost)
    assert np.all(lost.tau[OWNERS == 3] == 0.5) and np.all(lost.unknown == (OWNERS == 3))


def test_the_configuration_chooses_the_stages_and_their_order():
    def kinds(**options):
        tau, cost = planner_stages(GRID, PlannerConfig(**options), _SigmaByDelta())
        return [type(s).__name__ for s in tau], [type(s).__name__ for s in cost]

    # The paper's planner: the hints (a no-op without them) and the unseen cells only
    assert kinds() == (["ObstacleHints", "UnseenCells"], [])
    assert kinds(fuse_epochs=True) == (["ObstacleHints", "UnseenCells", "EpochFusion"], [])
    # Expected cost asks this epoch's reception before fusion pools it
    assert kinds(fuse_epochs=True, obstacle_risk=True) == (
        ["ObstacleHints", "UnseenCells", "ObstacleChance", "EpochFusion"],
        ["ExpectedCost"],
    )
