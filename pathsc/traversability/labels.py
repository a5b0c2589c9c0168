"""The ground truth from land-cover labels: τ* per cell and the cells that are obstacles.

The evaluation scores every route against it (the truth metric), beside the paper's metric,
which scores routes against the UGV's own estimator run on the original image. The table is
what a ground vehicle meets on each class, not what an estimator sees:

- roads are the best ground (τ* = 1);
- background (fields, meadows, bare ground) is passable but slower (0.8);
- woodland is costly where it is sparse (0.3: a vehicle weaves between trees), and a cell at
  least :data:`DENSE_WOODLAND_SHARE` under canopy is dense woodland, an obstacle: a closed
  stand leaves no gap as wide as a vehicle, and at 0.25 m/px a 10 px cell is 2.5 m;
- buildings and water are obstacles, and a cell more than :data:`BLOCKED_SHARE` filled by
  either is one: a vehicle cannot drive through a cell a quarter filled by a house.

A cell that is no obstacle takes the mean τ* of its pixels' classes; an obstacle takes
:data:`BLOCKED_TAU`, below any sensible τ_min, so the planner's prohibitive cost applies.
"""

from __future__ import annotations

import numpy as np

from pathsc.maps.base import LandCover
from pathsc.traversability.cells import cell_means, pad_to_cells

BLOCKED_TAU = 0.02
# τ* per land-cover class (the module docstring gives the reasoning).
CLASS_TRAVERSABILITY = {
    LandCover.BACKGROUND: 0.8,
    LandCover.BUILDING: BLOCKED_TAU,
    LandCover.WOODLAND: 0.3,
    LandCover.WATER: BLOCKED_TAU,
    LandCover.ROAD: 1.0,
}
BLOCKED_SHARE = 0.25
DENSE_WOODLAND_SHARE = 0.75


def _shares(labels: np.ndarray, cell_px: int, cover: LandCover) -> np.ndarray:
    return cell_means(pad_to_cells((labels == cover).astype(np.float32), cell_px), cell_px)


def cell_shares(labels: np.ndarray, cell_px: int = 10) -> np.ndarray:
    """(H, W) LandCover labels -> (R, C, len(LandCover)) share of each class in each cell."""
    return np.stack([_shares(labels, cell_px, cover) for cover in LandCover], axis=-1)


def obstacles_from_shares(shares: np.ndarray) -> np.ndarray:
    """Per cell of (..., len(LandCover)) class shares: more than :data:`BLOCKED_SHARE`
    building or water, or at least :data:`DENSE_WOODLAND_SHARE` woodland. The learned
    land-cover model's predicted shares go through the same rule as the labels' shares."""
    solid = shares[..., LandCover.BUILDING] + shares[..., LandCover.WATER]
    return np.asarray(
        (solid > BLOCKED_SHARE) | (shares[..., LandCover.WOODLAND] >= DENSE_WOODLAND_SHARE)
    )


def traversability_from_shares(shares: np.ndarray) -> np.ndarray:
    """τ per cell of (..., len(LandCover)) class shares: the share-weighted τ* of the classes,
    :data:`BLOCKED_TAU` where :func:`obstacles_from_shares` finds an obstacle."""
    class_tau = np.array([CLASS_TRAVERSABILITY[cover] for cover in LandCover], np.float32)
    tau = shares.astype(np.float32) @ class_tau
    return np.asarray(np.where(obstacles_from_shares(shares), BLOCKED_TAU, tau), np.float32)


def true_obstacles(labels: np.ndarray, cell_px: int = 10) -> np.ndarray:
    """Per cell, whether it is an obstacle on the ground (:func:`obstacles_from_shares` of
    the labels' shares)."""
    return obstacles_from_shares(cell_shares(labels, cell_px))


def label_traversability(labels: np.ndarray, cell_px: int = 10) -> np.ndarray:
    """τ* per cell: the mean τ* of its pixels' classes, :data:`BLOCKED_TAU` on the cells
    :func:`true_obstacles` finds."""
    return traversability_from_shares(cell_shares(labels, cell_px))


# Codes of :func:`blocking_cover`.
NOT_BLOCKING, BLOCKED_BY_BUILDING, BLOCKED_BY_WATER, BLOCKED_BY_WOODLAND = 0, 1, 2, 3


def blocking_cover(labels: np.ndarray, cell_px: int = 10) -> np.ndarray:
    """Per cell, the obstacle it holds most of: BLOCKED_BY_WATER or BLOCKED_BY_BUILDING
    where it holds either, BLOCKED_BY_WOODLAND where it holds neither and is dense woodland,
    NOT_BLOCKING elsewhere. It names what a route crossing a cell ran into."""
    building = _shares(labels, cell_px, LandCover.BUILDING)
    water = _shares(labels, cell_px, LandCover.WATER)
    dense = _shares(labels, cell_px, LandCover.WOODLAND) >= DENSE_WOODLAND_SHARE
    cover = np.where(water >= building, BLOCKED_BY_WATER, BLOCKED_BY_BUILDING)
    cover = np.where(np.maximum(building, water) > 0, cover, NOT_BLOCKING)
    return np.where((cover == NOT_BLOCKING) & dense, BLOCKED_BY_WOODLAND, cover).astype(np.int8)
