"""How likely a cell the received map calls traversable is an obstacle on the ground.

A reconstruction that lost detail can erase an obstacle: a river that a low-δ tile smoothed
into a field, a pond's edge that the fading link brightened. The plain cost (κ/τ̂)² then
prices the cell like open ground, and a route through it costs the prohibitive obstacle cost
on the real map. The allocator's σ_τ² models the spread of τ̂ about τ, but not this: an erased
obstacle reads as confidently open, a bias and not a variance (the research log's pilot of
the map groups, docs/research_log.md).

What the UGV can read is where such misses happen: near the obstacles it still sees (the rest
of the river, the shore), where τ̂ is low or uneven around the cell, in tiles sent with a
large σ_τ (low δ_k, poor link), and in what is left of the water's colour: on the
held-out synthetic maps nearly every crossed obstacle was water
(``docs/results/map_groups_anatomy_awgn12.json``), which a decoder returns a little brighter
and less blue than the estimator's cue needs, but still darker and bluer than the fields
around. A small learned model (:class:`~pathsc.mlp.TanhMlp`,
one logistic output) gives, per cell, P(blocked on the ground | what was received), from
:data:`FEATURES`: of the received τ̂ map, of the cell's tile's σ_τ under the calibrated
perturbation model, and of the received image's brightness and colour about the cell (a grey
camera's colour features are 0). ``scripts/fit_hidden_obstacles.py`` fits it on
training-seed synthetic maps received through the shipped Path-SC at mixed δ over the AWGN
and Rayleigh links, one model per camera (colour and grey), can recalibrate its logit on
further training-seed maps (Platt: σ(a·logit + b), folded into the output layer; off in the
shipped model, which the evaluation measured better for the planners without it), and
measures it on held-out calibration-seed maps; the weights and figures are in
``hidden_obstacles.json`` beside this module.

Expected-cost planning (our extension, ``PlannerConfig.obstacle_risk``): each vertex costs
E[c] = (1 − p)·(κ/τ̂)² + p·c_blocked, the expected cost on the real map when the cell is an
obstacle with probability p. It is the Bayes choice for the mean route weight, which the
prohibitive cost of a few crossings dominates. A refit is due when the transceivers, the
estimator or the cost model change.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from pathsc.maps.base import panchromatic
from pathsc.mlp import TanhMlp
from pathsc.traversability.cells import cell_means, grid_shape
from pathsc.traversability.estimator import (
    SENSORS,
    EstimatorParams,
    analysis_image,
    colour_indices,
)

SHIPPED_MODEL = Path(__file__).with_name("hidden_obstacles.json")
DISTANCE_CAP = 50.0  # cells: farther than this from any seen obstacle counts as this far
TAU_FEATURES = (
    "log_sigma_tau",  # log σ_τ of the cell's tile as sent (calibrated perturbation model)
    "tau",  # τ̂ of the cell
    "log_distance",  # log(1 + distance in cells to the nearest cell with τ̂ < τ_min)
    "blocked_share_5",  # the share of cells with τ̂ < τ_min in the 5x5 cells around
    "blocked_share_11",
    "min_tau_3",  # the least τ̂ in the 3x3 cells around
    "min_tau_7",
    "mean_tau_5",
    "std_tau_5",
)
IMAGE_FEATURES = (  # of the received image's per-cell mean colour, channels in [0, 1]
    "brightness",  # (R + G + B) / 3
    "excess_blue",  # (2B − R − G) / (R + G + B), as the estimator's water cue reads it
    "excess_green",  # (2G − R − B) / (R + G + B)
    "brightness_mean_5",  # over the 5x5 cells around
    "excess_blue_mean_5",
    "brightness_min_3",
    "excess_blue_max_3",
    "brightness_mean_11",
)
FEATURES = (*TAU_FEATURES, *IMAGE_FEATURES)
# The model reads FEATURES and the products of log σ_τ with each of the others.
INPUTS = 2 * len(FEATURES) - 1


class HiddenObstaclesError(RuntimeError):
    """The hidden-obstacle model file is missing, malformed or lacks the sensor asked for."""


def obstacle_features(
    tau: np.ndarray,
    sigma_tau: np.ndarray,
    image: np.ndarray,
    tau_min: float,
    sensor: str = "rgb",
    cell_px: int = 10,
) -> np.ndarray:
    """(R, C) τ̂, per-cell σ_τ and the (H, W, 3) uint8 received image τ̂ was read from ->
    (R, C, len(FEATURES)) float64 features."""
    return np.concatenate(
        [
            tau_features(tau, sigma_tau, tau_min),
            image_features(image, np.shape(tau), sensor, cell_px),
        ],
        axis=-1,
    )


def image_features(
    image: np.ndarray, shape: tuple[int, ...], sensor: str = "rgb", cell_px: int = 10
) -> np.ndarray:
    """(H, W, 3) uint8 received image -> (R, C, len(IMAGE_FEATURES)): the cell means of the
    estimator's analysis image (the same cells as τ̂), as a grey camera's when ``sensor`` is
    grey (its colour features then 0, whatever colour the decoder painted)."""
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}: expected one of {SENSORS}")
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {image.dtype} {image.shape}")
    if grid_shape(image.shape, cell_px) != tuple(shape):
        raise ValueError(
            f"an image of {image.shape[0]}x{image.shape[1]} px has "
            f"{grid_shape(image.shape, cell_px)} cells of {cell_px} px, τ̂ has {tuple(shape)}"
        )
    analysis, cell = analysis_image(image, cell_px, EstimatorParams())
    if sensor == "grey":
        analysis = panchromatic(analysis)
    rgb = cell_means(analysis.astype(np.float32), cell).astype(np.float64) / 255.0
    brightness, excess_green, excess_blue = colour_indices(rgb)
    columns = (
        brightness,
        excess_blue,
        excess_green,
        ndimage.uniform_filter(brightness, 5, mode="nearest"),
        ndimage.uniform_filter(excess_blue, 5, mode="nearest"),
        ndimage.minimum_filter(brightness, 3, mode="nearest"),
        ndimage.maximum_filter(excess_blue, 3, mode="nearest"),
        ndimage.uniform_filter(brightness, 11, mode="nearest"),
    )
    return np.stack(columns, axis=-1)


def tau_features(tau: np.ndarray, sigma_tau: np.ndarray, tau_min: float) -> np.ndarray:
    """(R, C) τ̂ and per-cell σ_τ -> (R, C, len(TAU_FEATURES)) float64 (the estimator's
    float32 τ̂ is widened here, so the fit and the planner compute the same features)."""
    tau = np.asarray(tau, np.float64)
    seen = tau < tau_min
    if seen.any():
        distance = np.minimum(ndimage.distance_transform_edt(~seen), DISTANCE_CAP)
    else:
        distance = np.full(tau.shape, DISTANCE_CAP)
    share = seen.astype(np.float64)
    mean_5 = ndimage.uniform_filter(tau, 5, mode="nearest")
    square_5 = ndimage.uniform_filter(tau * tau, 5, mode="nearest")
    columns = (
        np.log(np.maximum(np.asarray(sigma_tau, np.float64), 1e-6)),
        tau,
        np.log1p(distance),
        ndimage.uniform_filter(share, 5, mode="nearest"),
        ndimage.uniform_filter(share, 11, mode="nearest"),
        ndimage.minimum_filter(tau, 3, mode="nearest"),
        ndimage.minimum_filter(tau, 7, mode="nearest"),
        mean_5,
        np.sqrt(np.maximum(square_5 - mean_5 * mean_5, 0.0)),
    )
    return np.stack(columns, axis=-1)


def model_inputs(features: np.ndarray) -> np.ndarray:
    """(..., len(FEATURES)) -> (..., INPUTS): the features and log σ_τ times each other."""
    return np.concatenate([features, features[..., :1] * features[..., 1:]], axis=-1)


@dataclass(frozen=True)
class HiddenObstacleModel:
    """P(blocked on the ground | received) per cell, one network per camera (the hand-made
    estimator's file: P(blocked on the original, as that estimator reads it | received))."""

    networks: dict[str, TanhMlp]  # per sensor ("rgb", "grey")

    def probability(
        self,
        tau: np.ndarray,
        sigma_tau: np.ndarray,
        image: np.ndarray,
        tau_min: float,
        sensor: str = "rgb",
        cell_px: int = 10,
    ) -> np.ndarray:
        """(R, C) probabilities for τ̂ read from the received ``image``; 0 where τ̂ < τ_min
        (the plan already treats those cells as obstacles)."""
        features = obstacle_features(tau, sigma_tau, image, tau_min, sensor, cell_px)
        return self.probability_of(features, tau, tau_min, sensor)

    def probability_of(
        self, features: np.ndarray, tau: np.ndarray, tau_min: float, sensor: str = "rgb"
    ) -> np.ndarray:
        """:meth:`probability` from features already computed (:func:`obstacle_features`)."""
        if sensor not in self.networks:
            raise HiddenObstaclesError(
                f"no hidden-obstacle model for sensor {sensor!r}; have {sorted(self.networks)}"
            )
        logits = self.networks[sensor].logits(model_inputs(features))[..., 0]
        p = 1.0 / (1.0 + np.exp(-np.clip(logits, -60.0, 60.0)))
        return np.where(np.asarray(tau) < tau_min, 0.0, p)

    def as_dict(self) -> dict:
        return {
            "features": list(FEATURES),
            "networks": {sensor: net.as_dict() for sensor, net in self.networks.items()},
        }

    @classmethod
    def from_dict(cls, data: dict) -> HiddenObstacleModel:
        if data.get("features") != list(FEATURES):
            raise HiddenObstaclesError(
                f"the model's features {data.get('features')} are not this code's "
                f"{list(FEATURES)}: refit it (scripts/fit_hidden_obstacles.py)"
            )
        networks = data.get("networks")
        if not isinstance(networks, dict) or not networks:
            raise HiddenObstaclesError("the model holds no networks")
        return cls(
            {
                sensor: TanhMlp.from_dict(net, INPUTS, 1, HiddenObstaclesError)
                for sensor, net in networks.items()
            }
        )


def expected_costs(costs: np.ndarray, p_blocked: np.ndarray, blocked_cost: float) -> np.ndarray:
    """E[c] = (1 − p)·c + p·c_blocked per vertex (costs of cells already blocked stay)."""
    p = np.clip(np.asarray(p_blocked, np.float64), 0.0, 1.0)
    return (1.0 - p) * np.asarray(costs, np.float64) + p * blocked_cost


def unseen_obstacle_share(
    p_blocked: np.ndarray, tau: np.ndarray, tau_min: float, seen: np.ndarray
) -> float:
    """The chance that a cell the UGV has not received is an obstacle: the expected obstacle
    share of the cells it has, read-as-blocked cells counting 1 and open ones their p. The
    map's own base rate, since nothing about the unseen cell tells it apart from the rest;
    0 when nothing has been seen (the plan then prices unseen ground by τ alone)."""
    seen = np.asarray(seen, bool)
    if not seen.any():
        return 0.0
    blocked = np.asarray(tau)[seen] < tau_min
    return float(np.mean(np.where(blocked, 1.0, np.asarray(p_blocked)[seen])))


def load_hidden_obstacles(path: Path = SHIPPED_MODEL) -> HiddenObstacleModel:
    """The fitted model at ``path`` (the shipped one by default), read once per process."""
    path = Path(path)
    try:
        stamp = path.stat().st_mtime_ns
    except OSError as error:
        raise HiddenObstaclesError(
            f"no hidden-obstacle model at {path}: run scripts/fit_hidden_obstacles.py"
        ) from error
    return _load(path, stamp)


@functools.lru_cache(maxsize=4)
def _load(path: Path, _mtime_ns: int) -> HiddenObstacleModel:
    try:
        data = json.loads(path.read_text())
        return HiddenObstacleModel.from_dict(data["model"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise HiddenObstaclesError(f"unreadable hidden-obstacle model {path}: {error}") from error
