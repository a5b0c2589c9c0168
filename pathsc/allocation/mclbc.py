"""MC-LBC δ_k allocation with offline precompute and windowed online update (Algorithm 1).

Per epoch, on the received traversability τ̂_t:

1. p̂*_t = Dijkstra on Ĝ_t; the vertex cost variance Var(c_u) comes from the perturbation
   model at the δ_k the vertex's tile was sent with (``pathsc.allocation.perturbation``).
2. Monte Carlo paths by eq. (16), goal-directed (``pathsc.allocation.sampler``).
3. For each path, W(p) = Σ_{v∈p} c_v (the paper's "sum of vertex weights"; eq. 1's edge form
   is 2W − c_s − c_t, the same for every path up to a shared constant and factor, so z is
   unchanged), Δw_j = W(p̂*) − W(p_j), σ²_p = Σ_{v∈p} Var(c_v), z = Δw_j / sqrt(σ²_{p̂*} +
   σ²_{p_j}) (eq. 9) and ξ = |z|φ(z). Paths with ξ ≥ h are kept.
4. ψ_u: how often u lies on a kept path, divided by the number of kept paths (a frequency,
   so that offline and online estimates from different numbers of paths are comparable).
   Ψ_k = Σ_{u in tile k} ψ_u (eq. 17). Where no sampled path is kept, our reading (the paper
   leaves Ψ ≡ 0 open, and eq. (19) then gives every tile the same δ): p̂*_t itself is the one
   path known to matter, ψ_u = 1 on it (``route_when_none_kept``). It happens when the
   received map reads false obstacles across the way, p̂*_t crosses one and every walk crosses
   more: on the development maps with the learned estimator, 64 of 392 Path-SC loops at
   12 dB AWGN ended on a uniform δ (``out/dev_learned`` at c412bff), and those are the maps
   whose route most needs its tiles resent.
5. δ_k by eq. (19) with scale-free constants (the paper leaves Ψ_h and ϱ open): with the
   shares s_k = Ψ_k / Σ_j Ψ_j, Ψ_h is the mean share 1/n² and ϱ = steepness / std(s), so δ
   depends on how a tile compares with the others, not on the number of paths or on κ.
   δ is clipped to [δ_min, δ_max]. With a budget (target mean δ̄), Ψ_h is instead the value
   (found by bisection) at which the mean clipped δ equals δ̄, which bounds the data volume.
6. Route first (``route_delta``, our extension, off by default): the tiles p̂*_t crosses are
   sent at least at ``route_delta``, whatever eq. (19) gave them, so that the route the UGV
   is about to drive is seen at (near) full fidelity in the next epoch. Without a budget the
   other tiles keep eq. (19)'s δ, so the data volume grows; with one, they share what the
   budget leaves (bisection again) down to δ_min, and the budget holds: where the route's
   tiles at ``route_delta`` and the others at δ_min would exceed it, the route's tiles share
   what the others at δ_min leave (still above the budget's mean, since δ_min is below it).

Offline/online (Algorithm 1): ``offline`` samples over the whole map of a prior snapshot and
stores ψ^off. ``online`` at epoch t builds the corridor C_t (vertices within r_c of p̂*_t),
the frontier F_t (the paper's {u : |τ̂_t(u) − τ̂_{t−1}(u)| > tol}, or by default the changes
that channel noise and δ changes do not explain: ``pathsc.allocation.frontier``), the window
W_t = N_r(C_t ∪ F_t), and
samples only inside W_t. Our reading of eq. (22), ψ̃ = ψ^off + Δψ^on: the increment is what
the fresh window estimate changes, Δψ^on = ψ^on − ψ^off on W_t and 0 elsewhere, so ψ̃ is the
fresh estimate inside the window and the offline one outside it. The online work (window
graph, reverse Dijkstra, walks) is proportional to |W_t|, not |V|.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from pathsc.allocation.frontier import (
    FRONTIER_RULES,
    EpochLink,
    NoiseLevels,
    noise_frontier,
    refreshed_tiles,
)
from pathsc.allocation.perturbation import (
    AnalyticPerturbation,
    LinkState,
    PerturbationModel,
    vertex_cost_variance,
)
from pathsc.allocation.priority import priority, z_scores
from pathsc.allocation.sampler import Region, SampledPaths, sample_paths
from pathsc.planning import CostModel, PlannedPath, shortest_path
from pathsc.tiling import TileGrid

Cell = tuple[int, int]


@dataclass(frozen=True)
class AllocationParams:
    n_paths: int = 256
    goal_pull: float = 200.0  # γ of the sampler; 0 is eq. (16) alone
    step_factor: float = 1.6  # walks longer than this x p̂*'s steps are dropped
    xi_threshold: float = 0.05  # h; ξ ≤ 1/sqrt(2πe) ≈ 0.242
    corridor_radius: int = 4  # r_c, cells
    window_radius: int = 3  # r, cells
    frontier_rule: str = "noise"  # F_t: "noise" (changes the link does not explain), "paper"
    frontier_tolerance: float = 1e-3  # "paper": |Δτ| that makes a vertex part of F_t
    frontier_sigma_change: float = 0.2  # "noise": relative σ_τ² change that marks a tile
    delta_min: float = 0.1
    delta_max: float = 1.0
    steepness: float = 2.0  # ϱ · std(s)
    budget: float | None = None  # target mean δ, or None
    paper_variance: bool = True  # σ²_{p*} + σ²_{pj} (eq. 7); False: shared vertices cancel
    route_delta: float | None = None  # least δ of the tiles p̂*_t crosses, or None
    route_when_none_kept: bool = True  # ψ = 1 on p̂*_t when no sampled path is kept

    def __post_init__(self) -> None:
        if not 0 < self.delta_min <= self.delta_max <= 1:
            raise ValueError(
                f"need 0 < δ_min <= δ_max <= 1, got {self.delta_min}, {self.delta_max}"
            )
        if self.budget is not None and not self.delta_min <= self.budget <= self.delta_max:
            raise ValueError(f"budget {self.budget} outside [δ_min, δ_max]")
        if self.n_paths < 1:
            raise ValueError("n_paths must be positive")
        route = self.route_delta
        if route is not None and not self.delta_min <= route <= self.delta_max:
            raise ValueError(
                f"route_delta {self.route_delta} outside [δ_min, δ_max] = "
                f"[{self.delta_min}, {self.delta_max}]"
            )
        if self.frontier_rule not in FRONTIER_RULES:
            raise ValueError(f"frontier_rule must be one of {FRONTIER_RULES}")


@dataclass(frozen=True)
class EpochInputs:
    """What the UGV knows at one epoch, as the allocator reads it."""

    tau: np.ndarray  # τ̂_t on the received map (grid shape)
    start: Cell
    goal: Cell
    delta: np.ndarray  # (n²,) the δ_k each tile was sent at
    link: LinkState
    optimal: PlannedPath | None = None  # p̂*_t when the caller has it already
    # The vertex costs the UGV plans on, when not the paper's (κ/τ̂)² of ``tau`` (grid shape)
    costs: np.ndarray | None = None

    def frontier_view(self) -> EpochLink:
        return EpochLink(np.array(self.tau, np.float32), np.asarray(self.delta, float), self.link)


@dataclass(frozen=True)
class AllocationResult:
    delta: np.ndarray  # (n²,) per UAV
    tile_importance: np.ndarray  # Ψ_k (n²,)
    psi: np.ndarray  # ψ̃ per vertex (grid shape)
    shortest_path: PlannedPath
    paths_sampled: int
    paths_complete: int
    paths_kept: int
    window_vertices: int
    total_vertices: int
    mode: str  # "offline" or "online"
    window: np.ndarray | None = None  # W_t (grid shape, bool) of an online epoch


@dataclass
class MCLBCAllocator:
    """Stateful allocator across epochs: offline ψ^off, then windowed online updates."""

    tiles: TileGrid
    cost_model: CostModel = field(default_factory=CostModel)
    perturbation: PerturbationModel = field(default_factory=AnalyticPerturbation)
    params: AllocationParams = field(default_factory=AllocationParams)
    seed: int = 0

    noise_levels: NoiseLevels = field(default_factory=NoiseLevels.shipped)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._psi_offline: np.ndarray | None = None
        self._previous: EpochLink | None = None
        self._commanded: np.ndarray | None = None  # the δ_k this allocator last handed out

    def reseed(self, seed: int | list[int]) -> None:
        """Restart the sampler's random stream, e.g. per epoch, for order-free reproducibility."""
        self._rng = np.random.default_rng(seed)

    @property
    def has_offline(self) -> bool:
        return self._psi_offline is not None

    def offline(self, inputs: EpochInputs) -> AllocationResult:
        """Sample over the whole map of a prior snapshot; store ψ^off and the snapshot."""
        context = self._epoch(inputs)
        paths = self._sample(context, Region.of(inputs.tau.shape))
        psi = self._lbc(context, paths)
        self._psi_offline = psi
        self.remember(inputs)
        return self._commands(self._result(context, psi, paths, inputs.tau.size, "offline"))

    def online(self, inputs: EpochInputs) -> AllocationResult:
        """One epoch of Algorithm 1; runs ``offline`` first when there is no ψ^off yet."""
        tau = inputs.tau
        if self._psi_offline is None or self._psi_offline.shape != tau.shape:
            return self.offline(inputs)
        context = self._epoch(inputs)
        window = self.window(inputs, context.optimal.vertices)
        paths = self._sample(context, Region.of(tau.shape, window))
        psi = self._psi_offline.copy()
        psi[window] = self._lbc(context, paths)[window]
        self.remember(inputs)
        result = self._result(context, psi, paths, int(window.sum()), "online")
        return self._commands(replace(result, window=window))

    def remember(self, inputs: EpochInputs) -> None:
        """Make this epoch the snapshot t − 1 that the next frontier F_t is measured against.
        A snapshot given from outside carries no command: until this allocator hands out δ
        again, no tile counts as sent above its command."""
        self._previous = inputs.frontier_view()
        self._commanded = None

    def _commands(self, result: AllocationResult) -> AllocationResult:
        self._commanded = result.delta.copy()
        return result

    def window(self, inputs: EpochInputs, path: np.ndarray) -> np.ndarray:
        """W_t = N_r(C_t ∪ F_t) as a boolean grid (Chebyshev distances, i.e. grid cells)."""
        p = self.params
        corridor = np.zeros(inputs.tau.shape, dtype=np.uint8)
        corridor[path[:, 0], path[:, 1]] = 1
        corridor = _dilate(corridor, p.corridor_radius)
        frontier = self.frontier(inputs).astype(np.uint8)
        return _dilate(corridor | frontier, p.window_radius).astype(bool)

    def frontier(self, inputs: EpochInputs) -> np.ndarray:
        """F_t against the last epoch this allocator saw (:mod:`pathsc.allocation.frontier`)."""
        tau, previous = np.asarray(inputs.tau), self._previous
        if previous is None or previous.tau.shape != tau.shape:
            return np.ones(tau.shape, dtype=bool)
        if self.params.frontier_rule == "paper":
            return np.abs(tau - previous.tau) > self.params.frontier_tolerance
        owners = self.tiles.cell_owners(*tau.shape)
        frontier = noise_frontier(
            inputs.frontier_view(),
            previous,
            owners,
            self.noise_levels,
            self.perturbation,
            self.params.frontier_sigma_change,
        )
        if self._commanded is None:
            return frontier
        return frontier | refreshed_tiles(inputs.delta, self._commanded)[owners]

    # -- one epoch ---------------------------------------------------------------------

    def _epoch(self, inputs: EpochInputs) -> _Epoch:
        tau, start, goal, link = inputs.tau, inputs.start, inputs.goal, inputs.link
        delta = np.asarray(inputs.delta, float)
        if delta.shape != (self.tiles.count,):
            raise ValueError(
                f"delta must have one value per UAV ({self.tiles.count}), got shape {delta.shape}"
            )
        if inputs.costs is None:
            costs = self.cost_model.vertex_costs(tau)
        elif inputs.costs.shape != tau.shape:
            raise ValueError(f"costs have shape {inputs.costs.shape}, τ̂ has {tau.shape}")
        else:
            costs = np.asarray(inputs.costs, np.float64)
        owners = self.tiles.cell_owners(*tau.shape)
        tau_variance = self.perturbation.tau_variance(link.codec, delta, link.snr_db, link.channel)[
            owners
        ]
        variance = vertex_cost_variance(
            tau, tau_variance, self.cost_model.kappa, self.cost_model.tau_min
        )
        optimal = inputs.optimal
        if optimal is None:
            optimal = shortest_path(costs, start, goal)
        elif tuple(optimal.vertices[0]) != tuple(start) or tuple(optimal.vertices[-1]) != tuple(
            goal
        ):
            raise ValueError("the given shortest path does not join start and goal")
        return _Epoch(costs, variance, owners, optimal, start, goal)

    def _sample(self, context: _Epoch, region: Region) -> SampledPaths:
        p = self.params
        max_steps = int(np.ceil(p.step_factor * len(context.optimal.vertices)))
        return sample_paths(
            context.costs,
            context.start,
            context.goal,
            p.n_paths,
            self._rng,
            region=region,
            goal_pull=p.goal_pull,
            max_steps=max_steps,
        )

    def _lbc(self, context: _Epoch, paths: SampledPaths) -> np.ndarray:
        """ψ per vertex: frequency on the kept paths (those with ξ ≥ h)."""
        kept = self.kept_paths(context, paths)
        psi = np.zeros(context.costs.size)
        if kept.size:
            is_kept = np.zeros(len(paths), dtype=bool)
            is_kept[kept] = True
            members = paths.vertices[np.repeat(is_kept, np.diff(paths.offsets))]
            psi += np.bincount(members, minlength=context.costs.size) / kept.size
        elif self.params.route_when_none_kept:  # p̂*_t, the one path known to matter
            route = context.optimal.vertices
            psi[route[:, 0] * context.costs.shape[1] + route[:, 1]] = 1.0
        context.kept = int(kept.size)
        return psi.reshape(context.costs.shape)

    def kept_paths(self, context: _Epoch, paths: SampledPaths) -> np.ndarray:
        """Indices of the sampled paths with ξ ≥ h."""
        if len(paths) == 0:
            return np.zeros(0, dtype=np.int64)
        optimal = context.optimal.vertices
        costs, variance = context.costs.ravel(), context.variance.ravel()
        flat_optimal = optimal[:, 0] * context.costs.shape[1] + optimal[:, 1]
        gap = costs[flat_optimal].sum() - paths.sums(costs)
        var_optimal = variance[flat_optimal].sum()
        var_paths = paths.sums(variance)
        if not self.params.paper_variance:
            # Exact under independence: vertices shared with p̂* cancel in Δŵ (eq. 6).
            on_optimal = np.zeros(costs.size)
            on_optimal[flat_optimal] = variance[flat_optimal]
            shared = paths.sums(on_optimal)
            var_paths = var_paths - shared
            var_optimal = var_optimal - shared
        xi = priority(z_scores(gap, var_optimal, var_paths))
        return np.flatnonzero(xi >= self.params.xi_threshold)

    def _result(self, context, psi, paths, window_vertices, mode) -> AllocationResult:
        importance = np.bincount(
            context.owners.ravel(), weights=psi.ravel(), minlength=self.tiles.count
        )
        delta = delta_from_importance(importance, self.params)
        if self.params.route_delta is not None:
            on_route = self.tiles.crossed_by(context.optimal.vertices, *context.costs.shape)
            delta = route_first_delta(delta, importance, on_route, self.params)
        return AllocationResult(
            delta=delta,
            tile_importance=importance,
            psi=psi,
            shortest_path=context.optimal,
            paths_sampled=paths.attempted,
            paths_complete=len(paths),
            paths_kept=context.kept,
            window_vertices=window_vertices,
            total_vertices=int(context.costs.size),
            mode=mode,
        )


@dataclass
class _Epoch:
    costs: np.ndarray
    variance: np.ndarray
    owners: np.ndarray
    optimal: PlannedPath
    start: Cell
    goal: Cell
    kept: int = 0


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    if radius <= 0:
        return mask
    return cv2.dilate(mask, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8))


def delta_from_importance(importance: np.ndarray, params: AllocationParams) -> np.ndarray:
    """δ_k = 1 / (1 + exp(ϱ(Ψ_h − Ψ_k))) on importance shares, clipped (eq. 19)."""
    importance = np.asarray(importance, float)
    total = importance.sum()
    low, high = params.delta_min, params.delta_max
    if total <= 0 or np.ptp(importance) == 0:
        # Nothing tells the tiles apart: every UAV gets the same δ.
        level = params.budget if params.budget is not None else (low + high) / 2
        return np.full(importance.shape, level)
    share = importance / total
    rho = params.steepness / share.std()

    def allocate(reference: float) -> np.ndarray:
        return np.clip(1.0 / (1.0 + np.exp(rho * (reference - share))), low, high)

    if params.budget is None:
        return allocate(share.mean())
    # Mean δ falls as Ψ_h rises: bisect Ψ_h until the mean meets the budget.
    lo, hi = share.min() - 50 / rho, share.max() + 50 / rho
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if allocate(mid).mean() > params.budget:
            lo = mid
        else:
            hi = mid
    return allocate(0.5 * (lo + hi))


def route_first_delta(
    delta: np.ndarray, importance: np.ndarray, on_route: np.ndarray, params: AllocationParams
) -> np.ndarray:
    """Step 6 of the module docstring: the route's tiles at least ``params.route_delta``; with
    a budget, the other tiles re-allocated by eq. (19) to what it leaves, and the route's
    tiles lowered to a common level where even the others at δ_min leave too little."""
    if params.route_delta is None:
        return np.asarray(delta, float)
    out = np.asarray(delta, float).copy()
    out[on_route] = np.maximum(out[on_route], params.route_delta)
    others = ~on_route
    if params.budget is None:
        return out
    total = out.size * params.budget
    if not others.any():
        # Every tile is on the route: nothing to prefer, eq. (19) at the budget stands.
        return np.asarray(delta, float)
    floor = others.sum() * params.delta_min  # the least the other tiles can be sent at
    if out[on_route].sum() + floor > total:
        # The route alone would break the budget: its tiles share what the others at δ_min
        # leave, in equal parts (above the budget's mean, since δ_min is below it).
        out[on_route] = (total - floor) / on_route.sum()
        out[others] = params.delta_min
        return out
    left = (total - out[on_route].sum()) / others.sum()
    share = float(np.clip(left, params.delta_min, params.delta_max))
    out[others] = delta_from_importance(importance[others], replace(params, budget=share))
    return out
