"""Traversability τ ∈ (0, 1] per grid cell of an aerial image (paper Section III-A, [trav]).

:func:`estimate_traversability` works on any image, original or received, with one of two
estimators (:data:`ESTIMATORS`):

- ``"learned"`` (the default): the land-cover model of :mod:`pathsc.traversability.landcover`
  predicts each cell's class shares, and τ follows from them through the ground truth's class
  table (:func:`~pathsc.traversability.labels.traversability_from_shares`), the same rule
  that makes τ* from the labels. A one-band camera's image is made grey first.
- ``"handmade"``: the paper's region-dispersion estimator with land-cover cues added, kept
  for the paper's reproduction and as the control:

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

A greyscale (panchromatic) sensor (``sensor="grey"``) has no colour to read. Step 4 then
takes the land-cover probabilities of a learned classifier on grey-level context
(:mod:`pathsc.traversability.grey_cues`): water where it is more probable than not, else the
expected τ of the cell's class (:func:`grey_cue_tau`). The received image is made grey
first: a decoder trained on colour paints colour onto a grey tile at low δ (a mean chroma
of 21 levels at δ 0.1, as much as a real colour orthophoto), and that colour is the codec's
guess, not the scene's. The sensor is a property of the fleet, so it is a setting, not
guessed from the image.

A cell with τ < τ_min is non-traversable (see :mod:`pathsc.planning`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from pathsc.maps.base import panchromatic
from pathsc.traversability.cells import cell_means, grid_shape, pad_to_cells
from pathsc.traversability.grey_cues import BLOCKED_CLASSES, CLASSES, load_grey_cues
from pathsc.traversability.labels import traversability_from_shares

SENSORS = ("rgb", "grey")
ESTIMATORS = ("learned", "handmade")
DEFAULT_ESTIMATOR = "learned"
# A numpy array or a torch tensor: the colour cues use only the methods both share.
CueArray = Any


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
    building_tau: float = 1.0  # greyscale cues: no cue, the texture judges roofs (see grey_cues)
    tau_floor: float = 0.01

    def class_tau(self) -> np.ndarray:
        """τ_c of each grey-cue class, in the order of grey_cues.CLASSES."""
        by_class = {
            "open": 1.0,
            "woodland": self.vegetation_tau,
            "water": self.water_tau,
            "building": self.building_tau,
        }
        return np.array([by_class[name] for name in CLASSES], np.float32)


def estimate_traversability(
    image: np.ndarray,
    cell_px: int = 10,
    params: EstimatorParams | None = None,
    sensor: str = "rgb",
    estimator: str = DEFAULT_ESTIMATOR,
) -> np.ndarray:
    """τ per cell for an RGB uint8 image, from the learned land-cover model's classes
    (``estimator="learned"``) or from texture dispersion bounded by land-cover cues read from
    colour (``sensor="rgb"``) or grey-level context (``sensor="grey"``) (``"handmade"``)."""
    params = params or EstimatorParams()
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}: expected one of {SENSORS}")
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}: expected one of {ESTIMATORS}")
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {image.dtype} {image.shape}")
    if estimator == "learned":
        return learned_traversability(image, cell_px, params, sensor)
    analysis, cell = analysis_image(image, cell_px, params)
    raw_grey = cv2.cvtColor(analysis, cv2.COLOR_RGB2GRAY)
    grey = cv2.bilateralFilter(
        raw_grey,
        params.bilateral_diameter,
        params.bilateral_sigma_colour,
        params.bilateral_sigma_space,
    )
    grey = cv2.createCLAHE(params.clahe_clip, (params.clahe_tiles, params.clahe_tiles)).apply(grey)
    grey = grey.astype(np.float32)
    mean = cell_means(grey, cell)
    mean_sq = cell_means(grey * grey, cell)
    dispersion = np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))
    tau_texture = np.minimum(1.0, params.sigma_ref / np.maximum(dispersion, 1e-6))

    if sensor == "rgb":
        rgb = cell_means(analysis.astype(np.float32), cell) / 255.0
        tau_cue = colour_factor(rgb, params)
    else:
        level = raw_grey.astype(np.float32) / 255.0
        tau_cue = grey_cue_tau(load_grey_cues().probabilities(level, cell), params)
    return np.maximum(np.minimum(tau_texture, tau_cue), params.tau_floor).astype(np.float32)


def learned_traversability(
    image: np.ndarray, cell_px: int, params: EstimatorParams, sensor: str
) -> np.ndarray:
    """τ from the land-cover model's class shares (see the module docstring)."""
    # Imported here: torch is heavy, and the configuration (and --help) reads this module
    from pathsc.traversability.landcover import load_landcover

    model = load_landcover()
    if sensor == "grey":
        image = panchromatic(image)
    analysis, _ = analysis_image(image, cell_px, params, cell=model.network.config.cell)
    tau = traversability_from_shares(model.shares(analysis))
    return np.maximum(tau, params.tau_floor).astype(np.float32)


def analysis_image(
    image: np.ndarray, cell_px: int, params: EstimatorParams, cell: int | None = None
) -> tuple[np.ndarray, int]:
    """The image at ``analysis_scale``, padded to whole cells and resized to a whole number
    of analysis pixels per cell (``cell`` where given: the learned model's), and that
    number."""
    rows, cols = grid_shape(image.shape, cell_px)
    cell = cell or max(1, round(cell_px * params.analysis_scale))
    padded = pad_to_cells(image, cell_px)
    return cv2.resize(padded, (cols * cell, rows * cell), interpolation=cv2.INTER_AREA), cell


def grey_cue_tau(probabilities: np.ndarray, params: EstimatorParams) -> np.ndarray:
    """τ_cue from (..., len(CLASSES)) class probabilities: a cell is non-traversable when a
    non-traversable class (BLOCKED_CLASSES: water) is more probable than not; otherwise
    τ_cue is the expected τ over the other classes (open ground 1, woodland
    ``vegetation_tau``, building ``building_tau``, 1: left to the texture). The plain
    expectation Σ P(c)·τ_c would let a cell that is water with probability 0.8 pass as
    traversable (τ ≈ 0.2)."""
    tau_c = params.class_tau()
    blocked = np.array([name in BLOCKED_CLASSES for name in CLASSES])
    p_blocked = probabilities[..., blocked].sum(axis=-1)
    p_free = np.maximum(probabilities[..., ~blocked].sum(axis=-1), 1e-6)
    free_tau = probabilities[..., ~blocked] @ tau_c[~blocked] / p_free
    blocked_tau = probabilities[..., blocked] @ tau_c[blocked] / np.maximum(p_blocked, 1e-6)
    return np.where(p_blocked > 0.5, blocked_tau, free_tau).astype(np.float32)


def colour_factor(rgb: CueArray, params: EstimatorParams) -> CueArray:
    """The colour cues' multiplier in (0, 1] for per-cell mean colours (..., 3) in [0, 1].

    Written with array methods only, so that it takes a numpy array or a torch tensor: the
    training's cue term (``pathsc_apps.experiments.training.cue_loss``) reads the same cues."""
    brightness, excess_green, excess_blue = colour_indices(rgb)
    darkness = ((0.42 - brightness) / 0.17).clip(0.0, 1.0)  # 1 at brightness <= 0.25

    vegetation = (excess_green / 0.12).clip(0.0, 1.0) * darkness
    water = ((excess_blue + 0.02) / 0.1).clip(0.0, 1.0) * darkness
    shadow = ((0.16 - brightness) / 0.08).clip(0.0, 1.0)

    factor = 1.0 - vegetation * (1.0 - params.vegetation_tau)
    for cue, tau_cue in ((water, params.water_tau), (shadow, params.shadow_tau)):
        factor = factor * (1.0 - cue * (1.0 - tau_cue))
    return factor


def colour_indices(rgb: CueArray) -> tuple[CueArray, CueArray, CueArray]:
    """(brightness, excess green, excess blue) of mean colours (..., 3) in [0, 1]: the mean
    channel, (2G − R − B) / (R + G + B) and (2B − R − G) / (R + G + B). Array methods only,
    as :func:`colour_factor`."""
    red, green, blue = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    total = (red + green + blue).clip(1e-6)
    return rgb.mean(-1), (2 * green - red - blue) / total, (2 * blue - red - green) / total
