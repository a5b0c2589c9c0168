"""Traversability τ per grid cell: the estimator the UGV runs on received maps, its grey-level
cues for panchromatic sensors, and the ground truth τ* from land-cover labels."""

from pathsc.traversability.cells import cell_means, grid_shape, pad_to_cells
from pathsc.traversability.estimator import (
    DEFAULT_ESTIMATOR,
    ESTIMATORS,
    SENSORS,
    EstimatorParams,
    colour_factor,
    estimate_traversability,
)
from pathsc.traversability.grey_cues import GreyCuesError, load_grey_cues
from pathsc.traversability.labels import (
    CLASS_TRAVERSABILITY,
    label_traversability,
    true_obstacles,
)

__all__ = [
    "CLASS_TRAVERSABILITY",
    "DEFAULT_ESTIMATOR",
    "ESTIMATORS",
    "SENSORS",
    "EstimatorParams",
    "GreyCuesError",
    "cell_means",
    "colour_factor",
    "estimate_traversability",
    "grid_shape",
    "label_traversability",
    "load_grey_cues",
    "pad_to_cells",
    "true_obstacles",
]
