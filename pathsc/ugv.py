"""The UGV's per-epoch planning: traversability, Dijkstra and the next δ_k, timed.

Cells of tiles that did not arrive get τ = ``unknown_tau`` (a configurable cost: pessimistic
values steer the route around unseen ground, optimistic ones across it).

Risk-aware planning (``risk_z`` > 0, our extension, not the paper's): the UGV knows how each
tile was sent (δ_k, SNR, channel) and the calibrated σ_τ² that this perturbs τ̂ by. It plans
on the lower confidence bound τ̂ − z·σ_τ instead of τ̂, so that a cell a low-δ reconstruction
smoothed into "open ground" costs what it might really cost; MC-LBC samples on the same
costs. ``risk_z`` = 0 is the paper's plain cost (κ/τ̂)².

Expected-cost planning (``obstacle_risk``, our extension): a low-δ reconstruction can erase
an obstacle outright, a bias that σ_τ does not model. The UGV then plans, and MC-LBC samples,
on E[c] = (1 − p)·c + p·c_blocked, p the learned probability that the cell is an obstacle on
the ground given what was received (:mod:`pathsc.allocation.hidden_obstacles`); cells of
tiles not received take p = the expected obstacle share of the cells that were, so that a
lost tile is not cheaper to cross than ground the UGV has seen. Both extensions may be
combined; both off is the paper's planner.

Chance-constrained planning (``crossing_chance`` = α > 0, with expected cost; our extension):
the expected cost is the Bayes choice for the mean route weight, and it will cross a river
cell with p = 0.005 when the detour costs more than 0.005 · c_blocked. A fleet that must not
hit obstacles wants a bound instead: the route's chance of crossing a hidden obstacle,
1 − Π_v (1 − p_v) over its cells, at most α. With r_v = −log(1 − p_v) that is Σ_v r_v ≤
−log(1 − α), an additive constraint, and the planner takes the cheapest route on the
expected cost that keeps it (:func:`pathsc.planning.constrained_shortest_path`), or the
least-risk route where none does. Cells read as blocked count p = 1. MC-LBC samples on the
Lagrangian costs E[c] + λ·r of the chosen route's λ, so it weighs tiles by the same trade;
λ is 0, and everything as expected cost alone, on maps where the cheapest route already
keeps the bound; where no route keeps it, MC-LBC samples on the expected cost, since the
least-risk route's λ (risk alone deciding) would drown the costs it compares.

Obstacle hints (our extension, :mod:`pathsc.traversability.hints`): where the UAVs sent
their own reading of which cells of their tiles are obstacles, τ̂ takes its verdicts before
anything else reads it (plan, MC-LBC, fusion, the hidden-obstacle model).

Fused planning (``fuse_epochs``, our extension): the UGV plans on τ̂ fused over the epochs
it received (:mod:`pathsc.traversability.fusion`), each epoch weighted by its tiles' σ_τ²,
changes of the scene restarting the cells they touch; MC-LBC reads the same fused map. With
expected cost too, p is asked of each epoch's own reception and pooled beside τ̂ (a cell the
epoch reads as blocked counting 1), not asked of the fused map, which the model never saw.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pathsc.allocation import (
    AllocationParams,
    AllocationResult,
    EpochInputs,
    LinkState,
    MCLBCAllocator,
)
from pathsc.allocation.frontier import refreshed_tiles
from pathsc.allocation.hidden_obstacles import (
    HiddenObstacleModel,
    expected_costs,
    load_hidden_obstacles,
    unseen_obstacle_share,
)
from pathsc.allocation.perturbation import PerturbationModel, default_perturbation
from pathsc.allocation.sampler import load_kernels
from pathsc.planning import (
    CostModel,
    PlannedPath,
    choose_endpoints,
    constrained_shortest_path,
    grid_graph,
    path_risk,
    shortest_path,
)
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.traversability.fusion import TraversabilityFusion
from pathsc.traversability.hints import apply_hints

Cell = tuple[int, int]
# p of a cell read as blocked, in the route's crossing risk: certain, kept below 1 so that
# r = −log(1 − p) stays finite
_CERTAIN = 1.0 - 1e-9


@dataclass(frozen=True)
class PlannerConfig:
    cell_px: int = 10
    cost: CostModel = field(default_factory=CostModel)
    unknown_tau: float = 0.5
    allocation: AllocationParams = field(default_factory=AllocationParams)
    adaptive: bool = True  # run MC-LBC (Path-SC); off for the fixed-ratio baselines
    start: Cell | None = None
    goal: Cell | None = None
    endpoint_seed: int = 0
    seed: int = 0
    risk_z: float = 0.0  # plan on τ̂ − z·σ_τ (0: the paper's plain cost)
    obstacle_risk: bool = False  # plan on the expected cost given hidden obstacles
    fuse_epochs: bool = False  # plan on τ̂ fused over the epochs received so far
    # With obstacle_risk: the most chance the route may have of crossing a hidden obstacle
    crossing_chance: float = 0.0  # 0: no bound (expected cost alone)
    sensor: str = "rgb"  # the UAVs' camera: which land-cover cues the estimator reads


@dataclass
class PlanResult:
    epoch: int
    tau: np.ndarray
    path: PlannedPath
    start: Cell
    goal: Cell
    delta_next: np.ndarray  # (n²,)
    tile_importance: np.ndarray  # Ψ_k (n²,)
    allocation: AllocationResult | None
    timings_ms: dict[str, float]
    # With expected cost: the model's chance that the route crosses a hidden obstacle
    crossing_chance: float | None = None

    @property
    def ugv_ms(self) -> float:
        return sum(self.timings_ms.values())


class UgvPlanner:
    def __init__(
        self,
        grid: TileGrid,
        config: PlannerConfig | None = None,
        perturbation: PerturbationModel | None = None,
    ) -> None:
        self.grid = grid
        self.config = config or PlannerConfig()
        if not 0 < self.config.unknown_tau <= 1:
            raise ValueError("unknown_tau must be in (0, 1]")
        if not 0 <= self.config.risk_z <= 10:
            raise ValueError(f"risk_z must be in [0, 10], not {self.config.risk_z}")
        if not 0 <= self.config.crossing_chance < 1:
            raise ValueError(
                f"crossing_chance must be in [0, 1), not {self.config.crossing_chance}"
            )
        if self.config.crossing_chance and not self.config.obstacle_risk:
            raise ValueError(
                "crossing_chance bounds the hidden-obstacle model's p: it needs obstacle_risk"
            )
        self.perturbation = perturbation or default_perturbation()
        self.hidden_obstacles: HiddenObstacleModel | None = (
            load_hidden_obstacles() if self.config.obstacle_risk else None
        )
        self.allocator = MCLBCAllocator(
            grid,
            self.config.cost,
            self.perturbation,
            self.config.allocation,
            seed=self.config.seed,
        )
        self.start, self.goal = self.config.start, self.config.goal
        self.fusion: TraversabilityFusion | None = None
        self._commanded: np.ndarray | None = None  # the δ_k the last epoch asked for
        if self.config.adaptive:
            load_kernels()  # the sampler's compiled walks: loaded now, not in the first epoch

    def plan(
        self,
        epoch: int,
        image: np.ndarray,
        received: np.ndarray,
        delta_sent: np.ndarray,
        link: LinkState,
        hints: np.ndarray | None = None,
    ) -> PlanResult:
        """Plan on one received map; ``delta_sent`` is NaN on tiles that did not arrive;
        ``hints``: the UAVs' obstacle hints per cell, where they sent them."""
        c = self.config
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        tau = estimate_traversability(image, c.cell_px, sensor=c.sensor)
        if hints is not None:  # the UAVs' own reading of their obstacles overrides τ̂'s
            tau = apply_hints(tau, hints, c.cost.tau_min)
        owners = self.grid.cell_owners(*tau.shape)
        arrived = np.asarray(received, bool)
        unknown = ~arrived[owners]
        tau[unknown] = c.unknown_tau
        if c.risk_z or self.hidden_obstacles is not None:  # only the extensions read σ_τ
            sigma = self.cell_sigma(delta_sent, link, tau.shape)
        if self.hidden_obstacles is not None:
            # Of this epoch's own reception, the kind the model was fitted on (when fused too)
            p_blocked = self.hidden_obstacles.probability(
                tau, sigma, image, c.cost.tau_min, c.sensor, c.cell_px
            )
        if c.fuse_epochs:
            if self.hidden_obstacles is None:
                tau = self.fuse(tau, arrived, delta_sent, link)
            else:  # p pooled beside τ̂, a cell this epoch reads as blocked counting 1
                read_blocked = np.where(tau < c.cost.tau_min, 1.0, p_blocked)
                tau = self.fuse(tau, arrived, delta_sent, link, read_blocked)
                p_blocked = np.nan_to_num(self.fusion.pooled_blocked())  # type: ignore[union-attr]
            unknown = np.isnan(tau)  # cells no epoch has delivered yet
            tau[unknown] = c.unknown_tau
        t1 = time.perf_counter()
        timings["traversability"] = (t1 - t0) * 1e3
        planned_tau = tau
        if c.risk_z:
            planned_tau = self.risk_bound(tau, sigma, unknown)
        costs = c.cost.vertex_costs(planned_tau)
        if self.hidden_obstacles is not None:
            # Unseen ground: priced as the map's expected obstacle share of what was seen
            # (a lost tile hides obstacles as often as a received one holds them)
            p_blocked[unknown] = unseen_obstacle_share(p_blocked, tau, c.cost.tau_min, ~unknown)
            costs = expected_costs(costs, p_blocked, c.cost.blocked_cost)
        graph = grid_graph(costs)
        t2 = time.perf_counter()
        timings["graph"] = (t2 - t1) * 1e3
        if self.start is None or self.goal is None:
            self.start, self.goal = choose_endpoints(c.cost.traversable(tau), c.endpoint_seed)
        crossing_chance = None
        if self.hidden_obstacles is not None:
            risk = -np.log1p(
                -np.where(tau < c.cost.tau_min, _CERTAIN, np.minimum(p_blocked, _CERTAIN))
            )
        if c.crossing_chance:
            bounded = constrained_shortest_path(
                costs, risk, self.start, self.goal, -np.log1p(-c.crossing_chance), graph=graph
            )
            path = bounded.path
            if bounded.feasible:  # MC-LBC samples on the trade the route was chosen by
                costs = costs + bounded.multiplier * risk
        else:
            path = shortest_path(costs, self.start, self.goal, graph=graph)
        if self.hidden_obstacles is not None:
            crossing_chance = float(-np.expm1(-path_risk(risk, path.vertices)))
        t3 = time.perf_counter()
        timings["dijkstra"] = (t3 - t2) * 1e3
        allocation = None
        delta_next = _full_where_missing(delta_sent)
        importance = np.zeros(self.grid.count)
        if c.adaptive:
            sent = np.where(
                np.isfinite(delta_sent),
                delta_sent,
                np.nanmean(delta_sent) if np.isfinite(delta_sent).any() else 1.0,
            )
            self.allocator.reseed([c.seed, epoch])
            allocation = self.allocator.online(
                EpochInputs(
                    planned_tau, self.start, self.goal, sent, link, optimal=path, costs=costs
                )
            )
            delta_next, importance = allocation.delta, allocation.tile_importance
            self._commanded = delta_next.copy()
            timings["allocation"] = (time.perf_counter() - t3) * 1e3
        return PlanResult(
            epoch,
            tau,
            path,
            self.start,
            self.goal,
            delta_next,
            importance,
            allocation,
            timings,
            crossing_chance,
        )

    def fuse(
        self,
        tau: np.ndarray,
        arrived: np.ndarray,
        delta_sent: np.ndarray,
        link: LinkState,
        p_blocked: np.ndarray | None = None,
    ) -> np.ndarray:
        """This epoch's τ̂ fused with the earlier ones (NaN where no epoch delivered), with
        ``p_blocked`` pooled beside it when given. A tile sent above the δ this planner
        commanded restarts: its UAV reported a changed capture."""
        owners = self.grid.cell_owners(*tau.shape)
        if self.fusion is None or self.fusion.owners.shape != owners.shape:
            self.fusion = TraversabilityFusion(owners, self.grid.count)
        sent = _full_where_missing(delta_sent)
        variance = self.perturbation.tau_variance(link.codec, sent, link.snr_db, link.channel)
        restart = None
        if self._commanded is not None:
            restart = arrived & refreshed_tiles(sent, self._commanded)
        return self.fusion.update(tau, np.maximum(variance, 1e-8), arrived, restart, p_blocked)

    def cell_sigma(
        self, delta_sent: np.ndarray, link: LinkState, shape: tuple[int, int]
    ) -> np.ndarray:
        """σ_τ per cell: that of its tile as sent (tiles that did not arrive: as at δ = 1)."""
        sent = _full_where_missing(delta_sent)
        sigma = np.sqrt(self.perturbation.tau_variance(link.codec, sent, link.snr_db, link.channel))
        return sigma[self.grid.cell_owners(*shape)]

    def risk_bound(self, tau: np.ndarray, sigma: np.ndarray, unknown: np.ndarray) -> np.ndarray:
        """τ̂ − z·σ_τ per cell (cells of missing tiles keep ``unknown_tau``), kept in (0, 1]
        for the cost model."""
        bound = np.clip(tau - self.config.risk_z * sigma, 1e-3, 1.0)
        return np.where(unknown, tau, bound)


def _full_where_missing(delta_sent: np.ndarray) -> np.ndarray:
    """δ as sent, with tiles that did not arrive (NaN) read as sent at δ = 1."""
    return np.where(np.isfinite(delta_sent), delta_sent, 1.0)
