"""The compiled parts of the MC-LBC sampler (:mod:`pathsc.allocation.sampler`): transition
weights and the walks themselves.

A walk is a few hundred dependent steps. A numpy loop that advanced all walks together paid
about a dozen array calls per step, about 10 ms per epoch whatever the window's size; here
each walk runs as plain compiled loops. Import through ``sampler.load_kernels()``.
"""

from __future__ import annotations

import heapq

import numba
import numpy as np


# Explicit signatures: compiled (or loaded from numba's cache) when this module is imported,
# never inside a node's callback; the callers pass exactly these types.
@numba.njit(
    "Tuple((float64[:, ::1], float32[:, ::1]))"
    "(float64[::1], float64[::1], boolean[::1], int32[:, ::1], float64, float64)",
    cache=True,
    nogil=True,
)
def transition_weights(c, h, reachable, neighbours, goal_pull, iota_rel):  # pragma: no cover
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


@numba.njit(
    "Tuple((int64[:, ::1], int64[::1]))(float32[:, ::1], float64[:, ::1], int32[:, ::1], "
    "int64, int64, float32[:, ::1], float32[:, ::1])",
    cache=True,
    nogil=True,
)
def walk(cumulative, q, neighbours, source, target, draws, redraws):  # pragma: no cover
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


@numba.njit("float64[::1](float64[::1], int32[:, ::1], int64)", cache=True, nogil=True)
def cost_to_go(c, neighbours, target):  # pragma: no cover
    """h(u): the cheapest cost from u to ``target`` with w(u, v) = c_u + c_v over the
    region's neighbour table (−1: no edge); inf where the target cannot be reached.
    Dijkstra with a binary heap, on the table itself: building a CSR graph for scipy cost
    more than the search."""
    n, degree = neighbours.shape
    h = np.full(n, np.inf)
    done = np.zeros(n, dtype=np.bool_)
    h[target] = 0.0
    heap = [(0.0, target)]
    while heap:
        distance, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        for k in range(degree):
            v = neighbours[u, k]
            if v >= 0 and not done[v]:
                candidate = distance + c[u] + c[v]
                if candidate < h[v]:
                    h[v] = candidate
                    heapq.heappush(heap, (candidate, np.int64(v)))
    return h
