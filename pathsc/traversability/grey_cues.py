"""Land-cover cues for greyscale (panchromatic) imagery, where the colour cues have no colour.

Many aerial and satellite sensors deliver one band. On such a map the colour cues of
:mod:`pathsc.traversability.estimator` read nothing, and a forest that the codec blurred is
smooth, so texture alone calls it open ground. What survives the blur is context: a forest is
darker than the fields around it, large, and rough at the scale of a few cells even when each
cell is smooth; water is dark and flat over a wide area; roofs are bright blocks with sharp
edges. A small learned classifier reads these per cell from features of the grey image at the
cell and at wider scales (:func:`cell_features`), and gives the probability of each class:
open ground, woodland, water, building.

The classifier (features, their squares and the logs of the dispersion features, standardised,
then one hidden tanh layer) is fitted by ``scripts/fit_grey_cues.py`` on the labels of
training-seed synthetic maps, in greyscale, as the UGV receives them: the original, Gaussian
blurs, JPEG, and Path-SC and DeiT-SC reconstructions over the 12 dB AWGN link. Its weights and
its held-out figures are in ``grey_cues.json`` beside this module. It is our extension, not the
paper's; a change of the transceivers' checkpoints calls for a refit.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pathsc.mlp import TanhMlp
from pathsc.traversability.cells import cell_means

SHIPPED_MODEL = Path(__file__).with_name("grey_cues.json")
CLASSES = ("open", "woodland", "water", "building")
# Non-traversable ground the cues may declare. Not building: on real orthophotos the
# classifier, fitted on synthetic roofs, called 8-17 % of forest crowns buildings (bright
# blobs with sharp edges); roofs are left to the texture term, as with colour.
BLOCKED_CLASSES = ("water",)
FEATURES = (
    "mean",  # the cell's mean grey level in [0, 1]
    "mean_3",  # the mean of the cell means over 3x3 cells
    "mean_7",
    "mean_15",
    "std_of_means_3",  # how the cell means vary over 3x3 cells: roughness above cell scale
    "std_of_means_7",
    "std",  # the grey-level standard deviation inside the cell
    "std_3",  # its mean over 3x3 cells
    "std_7",
    "laplacian",  # the mean |Laplacian| inside the cell: fine edges
    "laplacian_5",
)
DISPERSION_FEATURES = slice(4, None)  # the non-negative spreads whose logs are added


class GreyCuesError(RuntimeError):
    """The grey-cue model file is missing or malformed."""


def cell_features(grey: np.ndarray, cell: int) -> np.ndarray:
    """(R·cell, C·cell) float32 grey image in [0, 1] -> (R, C, len(FEATURES)) features."""

    def box(x: np.ndarray, k: int) -> np.ndarray:
        return cv2.blur(x, (k, k), borderType=cv2.BORDER_REFLECT)

    def spread(x: np.ndarray, k: int) -> np.ndarray:
        return np.sqrt(np.maximum(box(x * x, k) - box(x, k) ** 2, 0.0))

    mean = cell_means(grey, cell)
    std = np.sqrt(np.maximum(cell_means(grey * grey, cell) - mean * mean, 0.0))
    laplacian = cell_means(np.abs(cv2.Laplacian(grey, cv2.CV_32F)), cell)
    columns = (
        mean,
        box(mean, 3),
        box(mean, 7),
        box(mean, 15),
        spread(mean, 3),
        spread(mean, 7),
        std,
        box(std, 3),
        box(std, 7),
        laplacian,
        box(laplacian, 5),
    )
    return np.stack(columns, axis=-1).astype(np.float32)


def expand_features(features: np.ndarray) -> np.ndarray:
    """(..., F) -> (..., 2F + dispersion count): the features, their squares and the logs of
    the dispersion features (spreads differ by orders of magnitude between classes)."""
    logs = np.log(features[..., DISPERSION_FEATURES] + 1e-3)
    return np.concatenate([features, features * features, logs], axis=-1)


@dataclass(frozen=True)
class GreyCueModel:
    """The fitted classifier: a :class:`~pathsc.mlp.TanhMlp` on the expanded features, with a
    softmax over CLASSES."""

    network: TanhMlp

    def probabilities(self, grey: np.ndarray, cell: int) -> np.ndarray:
        """(R·cell, C·cell) float32 grey in [0, 1] -> (R, C, len(CLASSES)) class probabilities."""
        return self.classify(cell_features(grey, cell))

    def classify(self, features: np.ndarray) -> np.ndarray:
        """(..., len(FEATURES)) cell features -> (..., len(CLASSES)) class probabilities."""
        logits = self.network.logits(expand_features(features))
        logits -= logits.max(axis=-1, keepdims=True)
        weights = np.exp(logits)
        return (weights / weights.sum(axis=-1, keepdims=True)).astype(np.float32)

    def as_dict(self) -> dict:
        return {"classes": list(CLASSES), "features": list(FEATURES), **self.network.as_dict()}

    @classmethod
    def from_dict(cls, data: dict) -> GreyCueModel:
        if data.get("classes") != list(CLASSES) or data.get("features") != list(FEATURES):
            raise GreyCuesError(
                f"the model's classes {data.get('classes')} and features {data.get('features')} "
                f"are not this code's {list(CLASSES)} and {list(FEATURES)}: refit it"
            )
        width = expand_features(np.zeros((1, len(FEATURES)), np.float32)).shape[-1]
        return cls(TanhMlp.from_dict(data, width, len(CLASSES), GreyCuesError))


def load_grey_cues(path: Path = SHIPPED_MODEL) -> GreyCueModel:
    """The fitted model at ``path`` (the shipped one by default), read once per process."""
    path = Path(path)
    try:
        stamp = path.stat().st_mtime_ns
    except OSError as error:
        raise GreyCuesError(f"no grey-cue model at {path}: run scripts/fit_grey_cues.py") from error
    return _load(path, stamp)


@functools.lru_cache(maxsize=4)
def _load(path: Path, _mtime_ns: int) -> GreyCueModel:
    try:
        data = json.loads(path.read_text())
        return GreyCueModel.from_dict(data["model"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise GreyCuesError(f"unreadable grey-cue model {path}: {error}") from error
