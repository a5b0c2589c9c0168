"""Fit the hidden-obstacle model of :mod:`pathsc.planner.hidden_obstacles`.

The data are synthetic maps received through the shipped Path-SC as the UGV would receive them
(:data:`RECEPTIONS`: one δ for every tile, or δ drawn per tile from a mix, over 12 dB AWGN and a 6
dB AWGN and a 12 dB block-Rayleigh link), with a colour and a grey camera. Each cell that the
received map calls traversable is a sample; its target is whether it is an obstacle on the ground
(the map's land-cover labels through the truth's class table,
:func:`~pathsc.traversability.labels.label_traversability`): the planner prices the chance of
meeting a true obstacle, not the chance that its own estimator on the original would have called the
cell one (that estimator misses woodland and buildings the labels hold). Cells of a tile that did
not arrive (under block fading, its coded side information in an outage) are no samples: the UGV
reads them as ``unknown_tau`` and prices them by the unseen-ground share
(:func:`unseen_obstacle_share`), never by this model, and the routes measured here treat them the
same way. The model is fitted per camera on training-seed maps and measured on held-out calibration-
seed maps: the hidden-obstacle rate, the AUC, the calibration (mean p against the observed rate in
bands of p) and what it does to routes: per received map, four start/goal pairs planned on the plain
and on the expected cost, weighed on the ground's graph (τ*).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from pathsc.allocation.perturbation import default_perturbation
from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.link import Uplink
from pathsc.maps import generate_map, panchromatic
from pathsc.metrics import compare_paths
from pathsc.pipeline import send_map
from pathsc.planner import PlannerConfig
from pathsc.planner.hidden_obstacles import (
    HiddenObstacleModel,
    expected_costs,
    image_features,
    model_inputs,
    tau_features,
    unseen_obstacle_share,
)
from pathsc.planning import CostModel, choose_endpoints, shortest_path
from pathsc.seeds import derive_seed
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.traversability.labels import label_traversability
from pathsc_apps.experiments.mlp_fit import fit_tanh_mlp, roc_auc

CELL_PX = 10
CODEC = "path_sc"
SENSORS = ("rgb", "grey")
MIX = (0.1, 0.17, 0.3, 0.5, 0.75, 1.0)
# (name, the δ a tile may be sent at, drawn uniformly per tile, the link)
RECEPTIONS: tuple[tuple[str, tuple[float, ...], ChannelConfig], ...] = (
    *((f"awgn12_{d}", (d,), ChannelConfig("awgn", 12.0)) for d in (0.1, 0.17, 0.3, 0.5, 1.0)),
    ("awgn12_mix", MIX, ChannelConfig("awgn", 12.0)),
    ("awgn6_mix", MIX, ChannelConfig("awgn", 6.0)),
    ("rayleigh12_mix", MIX, ChannelConfig("rayleigh_block", 12.0)),
)
PAIRS = 4  # start/goal pairs per held-out received map
# The fit keeps every hidden obstacle and this share of the other cells, weighted by its
# inverse, so the likelihood is that of all cells (p stays calibrated) at a fifth of the data.
NEGATIVE_SHARE = 0.2


@dataclass
class Received:
    """One map as one camera saw it and as it arrived through one reception."""

    map_label: str
    sensor: str
    reception: str
    tau: np.ndarray  # (R, C) τ̂ on the received map, unknown_tau where the tile was lost
    reference: np.ndarray  # (R, C) τ* of the ground (the labels), whatever the camera
    sigma_tau: np.ndarray  # (R, C) σ_τ of each cell's tile as sent
    image_features: np.ndarray  # (R, C, len(IMAGE_FEATURES)) float32, of the received image
    arrived: np.ndarray  # (R, C) bool: the cell's tile arrived

    def features(self, tau_min: float) -> np.ndarray:
        """(R, C, len(FEATURES)): the model's features of this reception."""
        return np.concatenate(
            [tau_features(self.tau, self.sigma_tau, tau_min), self.image_features], axis=-1
        )

    def sampled(self, tau_min: float) -> np.ndarray:
        """(R, C) bool: the cells that are samples, those the received map calls traversable,
        of the tiles that arrived."""
        return (self.tau >= tau_min) & self.arrived


@dataclass
class Collection:
    received: list[Received] = field(default_factory=list)

    def of_sensor(self, sensor: str) -> list[Received]:
        return [r for r in self.received if r.sensor == sensor]

    def samples(self, sensor: str, tau_min: float) -> tuple[np.ndarray, np.ndarray]:
        """(inputs, targets) of every sample of ``sensor`` (:meth:`Received.sampled`)."""
        inputs, targets = [], []
        for r in self.of_sensor(sensor):
            sampled = r.sampled(tau_min)
            inputs.append(model_inputs(r.features(tau_min))[sampled])
            targets.append((r.reference < tau_min)[sampled])
        return np.concatenate(inputs), np.concatenate(targets).astype(np.float64)


def collect(
    seeds: Iterable[tuple[str, int]],
    progress: Callable[[str], None] = print,
    size: int = 1500,
) -> Collection:
    """Every reception of each (preset, seed) map, for each camera."""
    codec = load_transceiver(CODEC)
    perturbation = default_perturbation()
    collection = Collection()
    for preset, seed in seeds:
        t0 = time.perf_counter()
        aerial = generate_map(size, seed=seed, preset=preset)
        label = f"{preset}-{seed}"
        grid = TileGrid(size, size, 4)
        truth = label_traversability(aerial.labels, CELL_PX)
        for sensor in SENSORS:
            image = aerial.image if sensor == "rgb" else panchromatic(aerial.image)
            reference = truth
            owners = grid.cell_owners(*reference.shape)
            for name, levels, link in RECEPTIONS:
                rng = np.random.default_rng(derive_seed("hidden-obstacles", label, sensor, name))
                delta = rng.choice(levels, grid.count)
                uplink = Uplink(link, "ldpc", derive_seed("hidden-obstacles-link", label, name))
                sent = send_map(codec, grid, image, delta, uplink, key=(label, sensor, name))
                received = sent.assembled.image
                arrived = sent.assembled.received[owners]
                tau = estimate_traversability(received, CELL_PX, sensor=sensor)
                tau[~arrived] = PlannerConfig.unknown_tau  # as the UGV reads a lost tile
                sigma = np.sqrt(perturbation.tau_variance(CODEC, delta, link.snr_db, link.model))
                seen = image_features(received, tau.shape, sensor, CELL_PX).astype(np.float32)
                collection.received.append(
                    Received(label, sensor, name, tau, reference, sigma[owners], seen, arrived)
                )
        progress(
            f"  {label}: {len(SENSORS) * len(RECEPTIONS)} receptions in "
            f"{time.perf_counter() - t0:.1f} s"
        )
    return collection


def fit(
    collection: Collection,
    hidden: int = 16,
    cost: CostModel | None = None,
    seed: int = 0,
) -> HiddenObstacleModel:
    """One logistic-output network per camera (:func:`fit_tanh_mlp`, binary cross-entropy)."""
    cost = cost or CostModel()
    networks = {}
    for sensor in SENSORS:
        inputs, targets = collection.samples(sensor, cost.tau_min)
        rng = np.random.default_rng(derive_seed("hidden-obstacles-subsample", sensor, seed))
        kept, weights = sample_weights(targets, rng)
        networks[sensor] = fit_tanh_mlp(
            inputs[kept],
            targets[kept],
            hidden,
            1,
            ("hidden-obstacles", sensor, seed),
            penalty=1e-5,
            weights=weights,
        )
    return HiddenObstacleModel(networks)


def sample_weights(targets: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Which samples a fit keeps and their weights: every hidden obstacle at weight 1, the
    other cells at random with chance NEGATIVE_SHARE and weight 1 / NEGATIVE_SHARE, so the
    weighted likelihood is that of all cells."""
    always = np.asarray(targets) > 0
    kept = always | (rng.random(len(always)) < NEGATIVE_SHARE)
    weights = np.where(always[kept], 1.0, 1.0 / NEGATIVE_SHARE)
    return kept, weights


def planning_costs(
    model: HiddenObstacleModel, received: Received, cost: CostModel
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The model's p on a received map (lost tiles at the unseen-obstacle share, as the UGV
    prices them) and the vertex costs the two planners plan on: plain and expected."""
    r = received
    p = model.probability_of(r.features(cost.tau_min), r.tau, cost.tau_min, r.sensor)
    p[~r.arrived] = unseen_obstacle_share(p, r.tau, cost.tau_min, r.arrived)
    plain = cost.vertex_costs(r.tau)
    return p, {"plain": plain, "expected": expected_costs(plain, p, cost.blocked_cost)}


def held_out_figures(
    model: HiddenObstacleModel, collection: Collection, cost: CostModel | None = None
) -> dict:
    """Per camera and reception: the cells' figures and the routes' (plain against expected)."""
    cost = cost or CostModel()
    figures: dict = {}
    for sensor in SENSORS:
        for name, _, _ in RECEPTIONS:
            group = [r for r in collection.of_sensor(sensor) if r.reception == name]
            if not group:
                continue
            p_cells, hidden = [], []
            weights: dict[str, list[float]] = {"plain": [], "expected": []}
            crossings = {"plain": 0, "expected": 0}
            unroutable = 0  # maps whose corners no open ground joins: cells only, no routes
            for r in group:
                p, planned = planning_costs(model, r, cost)
                sampled = r.sampled(cost.tau_min)
                p_cells.append(p[sampled])
                hidden.append((r.reference < cost.tau_min)[sampled])
                original, blocked = cost.vertex_costs(r.reference), ~cost.traversable(r.reference)
                for pair in range(PAIRS):
                    pair_seed = derive_seed("hidden-obstacles-pair", r.map_label, pair)
                    try:
                        s, g = choose_endpoints(~blocked, pair_seed)
                    except ValueError:  # dense woodland walls every corner off
                        unroutable += 1
                        break
                    best = shortest_path(original, s, g).vertices
                    for rule, costs in planned.items():
                        route = shortest_path(costs, s, g).vertices
                        row = compare_paths(original, blocked, best, route).as_dict()
                        weights[rule].append(float(row["weight_error"]))
                        crossings[rule] += int(row["non_traversable_traversals"] > 0)
            p_all, y = np.concatenate(p_cells), np.concatenate(hidden)
            runs = len(weights["plain"])
            figures[f"{sensor}/{name}"] = {
                "cells": len(y),
                "hidden_rate": float(y.mean()),
                "mean_p": float(p_all.mean()),
                "auc": roc_auc(p_all[y], p_all[~y]),
                "calibration": calibration(p_all, y),
                "runs": runs,
                "maps_without_routes": unroutable,
                **{
                    f"{rule}_{stat}": value
                    for rule in ("plain", "expected")
                    for stat, value in (
                        ("weight_error_mean", float(np.mean(weights[rule]))),
                        ("weight_error_median", float(np.median(weights[rule]))),
                        ("crossing_share", crossings[rule] / runs),
                    )
                },
            }
    return figures


def calibration(p: np.ndarray, hidden: np.ndarray) -> list[dict]:
    """Mean p against the observed hidden rate, in bands of p cut at its quantiles."""
    edges = np.quantile(p, [0.0, 0.5, 0.8, 0.9, 0.95, 0.99, 1.0])
    bands = []
    for low, high in itertools.pairwise(edges):
        member = (p >= low) & (p <= high)
        bands.append(
            {
                "p_from": float(low),
                "p_to": float(high),
                "cells": int(member.sum()),
                "mean_p": float(p[member].mean()),
                "observed": float(hidden[member].mean()),
            }
        )
    return bands
