"""Fit the grey-level land-cover classifier of :mod:`pathsc.traversability.grey_cues`.

The data are synthetic maps in greyscale as the UGV would receive them: the original, two
Gaussian blurs, two JPEG qualities, and Path-SC (δ 0.1, 0.17, 0.3, 0.5) and DeiT-SC
reconstructions over 12 dB AWGN with the LDPC link. Each cell's target is its majority class
among open ground (background and road), woodland, water and building, from the map's labels.
The classifier is fitted on training-seed maps (the seeds the transceivers trained on) and
its figures are measured on held-out calibration-seed maps, per variant: accuracy, and the
area under the ROC curve of each class's probability against the rest (woodland against open
ground, the pair a blurred forest confuses). The same figures for the τ of the colour
estimator run on the same grey input are the control: what the estimator did before.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.link import Uplink
from pathsc.maps import generate_map, panchromatic
from pathsc.maps.base import LandCover
from pathsc.pipeline import send_map
from pathsc.seeds import derive_seed
from pathsc.tiling import TileGrid
from pathsc.traversability import EstimatorParams, estimate_traversability
from pathsc.traversability.cells import cell_means, pad_to_cells
from pathsc.traversability.estimator import analysis_image, grey_cue_tau
from pathsc.traversability.grey_cues import (
    CLASSES,
    FEATURES,
    GreyCueModel,
    cell_features,
    expand_features,
)
from pathsc_apps.experiments.mlp_fit import fit_tanh_mlp, roc_auc

CELL_PX = 10
# Each class's land-cover labels; a cell takes the class that covers most of it.
CLASS_LABELS = {
    "open": (LandCover.BACKGROUND, LandCover.ROAD),
    "woodland": (LandCover.WOODLAND,),
    "water": (LandCover.WATER,),
    "building": (LandCover.BUILDING,),
}
# How a grey map may arrive: (name, codec or None, δ or the degradation's parameter).
VARIANTS: tuple[tuple[str, str | None, float], ...] = (
    ("original", None, 0.0),
    ("blur_4px", None, 4.0),
    ("blur_8px", None, 8.0),
    ("jpeg_10", None, 10.0),
    ("jpeg_30", None, 30.0),
    ("path_sc_0.1", "path_sc", 0.1),
    ("path_sc_0.17", "path_sc", 0.17),
    ("path_sc_0.3", "path_sc", 0.3),
    ("path_sc_0.5", "path_sc", 0.5),
    ("deit_sc_1", "deit_sc", 1.0),
)
LINK = ChannelConfig("awgn", 12.0)


def degrade(grey: np.ndarray, variant: str, map_label: str, codecs: dict) -> np.ndarray:
    """``grey`` as it arrives through ``variant`` (one of VARIANTS), seeded by map and variant."""
    name, codec, value = next(v for v in VARIANTS if v[0] == variant)
    if name == "original":
        return grey
    if name.startswith("blur"):
        return cv2.GaussianBlur(grey, (0, 0), value)
    if name.startswith("jpeg"):
        ok, data = cv2.imencode(".jpg", grey, [cv2.IMWRITE_JPEG_QUALITY, int(value)])
        if not ok:
            raise RuntimeError("OpenCV failed to encode a JPEG")
        return cv2.imdecode(data, cv2.IMREAD_COLOR)  # one band: BGR and RGB are the same
    assert codec is not None
    if codec not in codecs:
        codecs[codec] = load_transceiver(codec)
    grid = TileGrid(grey.shape[0], grey.shape[1], 4)
    uplink = Uplink(LINK, "ldpc", derive_seed("grey-cues", map_label, variant))
    delta = np.full(grid.count, value)
    return send_map(codecs[codec], grid, grey, delta, uplink, key=(map_label,)).assembled.image


def cell_classes(labels: np.ndarray, cell_px: int = CELL_PX) -> np.ndarray:
    """(H, W) LandCover labels -> (R, C) index into CLASSES of each cell's majority class."""
    shares = [
        cell_means(pad_to_cells(np.isin(labels, ids).astype(np.float32), cell_px), cell_px)
        for ids in CLASS_LABELS.values()
    ]
    return np.stack(shares, axis=-1).argmax(axis=-1)


@dataclass
class Samples:
    features: list[np.ndarray]  # (cells, F) per (map, variant)
    classes: list[np.ndarray]  # (cells,)
    variants: list[str]
    colour_tau: list[np.ndarray]  # the colour estimator's τ on the same grey input

    def add(self, image: np.ndarray, classes: np.ndarray, variant: str) -> None:
        # The estimator's own analysis image, so the features are those it will read.
        analysis, cell = analysis_image(image, CELL_PX, EstimatorParams())
        level = cv2.cvtColor(analysis, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
        self.features.append(cell_features(level, cell).reshape(-1, len(FEATURES)))
        self.classes.append(classes.ravel())
        self.variants.append(variant)
        self.colour_tau.append(
            estimate_traversability(image, CELL_PX, estimator="handmade").ravel()
        )


def collect(seeds: Iterable[tuple[str, int]], progress: Callable[[str], None] = print) -> Samples:
    """Every variant of each (preset, seed) map, in greyscale."""
    samples = Samples([], [], [], [])
    codecs: dict = {}
    for preset, seed in seeds:
        aerial = generate_map(1500, seed=seed, preset=preset)
        assert aerial.labels is not None
        classes = cell_classes(aerial.labels)
        grey = panchromatic(aerial.image)
        label = f"{preset}-{seed}"
        t0 = time.perf_counter()
        for variant, _, _ in VARIANTS:
            samples.add(degrade(grey, variant, label, codecs), classes, variant)
        progress(f"  {label}: {len(VARIANTS)} variants in {time.perf_counter() - t0:.1f} s")
    return samples


def fit(samples: Samples, hidden: int = 32, seed: int = 0, iterations: int = 300) -> GreyCueModel:
    """Cross-entropy over CLASSES with a small L2 penalty (:func:`fit_tanh_mlp`)."""
    inputs = expand_features(np.concatenate(samples.features))
    targets = np.concatenate(samples.classes)
    network = fit_tanh_mlp(
        inputs, targets, hidden, len(CLASSES), ("grey-cues", seed), iterations=iterations
    )
    return GreyCueModel(network)


def held_out_figures(model: GreyCueModel, samples: Samples) -> dict:
    """Per variant: accuracy, per-class AUC, and woodland-against-open AUC of the grey τ_cue
    and of the colour estimator's τ on the same input (the control)."""
    params = EstimatorParams()
    woodland, open_ = CLASSES.index("woodland"), CLASSES.index("open")
    figures: dict = {}
    for variant, _, _ in VARIANTS:
        rows = [i for i, v in enumerate(samples.variants) if v == variant]
        if not rows:
            continue
        y = np.concatenate([samples.classes[i] for i in rows])
        p = model.classify(np.concatenate([samples.features[i] for i in rows]))
        colour = np.concatenate([samples.colour_tau[i] for i in rows])
        cue_tau = grey_cue_tau(p, params)
        figures[variant] = {
            "cells": len(y),
            "accuracy": float(np.mean(p.argmax(axis=1) == y)),
            **{
                f"auc_{name}": roc_auc(p[y == k, k], p[y != k, k]) for k, name in enumerate(CLASSES)
            },
            # τ is higher on open ground: AUC of τ, open ground positive, woodland negative
            "auc_open_vs_woodland_grey_cue_tau": roc_auc(
                cue_tau[y == open_], cue_tau[y == woodland]
            ),
            "auc_open_vs_woodland_colour_estimator_tau": roc_auc(
                colour[y == open_], colour[y == woodland]
            ),
        }
    return figures
