"""Monte Carlo sampling of start-goal paths by eq. (16), made goal-directed.

Eq. (16) moves from u to an unvisited neighbour v with probability ∝ 1/(w(u, v) + ι). On a
150x150 grid such a self-avoiding walk almost never reaches the goal, so the walk here also
pays for detours. With h the exact cost-to-go (a reverse Dijkstra inside the sampling region)
the reduced cost r(u, v) = w(u, v) + h(v) − h(u) ≥ 0 is what a step wastes against the best
continuation (0 along every shortest path). The transition weight is

    q(u, v) = 1 / (w(u, v) + γ·r(u, v) + ι)

γ = 0 is eq. (16) exactly; γ > 0 keeps its preference for cheap edges among steps that make
progress and makes a step back (r ≈ 2w) about 1 + 2γ times less likely than a step forward
of the same cost. Everything is scale-free: w, r and ι (relative to the mean edge weight)
all scale with κ², so q's normalised probabilities do not.

Walks are self-avoiding. A chosen neighbour that was visited already is redrawn exactly
among the unvisited ones; a walk with none left is a dead end and is dropped (counted in
``attempted``). Walks are also bounded in steps. The walks themselves run compiled
(:mod:`pathsc.allocation.walk_kernels`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np

from pathsc.planning import neighbour_table


@dataclass(frozen=True)
class Region:
    """The vertices a sampler may use, with their neighbour table in local indices."""

    vertices: np.ndarray  # (n,) flat grid indices, sorted
    neighbours: np.ndarray  # (n, 8) local indices, −1 where off the grid or outside

    @classmethod
    def of(cls, shape: tuple[int, int], mask: np.ndarray | None = None) -> Region:
        table = neighbour_table(*shape)
        if mask is None:
            return cls(np.arange(shape[0] * shape[1]), table)
        vertices = np.flatnonzero(mask)
        local = np.full(shape[0] * shape[1] + 1, -1, dtype=np.int32)  # slot −1 stays −1
        local[vertices] = np.arange(len(vertices), dtype=np.int32)
        return cls(vertices, local[table[vertices]])

    def local_index(self, flat: int) -> int:
        position = int(np.searchsorted(self.vertices, flat))
        if position >= len(self.vertices) or self.vertices[position] != flat:
            raise ValueError(f"vertex {flat} lies outside the sampling region")
        return position


@dataclass(frozen=True)
class SampledPaths:
    """Complete start-goal paths, concatenated: path j is ``vertices[offsets[j]:offsets[j+1]]``."""

    vertices: np.ndarray  # flat grid indices
    offsets: np.ndarray
    attempted: int

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def path(self, j: int) -> np.ndarray:
        return self.vertices[self.offsets[j] : self.offsets[j + 1]]

    def sums(self, per_vertex: np.ndarray) -> np.ndarray:
        """Σ over each path's vertices of a per-vertex quantity (grid-shaped or flat)."""
        if len(self) == 0:
            return np.zeros(0)
        values = np.asarray(per_vertex).ravel()[self.vertices]
        return np.add.reduceat(values, self.offsets[:-1])


def load_kernels() -> ModuleType:
    """The compiled walk kernels (:mod:`pathsc.allocation.walk_kernels`), imported on first
    use: numba and the kernels' cache cost a process about 0.8 s and tens of MB, which only
    the process that samples should pay. An adaptive planner calls this when it is made, so
    that the cost falls at a node's start and not inside its first callback."""
    from pathsc.allocation import walk_kernels

    return walk_kernels


def sample_paths(
    costs: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    n_paths: int,
    rng: np.random.Generator,
    region: Region | None = None,
    goal_pull: float = 4.0,
    iota_rel: float = 1e-9,
    max_steps: int | None = None,
) -> SampledPaths:
    """Sample ``n_paths`` walks from ``start`` toward ``goal``; return those that arrive."""
    cols = costs.shape[1]
    region = region or Region.of(costs.shape)
    source = region.local_index(start[0] * cols + start[1])
    target = region.local_index(goal[0] * cols + goal[1])
    c = np.ascontiguousarray(costs.ravel()[region.vertices], dtype=np.float64)
    # A writeable C-ordered copy where needed: the compiled functions take exactly that type.
    neighbours = np.require(region.neighbours, np.int32, ["C", "W"])

    # h: exact cost-to-go to the goal inside the region (w is symmetric).
    kernels = load_kernels()
    h = kernels.cost_to_go(c, neighbours, target)
    reachable = np.isfinite(h)
    q, cumulative = kernels.transition_weights(
        c, np.where(reachable, h, 0.0), reachable, neighbours, float(goal_pull), float(iota_rel)
    )

    if source == target:  # the trivial path, once per walk
        return SampledPaths(
            np.full(n_paths, region.vertices[source], np.int64),
            np.arange(n_paths + 1, dtype=np.int64),
            n_paths,
        )
    if not reachable[source]:
        return SampledPaths(np.zeros(0, np.int64), np.zeros(1, np.int64), n_paths)
    if max_steps is None:
        # Generous against the optimal path's step count, which Chebyshev distance bounds below.
        max_steps = 4 * max(abs(goal[0] - start[0]), abs(goal[1] - start[1])) + 64

    # Two uniforms per walk and step from the caller's generator, so that a walk depends on
    # the seed alone: one picks the next vertex, the other redraws it when it was visited.
    draws = rng.random((2, n_paths, max_steps), dtype=np.float32)
    local, lengths = kernels.walk(cumulative, q, neighbours, source, target, draws[0], draws[1])
    complete = lengths > 0
    offsets = np.concatenate([[0], np.cumsum(lengths[complete])]).astype(np.int64)
    rows = np.repeat(np.flatnonzero(complete), lengths[complete])
    columns = np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], lengths[complete])
    return SampledPaths(region.vertices[local[rows, columns]], offsets, n_paths)
