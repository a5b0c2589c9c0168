"""The UGV planner's stages: each reads and changes one :class:`PlanningState` in turn.

:class:`~pathsc.planner.ugv.UgvPlanner` runs its τ stages (which change the traversability
map the route is planned on) and then its cost stages (which change the vertex costs the
route solver reads). The paper's planner is τ̂ from the received map, :class:`UnseenCells`
and the cost (κ/τ̂)². Our extensions are stages added to it, in this order:

- :class:`ObstacleHints` (τ): the UAVs' own reading of which cells of their tiles are
  obstacles overrides τ̂ before anything else reads it (:mod:`pathsc.traversability.hints`);
- :class:`ObstacleChance` (τ): the hidden-obstacle model's p that a cell is an obstacle on
  the ground, asked of this epoch's own reception, the kind it was fitted on;
- :class:`EpochFusion` (τ): τ̂ fused over the epochs received, each weighted by its tiles'
  σ_τ² (:mod:`pathsc.traversability.fusion`); with :class:`ObstacleChance` before it, p is
  pooled beside τ̂ (a cell an epoch reads as blocked counting 1), not asked of the fused
  map, which the model never saw;
- :class:`ExpectedCost` (cost): E[c] = (1 − p)·c + p·c_blocked, unseen cells priced at the
  map's expected obstacle share (:mod:`pathsc.planner.hidden_obstacles`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pathsc.allocation import LinkState
from pathsc.allocation.frontier import refreshed_tiles
from pathsc.allocation.perturbation import PerturbationModel
from pathsc.planner.hidden_obstacles import (
    HiddenObstacleModel,
    expected_costs,
    unseen_obstacle_share,
)
from pathsc.planning import CostModel
from pathsc.tiling import TileGrid
from pathsc.traversability.fusion import TraversabilityFusion
from pathsc.traversability.hints import apply_hints

# p of a cell read as blocked, in the route's crossing risk: certain, kept below 1 so that
# r = −log(1 − p) stays finite
CERTAIN = 1.0 - 1e-9


@dataclass
class PlanningState:
    """What one epoch's planning has made so far; stages read and replace its fields.

    ``tau``: the traversability map the route is planned on; ``unknown``: its cells no
    reception has delivered (held at ``unknown_tau``); ``p_blocked``: the chance that each
    cell is an obstacle on the ground (set by :class:`ObstacleChance`); ``costs``: vertex
    costs, set from ``tau`` before the cost stages run; ``risk``: −log(1 − p) per cell, the
    route's crossing risk (set by :class:`ExpectedCost`)."""

    image: np.ndarray
    arrived: np.ndarray  # (n²,) tiles received this epoch
    delta_sent: np.ndarray  # (n²,) δ each tile was sent at, NaN where it did not arrive
    link: LinkState
    owners: np.ndarray  # tile of each cell
    tau: np.ndarray
    unknown: np.ndarray
    hints: np.ndarray | None = None
    commanded: np.ndarray | None = None  # the δ_k the previous epoch asked for
    p_blocked: np.ndarray | None = None
    costs: np.ndarray | None = None
    risk: np.ndarray | None = None


class Stage(Protocol):
    """One step of the planner: changes ``state`` in place."""

    def apply(self, state: PlanningState) -> None: ...


def delta_or_full(delta_sent: np.ndarray) -> np.ndarray:
    """δ as sent, with tiles that did not arrive (NaN) read as sent at δ = 1."""
    return np.where(np.isfinite(delta_sent), delta_sent, 1.0)


def cell_sigma(
    perturbation: PerturbationModel, owners: np.ndarray, delta_sent: np.ndarray, link: LinkState
) -> np.ndarray:
    """σ_τ per cell: that of its tile (``owners``) as sent (tiles that did not arrive: as at
    δ = 1)."""
    sent = delta_or_full(delta_sent)
    sigma = np.sqrt(perturbation.tau_variance(link.codec, sent, link.snr_db, link.channel))
    return sigma[owners]


@dataclass(frozen=True)
class ObstacleHints:
    """τ stage: the UAVs' obstacle hints, where they sent them, override τ̂'s verdicts."""

    tau_min: float

    def apply(self, state: PlanningState) -> None:
        if state.hints is not None:
            state.tau = apply_hints(state.tau, state.hints, self.tau_min)


@dataclass(frozen=True)
class UnseenCells:
    """τ stage (the paper's): cells of tiles that did not arrive take ``unknown_tau``."""

    unknown_tau: float

    def apply(self, state: PlanningState) -> None:
        state.tau[state.unknown] = self.unknown_tau


@dataclass(frozen=True)
class ObstacleChance:
    """τ stage: the hidden-obstacle model's p per cell, of this epoch's reception."""

    model: HiddenObstacleModel
    perturbation: PerturbationModel
    tau_min: float
    sensor: str
    cell_px: int

    def apply(self, state: PlanningState) -> None:
        sigma = cell_sigma(self.perturbation, state.owners, state.delta_sent, state.link)
        state.p_blocked = self.model.probability(
            state.tau, sigma, state.image, self.tau_min, self.sensor, self.cell_px
        )


class EpochFusion:
    """τ stage: τ̂ fused with the epochs received before (and p pooled beside it when an
    :class:`ObstacleChance` ran first). A tile sent above the δ the planner commanded
    restarts its cells: its UAV reported a changed capture. Cells no epoch has delivered
    become unknown."""

    def __init__(
        self, grid: TileGrid, perturbation: PerturbationModel, tau_min: float, unknown_tau: float
    ) -> None:
        self.grid, self.perturbation = grid, perturbation
        self.tau_min, self.unknown_tau = tau_min, unknown_tau
        self.fusion: TraversabilityFusion | None = None

    def apply(self, state: PlanningState) -> None:
        if self.fusion is None or self.fusion.owners.shape != state.owners.shape:
            self.fusion = TraversabilityFusion(state.owners, self.grid.count)
        link = state.link
        sent = delta_or_full(state.delta_sent)
        variance = self.perturbation.tau_variance(link.codec, sent, link.snr_db, link.channel)
        restart = None
        if state.commanded is not None:
            restart = state.arrived & refreshed_tiles(sent, state.commanded)
        read_blocked = None
        if state.p_blocked is not None:  # a cell this epoch reads as blocked counts 1
            read_blocked = np.where(state.tau < self.tau_min, 1.0, state.p_blocked)
        tau = self.fusion.update(
            state.tau, np.maximum(variance, 1e-8), state.arrived, restart, read_blocked
        )
        if read_blocked is not None:
            state.p_blocked = np.nan_to_num(self.fusion.pooled_blocked())
        state.unknown = np.isnan(tau)
        tau[state.unknown] = self.unknown_tau
        state.tau = tau


@dataclass(frozen=True)
class ExpectedCost:
    """Cost stage: the expected cost given hidden obstacles, and the crossing risk the
    planner reports the route's chance from. Unseen ground is priced at the map's expected
    obstacle share of what was seen (a lost tile hides obstacles as often as a received one
    holds them)."""

    cost: CostModel

    def apply(self, state: PlanningState) -> None:
        if state.p_blocked is None or state.costs is None:
            raise ValueError("expected cost needs an ObstacleChance stage before it")
        p = state.p_blocked
        seen = ~state.unknown
        p[state.unknown] = unseen_obstacle_share(p, state.tau, self.cost.tau_min, seen)
        state.costs = expected_costs(state.costs, p, self.cost.blocked_cost)
        blocked = state.tau < self.cost.tau_min
        state.risk = -np.log1p(-np.where(blocked, CERTAIN, np.minimum(p, CERTAIN)))
