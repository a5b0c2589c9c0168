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

Walks are self-avoiding. A chosen neighbour that was visited already is redrawn among the
unvisited ones; a walk with none left is a dead end and is dropped (counted in
``attempted``). Walks are also bounded in steps. All walks advance together, one numpy step
for all of them; finished and dead walks leave the active set.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    valid = neighbours >= 0
    safe = np.where(valid, neighbours, 0)
    w = c[:, None] + c[safe]
    # Vertices the goal cannot be reached from (h = inf) are never entered.
    reachable = np.isfinite(h)
    usable = valid & reachable[safe] & reachable[:, None]
    h = np.where(reachable, h, 0.0)
    reduced = np.where(usable, w + h[safe] - h[:, None], 0.0)
    iota = iota_rel * float(w[valid].mean())
    q = np.where(usable, 1.0 / (w + goal_pull * reduced + iota), 0.0)
    total = q.sum(axis=1)
    # Normalised cumulative weights: the last column is exactly 1, so a draw in [0, 1) always
    # lands on a usable neighbour (zero-weight columns never take a draw).
    cumulative = np.cumsum(q, axis=1) / np.where(total > 0, total, 1.0)[:, None]
    # float32 halves what every step gathers. The last column is then 1 to within an ulp,
    # and ``argmax`` of an all-false row (a draw above it) is 0: clamp the draws below it.
    cumulative = cumulative.astype(np.float32)
    cumulative[:, -1] = 1.0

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

    n_local = len(region.vertices)
    visited = np.zeros(n_paths * n_local, dtype=bool)  # flat (path, vertex) table
    visited[np.arange(n_paths) * n_local + source] = True
    arrived = np.zeros(n_paths, dtype=bool)
    draws = rng.random((max_steps, n_paths), dtype=np.float32)
    flat_neighbours = neighbours.ravel().astype(np.int64)
    count_nonzero = np.count_nonzero
    # Compact state of the walks still going: which walk, where it stands and its row of
    # the visited table. Each step's moves are appended to ``moves`` and put in order once
    # at the end: the loop body is the hot path, and a rejected draw costs it one ``where``
    # (the walk "moves" to where it stands; such repeats are removed at the end, as a
    # self-avoiding walk never repeats a vertex).
    active = np.arange(n_paths)
    here = np.full(n_paths, source, dtype=np.int64)
    base = active * n_local
    moves: list[tuple[np.ndarray, np.ndarray]] = []
    for step in range(max_steps):
        if active.size == 0:
            break
        # First column whose cumulative weight exceeds the draw: never a zero-weight one.
        choice = (cumulative.take(here, axis=0) > draws[step, : active.size, None]).argmax(1)
        choice += here * 8
        nxt = flat_neighbours.take(choice)
        slot = base + nxt
        clash = visited.take(slot)
        dead = None
        if count_nonzero(clash):
            # Rejection sampling: a walk that drew a visited vertex stays put and draws again
            # at the next step, which samples exactly from eq. (16) renormalised over the
            # unvisited neighbours. Every few steps the walks rejected in that step are
            # instead redrawn exactly among their unvisited neighbours (or found at a dead
            # end), all in one call: no walk stalls for long and redraws cost few calls.
            if step % _REDRAW_EVERY:
                nxt = np.where(clash, here, nxt)
            else:
                rejected = np.flatnonzero(clash)
                nxt[rejected], stuck = _redraw(
                    here[rejected], base[rejected], q, neighbours, visited, rng
                )
                visited[base[rejected] + nxt[rejected]] = True
                if stuck.any():
                    dead = np.zeros(active.size, dtype=bool)
                    dead[rejected[stuck]] = True
        # A rejected walk's slot is a vertex it visited already: marking it again is harmless.
        visited[slot] = True
        moves.append((active, nxt))
        here = nxt
        done = nxt == target
        if dead is not None:
            done |= dead  # leaves the active set without arriving
        if count_nonzero(done):
            arrived[active[done & (here == target)]] = True
            keep = ~done
            active, here, base = active[keep], here[keep], base[keep]

    # Stable sort of every move by walk keeps each walk's moves in step order.
    walk_of = np.concatenate([m[0] for m in moves]) if moves else np.zeros(0, np.int64)
    vertex_of = np.concatenate([m[1] for m in moves]) if moves else np.zeros(0, np.int64)
    on_complete = arrived[walk_of]
    walk_of, vertex_of = walk_of[on_complete], vertex_of[on_complete]
    # (numpy's stable sort is a radix sort for 16-bit keys: several times faster here)
    keys = walk_of.astype(np.uint16) if n_paths <= np.iinfo(np.uint16).max + 1 else walk_of
    order = np.argsort(keys, kind="stable")
    walk_of, vertex_of = walk_of[order], vertex_of[order]
    # Drop the repeats left by rejected draws: a move to the vertex the walk stood on.
    previous = np.empty_like(vertex_of)
    previous[1:] = vertex_of[:-1]
    first_move = np.ones(len(walk_of), dtype=bool)
    first_move[1:] = walk_of[1:] != walk_of[:-1]
    previous[first_move] = source
    real_move = vertex_of != previous
    walk_of, vertex_of = walk_of[real_move], vertex_of[real_move]
    complete = np.flatnonzero(arrived)
    lengths = np.bincount(walk_of, minlength=n_paths)[complete] + 1  # + the start vertex
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    local_paths = np.empty(int(offsets[-1]), dtype=np.int64)
    first = np.zeros(len(local_paths), dtype=bool)
    first[offsets[:-1]] = True
    local_paths[first] = source
    local_paths[~first] = vertex_of
    return SampledPaths(region.vertices[local_paths], offsets, n_paths)


_REDRAW_EVERY = 4  # steps


def _redraw(here, bases, q, neighbours, visited, rng):
    """Draw exactly among each walk's unvisited neighbours; (next vertex, at a dead end)."""
    options = neighbours[here].astype(np.int64)
    # An off-grid option (−1) reads some other slot of the table; ``options >= 0`` masks it.
    free = (options >= 0) & ~visited[bases[:, None] + options]
    cumulative = np.cumsum(q[here] * free, axis=1)
    totals = cumulative[:, -1]
    dead = totals <= 0
    draw = rng.random(len(here)) * totals
    choice = (cumulative > draw[:, None]).argmax(axis=1)
    return np.where(dead, here, options[np.arange(len(here)), choice]), dead
