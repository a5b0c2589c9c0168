"""Traversability from land-cover labels: the ground truth of tests and of labelled maps."""

from __future__ import annotations

import numpy as np

from pathsc.maps.base import LandCover
from pathsc.traversability.cells import cell_means, pad_to_cells

# τ per land-cover class; building and water are below any sensible τ_min.
CLASS_TRAVERSABILITY = {
    LandCover.BACKGROUND: 0.8,
    LandCover.BUILDING: 0.02,
    LandCover.WOODLAND: 0.3,
    LandCover.WATER: 0.02,
    LandCover.ROAD: 1.0,
}


def label_traversability(
    labels: np.ndarray, cell_px: int = 10, blocked_share: float = 0.25
) -> np.ndarray:
    """τ per cell from land-cover labels.

    A cell is the mean τ of its pixels' classes, except that a cell whose non-traversable
    pixels (building, water) exceed ``blocked_share`` takes the non-traversable τ: a
    vehicle cannot drive through a cell a quarter filled by a house.
    """
    lookup = np.zeros(256, dtype=np.float32)
    for cls, class_tau in CLASS_TRAVERSABILITY.items():
        lookup[int(cls)] = class_tau
    per_pixel = pad_to_cells(lookup[labels], cell_px)
    blocked = pad_to_cells(
        np.isin(labels, (LandCover.BUILDING, LandCover.WATER)).astype(np.float32), cell_px
    )
    tau = cell_means(per_pixel, cell_px)
    blocked_fraction = cell_means(blocked, cell_px)
    blocked_tau: float = min(
        CLASS_TRAVERSABILITY[LandCover.BUILDING], CLASS_TRAVERSABILITY[LandCover.WATER]
    )
    return np.asarray(np.where(blocked_fraction > blocked_share, blocked_tau, tau), np.float32)


# Codes of :func:`blocking_cover`.
NOT_BLOCKING, BLOCKED_BY_BUILDING, BLOCKED_BY_WATER = 0, 1, 2


def blocking_cover(labels: np.ndarray, cell_px: int = 10) -> np.ndarray:
    """Per cell, the non-traversable land cover it holds most of: BLOCKED_BY_WATER or
    BLOCKED_BY_BUILDING, NOT_BLOCKING where it holds neither. It names what a route that
    crosses a cell blocked on the original map ran into (the estimator's τ, not the labels,
    decides whether the cell is blocked)."""
    shares = [
        cell_means(pad_to_cells((labels == cover).astype(np.float32), cell_px), cell_px)
        for cover in (LandCover.BUILDING, LandCover.WATER)
    ]
    building, water = shares
    cover = np.where(water >= building, BLOCKED_BY_WATER, BLOCKED_BY_BUILDING)
    return np.where(np.maximum(building, water) > 0, cover, NOT_BLOCKING).astype(np.int8)
