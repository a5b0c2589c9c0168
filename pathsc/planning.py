"""The weighted 8-connected grid graph of a traversability map, and Dijkstra on it.

Edge weight (paper eq. 1): w(u, v) = (κ/τ_u)² + (κ/τ_v)² = c_u + c_v, with the vertex cost
c = (κ/τ)². Every path's weight is therefore W = 2·Σ_v c_v − c_s − c_t, so a node-cost
formulation gives the same optimum; we keep the edge form because it is the paper's.

Non-traversable vertices (τ < τ_min) are not removed: they carry the prohibitive cost
``blocked_factor · (κ/τ_min)²`` (default 100x the dearest traversable vertex). The graph
therefore stays connected, a planned path enters an obstacle only when nothing else
connects start and goal, and a path planned on a received map can still be weighed on the
original graph when it crosses what the original calls an obstacle (the evaluation's
"non-traversable traversals").
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

Cell = tuple[int, int]
_OFFSETS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)])


@dataclass(frozen=True)
class CostModel:
    """κ, τ_min and the prohibitive factor for non-traversable vertices."""

    kappa: float = 1.0
    tau_min: float = 0.1
    blocked_factor: float = 100.0

    def __post_init__(self) -> None:
        if self.kappa <= 0 or not 0 < self.tau_min <= 1 or self.blocked_factor < 1:
            raise ValueError(f"invalid cost model {self}")

    @property
    def blocked_cost(self) -> float:
        """The prohibitive cost of a non-traversable vertex."""
        return self.blocked_factor * (self.kappa / self.tau_min) ** 2

    def vertex_costs(self, tau: np.ndarray) -> np.ndarray:
        """c = (κ/τ)² for traversable vertices, the prohibitive cost for the others."""
        tau = np.asarray(tau, dtype=np.float64)
        if tau.ndim != 2 or not np.all(np.isfinite(tau)) or np.any(tau <= 0) or np.any(tau > 1):
            raise ValueError("τ must be a finite 2-D array with every value in (0, 1]")
        costs = (self.kappa / tau) ** 2
        return np.where(tau < self.tau_min, self.blocked_cost, costs)

    def traversable(self, tau: np.ndarray) -> np.ndarray:
        return np.asarray(tau) >= self.tau_min


@lru_cache(maxsize=8)
def neighbour_table(rows: int, cols: int) -> np.ndarray:
    """(rows·cols, 8) flat indices of each vertex's 8 neighbours, −1 off the grid.

    Columns follow ``_OFFSETS``, which is ascending in flat index, so each row is sorted.
    """
    r, c = np.divmod(np.arange(rows * cols), cols)
    table = np.full((rows * cols, 8), -1, dtype=np.int32)
    for k, (dr, dc) in enumerate(_OFFSETS):
        nr, nc = r + dr, c + dc
        valid = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
        table[valid, k] = (nr * cols + nc)[valid]
    table.setflags(write=False)
    return table


@lru_cache(maxsize=8)
def _grid_structure(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR (indptr, indices) of the 8-connected grid and each edge's source vertex."""
    table = neighbour_table(rows, cols)
    valid = table >= 0
    indices = table[valid]
    sources = np.nonzero(valid)[0].astype(np.int32)
    indptr = np.concatenate([[0], np.cumsum(valid.sum(axis=1))]).astype(np.int32)
    for array in (indptr, indices, sources):
        array.setflags(write=False)
    return indptr, indices, sources


def grid_graph(costs: np.ndarray) -> csr_matrix:
    """The directed CSR graph with w(u, v) = c_u + c_v on every 8-neighbour pair."""
    rows, cols = costs.shape
    indptr, indices, sources = _grid_structure(rows, cols)
    flat = costs.ravel()
    weights = flat[sources] + flat[indices]
    return csr_matrix((weights, indices, indptr), shape=(rows * cols, rows * cols))


@dataclass(frozen=True)
class PlannedPath:
    vertices: np.ndarray  # (L, 2) int (row, col), start and goal included
    weight: float  # W on the graph it was planned on

    def as_list(self) -> list[list[int]]:
        return self.vertices.tolist()


def path_weight(costs: np.ndarray, vertices: np.ndarray) -> float:
    """Σ over consecutive vertex pairs of w(u, v) = c_u + c_v (eq. 1)."""
    vertices = np.asarray(vertices)
    c = costs[vertices[:, 0], vertices[:, 1]]
    return float(np.sum(c[:-1] + c[1:]))


def _check_cell(cell: Cell, shape: tuple[int, int], what: str) -> int:
    row, col = int(cell[0]), int(cell[1])
    if not (0 <= row < shape[0] and 0 <= col < shape[1]):
        raise ValueError(f"{what} {cell} lies outside the {shape[0]}x{shape[1]} grid")
    return row * shape[1] + col


def shortest_path(
    costs: np.ndarray, start: Cell, goal: Cell, graph: csr_matrix | None = None
) -> PlannedPath:
    """The exact minimum-weight path from ``start`` to ``goal`` (Dijkstra).

    ``graph`` is ``grid_graph(costs)`` when the caller already built it.
    """
    shape = costs.shape
    source = _check_cell(start, shape, "start")
    target = _check_cell(goal, shape, "goal")
    graph = grid_graph(costs) if graph is None else graph
    distances, predecessors = dijkstra(
        graph, directed=True, indices=source, return_predecessors=True
    )
    if not np.isfinite(distances[target]):
        raise ValueError(f"goal {goal} is unreachable from start {start}")
    chain = [target]
    while chain[-1] != source:
        chain.append(int(predecessors[chain[-1]]))
    flat = np.array(chain[::-1])
    vertices = np.stack(np.divmod(flat, shape[1]), axis=1)
    return PlannedPath(vertices=vertices, weight=float(distances[target]))


def path_risk(risk: np.ndarray, vertices: np.ndarray) -> float:
    """Σ_v r_v over a path's vertices, each counted once."""
    vertices = np.asarray(vertices)
    return float(np.sum(risk[vertices[:, 0], vertices[:, 1]]))


def cost_to_go(costs: np.ndarray, goal: Cell) -> np.ndarray:
    """Exact remaining weight from every vertex to ``goal`` (a reverse Dijkstra)."""
    target = _check_cell(goal, costs.shape, "goal")
    # w is symmetric, so distances from the goal are distances to it.
    distances = dijkstra(grid_graph(costs), directed=True, indices=target)
    return distances.reshape(costs.shape)


def choose_endpoints(
    traversable: np.ndarray, seed: int = 0, corner_share: float = 0.15
) -> tuple[Cell, Cell]:
    """A start and goal far apart: traversable cells near opposite corners, connected
    through traversable cells only. Deterministic for a seed."""
    rng = np.random.default_rng(seed)
    rows, cols = traversable.shape
    components, _ = ndimage.label(traversable, structure=np.ones((3, 3)))
    span_r, span_c = max(1, int(rows * corner_share)), max(1, int(cols * corner_share))
    corners = {
        "tl": (slice(0, span_r), slice(0, span_c)),
        "br": (slice(rows - span_r, rows), slice(cols - span_c, cols)),
        "tr": (slice(0, span_r), slice(cols - span_c, cols)),
        "bl": (slice(rows - span_r, rows), slice(0, span_c)),
    }
    pairs = [("tl", "br"), ("tr", "bl")]
    for index in rng.permutation(len(pairs)):
        first, second = (corners[name] for name in pairs[index])
        common = np.intersect1d(components[first], components[second])
        common = common[common > 0]
        if common.size == 0:
            continue
        component = rng.choice(common)
        cells = []
        for window in (first, second):
            r, c = np.nonzero(components[window] == component)
            pick = rng.integers(len(r))
            cells.append((int(r[pick] + window[0].start), int(c[pick] + window[1].start)))
        return cells[0], cells[1]
    raise ValueError("no pair of opposite corners is connected through traversable cells")
