"""The UGV's per-epoch planning: traversability, Dijkstra and the next δ_k, timed.

The paper's planner (Section V): τ̂ from the received map, cells of tiles that did not arrive
at ``unknown_tau`` (a configurable cost: pessimistic values steer the route around unseen
ground, optimistic ones across it), vertex costs (κ/τ̂)², Dijkstra, then MC-LBC for the next
δ_k. Our extensions are stages (:mod:`pathsc.planner.stages`) that the configuration adds:
``obstacle_risk`` plans, and MC-LBC samples, on the expected cost given hidden obstacles;
``fuse_epochs`` on τ̂ fused over the epochs received; obstacle hints apply whenever the UAVs
sent them. Both options off is the paper's planner.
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
from pathsc.allocation.frontier import NoiseLevels
from pathsc.allocation.perturbation import (
    PerturbationModel,
    calibrated_file,
    default_perturbation,
)
from pathsc.allocation.sampler import load_kernels
from pathsc.planner.hidden_obstacles import SHIPPED_MODEL, load_hidden_obstacles
from pathsc.planner.stages import (
    EpochFusion,
    ExpectedCost,
    ObstacleChance,
    ObstacleHints,
    PlanningState,
    Stage,
    UnseenCells,
    cell_sigma,
    delta_or_full,
)
from pathsc.planning import (
    CostModel,
    PlannedPath,
    choose_endpoints,
    grid_graph,
    path_risk,
    shortest_path,
)
from pathsc.tiling import TileGrid
from pathsc.traversability import DEFAULT_ESTIMATOR, estimate_traversability

Cell = tuple[int, int]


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
    obstacle_risk: bool = False  # plan on the expected cost given hidden obstacles
    fuse_epochs: bool = False  # plan on τ̂ fused over the epochs received so far
    sensor: str = "rgb"  # the UAVs' camera: which land-cover cues the estimator reads
    estimator: str = DEFAULT_ESTIMATOR  # how τ is read from the received map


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


def planner_stages(
    grid: TileGrid, config: PlannerConfig, perturbation: PerturbationModel
) -> tuple[tuple[Stage, ...], tuple[Stage, ...]]:
    """The τ stages and the cost stages that ``config`` asks for, in the order they run."""
    tau_min = config.cost.tau_min
    tau_stages: list[Stage] = [ObstacleHints(tau_min), UnseenCells(config.unknown_tau)]
    cost_stages: list[Stage] = []
    if config.obstacle_risk:
        # The model is a statistic of the estimator's τ̂, so each estimator has its own file
        model = load_hidden_obstacles(calibrated_file(SHIPPED_MODEL, config.estimator))
        chance = ObstacleChance(model, perturbation, tau_min, config.sensor, config.cell_px)
        tau_stages.append(chance)
        cost_stages.append(ExpectedCost(config.cost))
    if config.fuse_epochs:
        tau_stages.append(EpochFusion(grid, perturbation, tau_min, config.unknown_tau))
    return tuple(tau_stages), tuple(cost_stages)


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
        self.perturbation = perturbation or default_perturbation(self.config.estimator)
        self.tau_stages, self.cost_stages = planner_stages(grid, self.config, self.perturbation)
        self.allocator = MCLBCAllocator(
            grid,
            self.config.cost,
            self.perturbation,
            self.config.allocation,
            seed=self.config.seed,
            noise_levels=NoiseLevels.shipped(self.config.estimator),
        )
        self.start, self.goal = self.config.start, self.config.goal
        self._commanded: np.ndarray | None = None  # the δ_k the last epoch asked for
        if self.config.adaptive:
            load_kernels()  # the sampler's compiled walks: loaded now, not in the first epoch
        if self.config.estimator == "learned":
            # torch and the model: now, not in the first epoch's deadline (imported here, as
            # the configuration, which --help reads, imports this module)
            from pathsc.traversability.landcover import load_landcover

            load_landcover()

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
        t0 = time.perf_counter()
        state = self.perceive(image, received, delta_sent, link, hints)
        t1 = time.perf_counter()
        state.costs = c.cost.vertex_costs(state.tau)
        for stage in self.cost_stages:
            stage.apply(state)
        graph = grid_graph(state.costs)
        t2 = time.perf_counter()
        if self.start is None or self.goal is None:
            self.start, self.goal = choose_endpoints(c.cost.traversable(state.tau), c.endpoint_seed)
        path = shortest_path(state.costs, self.start, self.goal, graph=graph)
        crossing_chance = None
        if state.risk is not None:
            crossing_chance = float(-np.expm1(-path_risk(state.risk, path.vertices)))
        t3 = time.perf_counter()
        timings = {
            "traversability": (t1 - t0) * 1e3,
            "graph": (t2 - t1) * 1e3,
            "dijkstra": (t3 - t2) * 1e3,
        }
        allocation = None
        delta_next = delta_or_full(delta_sent)
        importance = np.zeros(self.grid.count)
        if c.adaptive:
            allocation = self.allocate(epoch, state, path)
            delta_next, importance = allocation.delta, allocation.tile_importance
            self._commanded = delta_next.copy()
            timings["allocation"] = (time.perf_counter() - t3) * 1e3
        return PlanResult(
            epoch,
            state.tau,
            path,
            self.start,
            self.goal,
            delta_next,
            importance,
            allocation,
            timings,
            crossing_chance,
        )

    def perceive(
        self,
        image: np.ndarray,
        received: np.ndarray,
        delta_sent: np.ndarray,
        link: LinkState,
        hints: np.ndarray | None,
    ) -> PlanningState:
        """τ̂ of the received map, then the τ stages."""
        c = self.config
        tau = estimate_traversability(image, c.cell_px, sensor=c.sensor, estimator=c.estimator)
        owners = self.grid.cell_owners(*tau.shape)
        arrived = np.asarray(received, bool)
        state = PlanningState(
            image, arrived, delta_sent, link, owners, tau, ~arrived[owners], hints, self._commanded
        )
        for stage in self.tau_stages:
            stage.apply(state)
        return state

    def cell_sigma(
        self, delta_sent: np.ndarray, link: LinkState, shape: tuple[int, int]
    ) -> np.ndarray:
        """σ_τ per cell of a (rows, columns) grid, from its tile as sent."""
        return cell_sigma(self.perturbation, self.grid.cell_owners(*shape), delta_sent, link)

    def allocate(self, epoch: int, state: PlanningState, path: PlannedPath) -> AllocationResult:
        """MC-LBC's next δ_k, sampled on the costs the route was planned on."""
        c = self.config
        delta_sent = state.delta_sent
        finite = np.isfinite(delta_sent)
        sent = np.where(finite, delta_sent, np.nanmean(delta_sent) if finite.any() else 1.0)
        self.allocator.reseed([c.seed, epoch])
        assert self.start is not None and self.goal is not None
        inputs = EpochInputs(
            state.tau, self.start, self.goal, sent, state.link, optimal=path, costs=state.costs
        )
        return self.allocator.online(inputs)
