"""Path-accuracy metrics of Section VI: a path planned on a received map against the reference.

Every weight is evaluated on the ORIGINAL graph G: W_G(p̂*) − W_G(p*) ≥ 0 because p* is
optimal on G.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from pathsc.planning import path_weight


@dataclass(frozen=True)
class PathComparison:
    weight_error: float  # W_G(p̂*) − W_G(p*)
    relative_weight_error: float  # divided by W_G(p*)
    non_traversable_traversals: int  # entries of p̂* into regions non-traversable in G
    non_traversable_vertices: int  # vertices of p̂* non-traversable in G
    exact_match: bool
    mean_deviation_cells: float  # symmetric mean distance between the two paths
    frechet_cells: float  # discrete Fréchet distance

    def as_dict(self) -> dict[str, float | int | bool]:
        return asdict(self)


def non_traversable_entries(blocked: np.ndarray, vertices: np.ndarray) -> tuple[int, int]:
    """(runs of consecutive blocked vertices along the path, blocked vertices on it)."""
    on_path = blocked[vertices[:, 0], vertices[:, 1]].astype(np.int8)
    entries = int(on_path[0]) + int(np.sum(np.diff(on_path) == 1))
    return entries, int(on_path.sum())


def crossed_cells(blocked: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(K, 2) the vertices of a path that are non-traversable in G, in path order."""
    return vertices[blocked[vertices[:, 0], vertices[:, 1]]]


def blocked_read_open(blocked: np.ndarray, traversable_received: np.ndarray) -> float | None:
    """The share of G's non-traversable cells that a received map reads as traversable: the
    obstacles the reception lost, wherever the route goes (None when G has none)."""
    total = int(blocked.sum())
    if total == 0:
        return None
    return float((blocked & traversable_received).sum() / total)


def mean_deviation(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over both paths of each vertex's distance (cells) to the other path."""
    to_b, _ = cKDTree(b).query(a)
    to_a, _ = cKDTree(a).query(b)
    return float((to_b.sum() + to_a.sum()) / (len(a) + len(b)))


def discrete_frechet(a: np.ndarray, b: np.ndarray) -> float:
    """Discrete Fréchet distance (Eiter and Mannila), row by row in O(len(a)·len(b))."""
    distances = np.linalg.norm(a[:, None, :].astype(float) - b[None, :, :], axis=2)
    previous = np.maximum.accumulate(distances[0])
    for i in range(1, len(a)):
        row = np.empty(len(b))
        row[0] = max(previous[0], distances[i, 0])
        reachable = np.minimum(previous[1:], previous[:-1])
        for j in range(1, len(b)):
            row[j] = max(min(reachable[j - 1], row[j - 1]), distances[i, j])
        previous = row
    return float(previous[-1])


def compare_paths(
    costs_original: np.ndarray,
    blocked_original: np.ndarray,
    reference: np.ndarray,
    planned: np.ndarray,
) -> PathComparison:
    """Compare ``planned`` (p̂*, from the received map) with ``reference`` (p* on G)."""
    w_ref = path_weight(costs_original, reference)
    w_planned = path_weight(costs_original, planned)
    entries, vertices = non_traversable_entries(blocked_original, planned)
    exact = reference.shape == planned.shape and bool(np.all(reference == planned))
    return PathComparison(
        weight_error=max(0.0, w_planned - w_ref),
        relative_weight_error=max(0.0, w_planned - w_ref) / w_ref if w_ref > 0 else 0.0,
        non_traversable_traversals=entries,
        non_traversable_vertices=vertices,
        exact_match=exact,
        mean_deviation_cells=0.0 if exact else mean_deviation(reference, planned),
        frechet_cells=0.0 if exact else discrete_frechet(reference, planned),
    )
