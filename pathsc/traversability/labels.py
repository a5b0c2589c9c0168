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
