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
    mean: float | None = None,
) -> np.ndarray:
    """δ_max on the tiles the path crosses, δ_min elsewhere; with ``mean``, the same
    priority at that mean δ (the comparison with MC-LBC is at equal spend): the crossed tiles
    get what the mean allows up to δ_max, and only then do the other tiles rise above δ_min.
    """
    crossed = tiles.crossed_by(path, *grid_shape)
    delta = np.where(crossed, float(delta_max), float(delta_min))
    if mean is None:
        return delta
    if not delta_min <= mean <= delta_max:
        raise ValueError(f"mean δ {mean} outside [{delta_min}, {delta_max}]")
    total, on_path = mean * tiles.count, int(crossed.sum())
    off_path = tiles.count - on_path
    if total <= on_path * delta_max + off_path * delta_min:
        delta[crossed] = (total - off_path * delta_min) / on_path
    else:
        delta[~crossed] = (total - on_path * delta_max) / off_path
    return delta


def oracle_delta(
    tiles: TileGrid,
    true_path: np.ndarray,
    grid_shape: tuple[int, int],
    delta_min: float = 0.1,
    delta_max: float = 1.0,
    mean: float | None = None,
) -> np.ndarray:
    """Path-only with the reference path p* of the ORIGINAL map, which no UGV can know."""
    return path_only_delta(tiles, true_path, grid_shape, delta_min, delta_max, mean)
