"""Traversability τ ∈ (0, 1] per grid cell of an aerial image (paper Section III-A, [trav]).

Two estimators:

* :func:`estimate_traversability`, the default, works on any RGB image, original or
  received. It is the paper's region-dispersion estimator with colour cues added:

  1. the image is analysed at ``analysis_scale`` (default 1/2: a cell of r = 10 px is 5x5
     analysis pixels, which keeps a 1500 px map within a few milliseconds);
  2. edge-preserving smoothing (bilateral filter) removes sensor and channel noise, then
     CLAHE normalises contrast so that dispersion means the same in dark and bright scenes;
  3. texture: each cell's grey-level standard deviation σ gives τ_tex = min(1, σ_ref / σ),
     so low-texture flat ground is easy and crowns, roofs and clutter are hard;
  4. colour: a codec that blurs a forest leaves it smooth, and a pure dispersion estimator
     would call it open ground. Three cues from the cell's mean colour catch what blurring
     cannot remove: dark vegetation (green-dominant and dark), water (blue-dominant and
     dark) and deep shadow (very dark). Each cue c ∈ [0, 1] scales τ by (1 - c·(1 - τ_cue)),
     with τ_cue the traversability that cue stands for;
  5. τ = min(τ_tex, τ_colour), floored at ``tau_floor`` so that costs stay finite: the most
     restrictive cue wins. A product would let blur decide: a sharp forest (high σ) times
     the vegetation cue fell below τ_min while the same forest blurred stayed above it; with
     the minimum, a forest is τ ≈ vegetation_tau whatever the codec did to its texture.

* :func:`label_traversability` maps land-cover labels to τ per class (ground truth for tests
  and for maps that come with labels).

A cell with τ < τ_min is non-traversable (see :mod:`pathsc.planning`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pathsc.maps.base import LandCover

# τ per land-cover class; building and water are below any sensible τ_min.
CLASS_TRAVERSABILITY = {
    LandCover.BACKGROUND: 0.8,
    LandCover.BUILDING: 0.02,
    LandCover.WOODLAND: 0.3,
    LandCover.WATER: 0.02,
    LandCover.ROAD: 1.0,
}


@dataclass(frozen=True)
class EstimatorParams:
    """Parameters of the default estimator; the defaults are calibrated on synthetic maps."""

    analysis_scale: float = 0.5
    bilateral_diameter: int = 5
    bilateral_sigma_colour: float = 20.0
    bilateral_sigma_space: float = 3.0
    clahe_clip: float = 2.0
    clahe_tiles: int = 8
    sigma_ref: float = 9.0  # grey-level σ (after CLAHE) at which τ_tex starts to fall
    vegetation_tau: float = 0.3
    water_tau: float = 0.02
    shadow_tau: float = 0.05
    tau_floor: float = 0.01


def grid_shape(image_shape: tuple[int, ...], cell_px: int) -> tuple[int, int]:
    """Cells per side: partial cells at the right and bottom edges count as cells."""
    if cell_px < 1:
        raise ValueError(f"cell size must be at least 1 px, got {cell_px}")
    return -(-int(image_shape[0]) // cell_px), -(-int(image_shape[1]) // cell_px)


def _pad_to_cells(array: np.ndarray, cell: int) -> np.ndarray:
    rows = (-array.shape[0]) % cell
    cols = (-array.shape[1]) % cell
    if rows or cols:
        return cv2.copyMakeBorder(array, 0, rows, 0, cols, cv2.BORDER_REPLICATE)
    return array


def _cell_means(array: np.ndarray, cell: int) -> np.ndarray:
    """Mean over non-overlapping cell x cell blocks (array already padded)."""
    rows, cols = array.shape[0] // cell, array.shape[1] // cell
    return cv2.resize(array, (cols, rows), interpolation=cv2.INTER_AREA)


def estimate_traversability(
    image: np.ndarray, cell_px: int = 10, params: EstimatorParams | None = None
) -> np.ndarray:
    """τ per cell for an RGB uint8 image: texture dispersion scaled by colour cues."""
    params = params or EstimatorParams()
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {image.dtype} {image.shape}")
    out_shape = grid_shape(image.shape, cell_px)
    # Analyse at a reduced scale, on a whole number of analysis pixels per cell.
    cell = max(1, round(cell_px * params.analysis_scale))
    padded = _pad_to_cells(image, cell_px)
    analysis = cv2.resize(
        padded, (out_shape[1] * cell, out_shape[0] * cell), interpolation=cv2.INTER_AREA
    )

    grey = cv2.cvtColor(analysis, cv2.COLOR_RGB2GRAY)
    grey = cv2.bilateralFilter(
        grey,
        params.bilateral_diameter,
        params.bilateral_sigma_colour,
        params.bilateral_sigma_space,
    )
    grey = cv2.createCLAHE(params.clahe_clip, (params.clahe_tiles, params.clahe_tiles)).apply(grey)
    grey = grey.astype(np.float32)
    mean = _cell_means(grey, cell)
    mean_sq = _cell_means(grey * grey, cell)
    dispersion = np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))
    tau_texture = np.minimum(1.0, params.sigma_ref / np.maximum(dispersion, 1e-6))

    rgb = _cell_means(analysis.astype(np.float32), cell) / 255.0
    tau_colour = colour_factor(rgb, params)
    return np.maximum(np.minimum(tau_texture, tau_colour), params.tau_floor).astype(np.float32)


def colour_factor(rgb: np.ndarray, params: EstimatorParams) -> np.ndarray:
    """The colour cues' multiplier in (0, 1] for per-cell mean colours (..., 3) in [0, 1]."""
    red, green, blue = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    brightness = rgb.mean(axis=-1)
    total = np.maximum(red + green + blue, 1e-6)
    excess_green = (2 * green - red - blue) / total
    excess_blue = (2 * blue - red - green) / total
    darkness = np.clip((0.42 - brightness) / 0.17, 0.0, 1.0)  # 1 at brightness <= 0.25

    vegetation = np.clip(excess_green / 0.12, 0.0, 1.0) * darkness
    water = np.clip((excess_blue + 0.02) / 0.1, 0.0, 1.0) * darkness
    shadow = np.clip((0.16 - brightness) / 0.08, 0.0, 1.0)

    factor = np.ones_like(brightness)
    for cue, tau_cue in (
        (vegetation, params.vegetation_tau),
        (water, params.water_tau),
        (shadow, params.shadow_tau),
    ):
        factor *= 1.0 - cue * (1.0 - tau_cue)
    return factor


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
    per_pixel = _pad_to_cells(lookup[labels], cell_px)
    blocked = _pad_to_cells(
        np.isin(labels, (LandCover.BUILDING, LandCover.WATER)).astype(np.float32), cell_px
    )
    tau = _cell_means(per_pixel, cell_px)
    blocked_fraction = _cell_means(blocked, cell_px)
    blocked_tau: float = min(
        CLASS_TRAVERSABILITY[LandCover.BUILDING], CLASS_TRAVERSABILITY[LandCover.WATER]
    )
    return np.asarray(np.where(blocked_fraction > blocked_share, blocked_tau, tau), np.float32)
