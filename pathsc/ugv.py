"""The UGV's per-epoch planning: traversability, Dijkstra and the next δ_k, timed.

Cells of tiles that did not arrive get τ = ``unknown_tau`` (a configurable cost: pessimistic
values steer the route around unseen ground, optimistic ones across it).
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
from pathsc.allocation.perturbation import PerturbationModel, default_perturbation
from pathsc.planning import CostModel, PlannedPath, choose_endpoints, grid_graph, shortest_path
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability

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
        self.allocator = MCLBCAllocator(
            grid,
            self.config.cost,
            perturbation or default_perturbation(),
            self.config.allocation,
            seed=self.config.seed,
        )
        self.start, self.goal = self.config.start, self.config.goal

    def plan(
        self,
        epoch: int,
        image: np.ndarray,
        received: np.ndarray,
        delta_sent: np.ndarray,
        link: LinkState,
    ) -> PlanResult:
        """Plan on one received map; ``delta_sent`` is NaN on tiles that did not arrive."""
        c = self.config
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        tau = estimate_traversability(image, c.cell_px)
        owners = self.grid.cell_owners(*tau.shape)
        unknown = ~np.asarray(received, bool)[owners]
        tau[unknown] = c.unknown_tau
        t1 = time.perf_counter()
        timings["traversability"] = (t1 - t0) * 1e3
        costs = c.cost.vertex_costs(tau)
        graph = grid_graph(costs)
        t2 = time.perf_counter()
        timings["graph"] = (t2 - t1) * 1e3
        if self.start is None or self.goal is None:
            self.start, self.goal = choose_endpoints(c.cost.traversable(tau), c.endpoint_seed)
        path = shortest_path(costs, self.start, self.goal, graph=graph)
        t3 = time.perf_counter()
        timings["dijkstra"] = (t3 - t2) * 1e3
        allocation = None
        delta_next = np.where(np.isfinite(delta_sent), delta_sent, 1.0)
        importance = np.zeros(self.grid.count)
        if c.adaptive:
            sent = np.where(
                np.isfinite(delta_sent),
                delta_sent,
                np.nanmean(delta_sent) if np.isfinite(delta_sent).any() else 1.0,
            )
            self.allocator.reseed([c.seed, epoch])
            allocation = self.allocator.online(
                EpochInputs(tau, self.start, self.goal, sent, link, optimal=path)
            )
            delta_next, importance = allocation.delta, allocation.tile_importance
            timings["allocation"] = (time.perf_counter() - t3) * 1e3
        return PlanResult(
            epoch, tau, path, self.start, self.goal, delta_next, importance, allocation, timings
        )
