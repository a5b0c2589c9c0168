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
``attempted``). Walks are also bounded in steps. The walks themselves run compiled (numba):
a walk is a few hundred dependent steps, and a numpy loop that advanced all walks together
paid about a dozen array calls per step, about 10 ms per epoch whatever the window's size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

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

    def graph(self, costs: np.ndarray) -> csr_matrix:
        """The region's own graph with w(u, v) = c_u + c_v: O(|region|) to build."""
        c = costs.ravel()[self.vertices]
        valid = self.neighbours >= 0
        indptr = np.concatenate([[0], np.cumsum(valid.sum(axis=1))])
        targets = self.neighbours[valid]
        sources = np.nonzero(valid)[0]
        n = len(self.vertices)
        return csr_matrix((c[sources] + c[targets], targets, indptr), shape=(n, n))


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
    c = costs.ravel()[region.vertices]
    neighbours = region.neighbours

    # h: exact cost-to-go to the goal inside the region (w is symmetric).
    h = dijkstra(region.graph(costs), directed=True, indices=target)
    reachable = np.isfinite(h)
    q, cumulative = _transition_weights(
        c, np.where(reachable, h, 0.0), reachable, neighbours, goal_pull, iota_rel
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
    local, lengths = _walk(cumulative, q, neighbours, source, target, draws[0], draws[1])
    complete = lengths > 0
    offsets = np.concatenate([[0], np.cumsum(lengths[complete])]).astype(np.int64)
    rows = np.repeat(np.flatnonzero(complete), lengths[complete])
    columns = np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], lengths[complete])
    return SampledPaths(region.vertices[local[rows, columns]], offsets, n_paths)


@numba.njit(cache=True, nogil=True)
def _transition_weights(c, h, reachable, neighbours, goal_pull, iota_rel):  # pragma: no cover
    """q(u, v) = 1 / (w + γ·r + ι) per vertex and neighbour column, 0 where v is off the
    region or either end cannot reach the goal (such vertices are never entered), and the
    normalised cumulative weights per row in float32, whose last column is exactly 1 so
    that every draw in [0, 1) lands in some column. ι is ``iota_rel`` times the mean edge
    weight w(u, v) = c_u + c_v."""
    n, degree = neighbours.shape
    edge_sum, edges = 0.0, 0
    for u in range(n):
        for k in range(degree):
            v = neighbours[u, k]
            if v >= 0:
                edge_sum += c[u] + c[v]
                edges += 1
    iota = iota_rel * edge_sum / max(edges, 1)
    q = np.zeros((n, degree))
    cumulative = np.zeros((n, degree), dtype=np.float32)
    for u in range(n):
        total = 0.0
        if reachable[u]:
            for k in range(degree):
                v = neighbours[u, k]
                if v >= 0 and reachable[v]:
                    w = c[u] + c[v]
                    reduced = w + h[v] - h[u]  # >= 0 up to rounding: h is exact
                    q[u, k] = 1.0 / (w + goal_pull * reduced + iota)
                    total += q[u, k]
        running = 0.0
        for k in range(degree):
            running += q[u, k]
            cumulative[u, k] = running / total if total > 0.0 else 0.0
        cumulative[u, degree - 1] = 1.0
    return q, cumulative


@numba.njit(cache=True, nogil=True)
def _walk(cumulative, q, neighbours, source, target, draws, redraws):  # pragma: no cover
    """The walks, one after the other: (n_paths, max_steps + 1) local vertices and each
    walk's vertex count (0 for a walk that hit a dead end or ran out of steps).

    A step draws a column of ``cumulative`` (the first whose weight exceeds the draw). If
    that neighbour was visited, the step is drawn again exactly among the unvisited ones by
    their weights ``q``: eq. (16) renormalised over the unvisited neighbours. ``seen[v] = j``
    marks v visited by walk j, so no table is cleared between walks.
    """
    n_paths, max_steps = draws.shape
    n_local, degree = neighbours.shape
    seen = np.full(n_local, -1, dtype=np.int64)
    paths = np.empty((n_paths, max_steps + 1), dtype=np.int64)
    lengths = np.zeros(n_paths, dtype=np.int64)
    for j in range(n_paths):
        here = source
        seen[here] = j
        paths[j, 0] = here
        for step in range(max_steps):
            column = 0
            while column < degree - 1 and cumulative[here, column] <= draws[j, step]:
                column += 1
            nxt = neighbours[here, column]
            # The clamped last column can take a draw above the true total (float32): a
            # zero-weight column is redrawn like a visited one.
            if nxt < 0 or q[here, column] <= 0.0 or seen[nxt] == j:
                total = 0.0
                for k in range(degree):
                    v = neighbours[here, k]
                    if v >= 0 and seen[v] != j:
                        total += q[here, k]
                if total <= 0.0:
                    break  # a dead end: every usable neighbour was visited
                threshold = redraws[j, step] * total
                running = 0.0
                for k in range(degree):
                    v = neighbours[here, k]
                    if v >= 0 and seen[v] != j and q[here, k] > 0.0:
                        nxt = v
                        running += q[here, k]
                        if running > threshold:
                            break
            here = nxt
            seen[here] = j
            paths[j, step + 1] = here
            if here == target:
                lengths[j] = step + 2
                break
    return paths, lengths
