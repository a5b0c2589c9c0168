"""Comparison allocators for the evaluation's ablations."""

from __future__ import annotations

import numpy as np

from pathsc.tiling import TileGrid


def uniform_delta(count: int, mean: float) -> np.ndarray:
    """Every UAV at the same δ (the MC-LBC allocation's mean, for a fair comparison)."""
    return np.full(count, float(mean))


def path_only_delta(
    tiles: TileGrid,
    path: np.ndarray,
    grid_shape: tuple[int, int],
    delta_min: float = 0.1,
    delta_max: float = 1.0,
) -> np.ndarray:
    """δ_max on the tiles the path crosses, δ_min elsewhere."""
    owners = tiles.cell_owners(*grid_shape)
    crossed = np.unique(owners[path[:, 0], path[:, 1]])
    delta = np.full(tiles.count, float(delta_min))
    delta[crossed] = delta_max
    return delta


def oracle_delta(
    tiles: TileGrid,
    true_path: np.ndarray,
    grid_shape: tuple[int, int],
    delta_min: float = 0.1,
    delta_max: float = 1.0,
) -> np.ndarray:
    """Path-only with the reference path p* of the ORIGINAL map, which no UGV can know."""
    return path_only_delta(tiles, true_path, grid_shape, delta_min, delta_max)
