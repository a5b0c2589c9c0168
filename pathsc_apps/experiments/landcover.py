"""Train and measure the land-cover model of :mod:`pathsc.traversability.landcover`.

The data are synthetic training-seed maps (``map_sets.training_seeds``), each seen as the UGV
or a UAV may read it: the original, and a few of the ways the link and the camera degrade it
(:data:`VARIANTS`: Gaussian blur, JPEG, sensor noise, and Path-SC, DeiT-SC and MAE-SC
reconstructions over AWGN and Rayleigh links at several SNRs). Which variants a map gets and
their parameters are drawn from a generator keyed by the map, so a dataset is the same
wherever it is built. Every image is stored as the estimator reads it, the half-resolution
analysis image, with its cells' class shares from the labels as the target.

Training takes random 48x48-cell crops with realistic augmentation applied on the fly:
flips and quarter turns, colour gain, brightness and contrast, greyscale (a one-band camera)
and noise. The loss is the soft cross-entropy between the predicted and the labels' shares,
with cells that are obstacles on the ground weighted up (missing one costs a crossing).

The figures (:func:`held_out_figures`) are measured on held-out calibration-seed maps, per
variant: per-class IoU of each cell's majority class, obstacle recall and precision (the
truth's own rule applied to the predicted shares), and the same obstacle figures for the
hand-made estimator (τ < τ_min) on the same inputs as the control.
"""

from __future__ import annotations

import concurrent.futures
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.link import Uplink
from pathsc.maps import generate_map
from pathsc.pipeline import send_map
from pathsc.planning import CostModel
from pathsc.seeds import derive_seed
from pathsc.tiling import TileGrid
from pathsc.traversability.estimator import EstimatorParams, analysis_image, estimate_traversability
from pathsc.traversability.labels import cell_shares, obstacles_from_shares
from pathsc.traversability.landcover import CLASSES, LandCoverConfig, LandCoverModel, LandCoverNet
from pathsc_apps.experiments.train_config import LandCoverTrainConfig

CELL_PX = 10
# How a map may reach the estimator. Each map gets the original and DRAWN_VARIANTS of the rest.
VARIANTS = ("original", "blur", "jpeg", "noise", "path_sc", "deit_sc", "mae_sc")
DRAWN_VARIANTS = 3
LINKS = (
    ChannelConfig("awgn", 6.0),
    ChannelConfig("awgn", 12.0),
    ChannelConfig("awgn", 18.0),
    ChannelConfig("rayleigh_block", 12.0),
)
PATH_SC_DELTAS = (0.1, 0.17, 0.3, 0.5)
# The held-out figures' fixed variants: (name, variant, parameter, link index).
HELD_OUT_VARIANTS: tuple[tuple[str, str, float, int], ...] = (
    ("original", "original", 0.0, 0),
    ("blur_4px", "blur", 4.0, 0),
    ("jpeg_20", "jpeg", 20.0, 0),
    ("path_sc_0.1_awgn12", "path_sc", 0.1, 1),
    ("path_sc_0.3_awgn12", "path_sc", 0.3, 1),
    ("deit_sc_awgn12", "deit_sc", 1.0, 1),
    ("mae_sc_0.3_awgn12", "mae_sc", 0.3, 1),
)


def degrade(
    image: np.ndarray, variant: str, value: float, link: ChannelConfig, label: str, codecs: dict
) -> np.ndarray:
    """``image`` as it arrives through ``variant`` with parameter ``value`` (blur σ in px,
    JPEG quality, noise σ in grey levels, or δ for the codecs), seeded by map and variant."""
    if variant == "original":
        return image
    if variant == "blur":
        return cv2.GaussianBlur(image, (0, 0), value)
    if variant == "jpeg":
        ok, data = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(value)])
        if not ok:
            raise RuntimeError("OpenCV failed to encode a JPEG")
        return np.ascontiguousarray(cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1])
    if variant == "noise":
        rng = np.random.default_rng(derive_seed("landcover-noise", label, value))
        noisy = image.astype(np.float32) + rng.normal(0.0, value, image.shape)
        return np.clip(noisy, 0, 255).astype(np.uint8)
    if variant not in codecs:
        codecs[variant] = load_transceiver(variant)
    grid = TileGrid(image.shape[0], image.shape[1], 4)
    uplink = Uplink(link, "ldpc", derive_seed("landcover", label, variant, value, link.model))
    delta = np.full(grid.count, value)
    return send_map(codecs[variant], grid, image, delta, uplink, key=(label,)).assembled.image


def drawn_variants(label: str) -> list[tuple[str, str, float, ChannelConfig]]:
    """The original and DRAWN_VARIANTS others of map ``label``, with their parameters."""
    rng = np.random.default_rng(derive_seed("landcover-variants", label))
    chosen = rng.choice(np.arange(1, len(VARIANTS)), DRAWN_VARIANTS, replace=False)
    out: list[tuple[str, str, float, ChannelConfig]] = [("original", "original", 0.0, LINKS[0])]
    for index in sorted(int(i) for i in chosen):
        variant = VARIANTS[index]
        link = LINKS[int(rng.integers(len(LINKS)))]
        value = {
            "blur": float(rng.uniform(1.0, 6.0)),
            "jpeg": float(rng.integers(8, 50)),
            "noise": float(rng.uniform(3.0, 14.0)),
            "path_sc": float(rng.choice(PATH_SC_DELTAS)),
            "deit_sc": 1.0,
            "mae_sc": float(rng.choice(PATH_SC_DELTAS[1:])),
        }[variant]
        out.append((f"{variant}_{value:g}_{link.model}{link.snr_db:g}", variant, value, link))
    return out


@dataclass
class Dataset:
    """Analysis images (uint8) and their cells' class shares (float16), one per map variant."""

    images: list[np.ndarray] = field(default_factory=list)
    shares: list[np.ndarray] = field(default_factory=list)
    names: list[str] = field(default_factory=list)  # "<map>/<variant>"
    handmade_tau: list[np.ndarray] = field(default_factory=list)  # the control, held-out only

    def extend(self, other: Dataset) -> None:
        self.images += other.images
        self.shares += other.shares
        self.names += other.names
        self.handmade_tau += other.handmade_tau

    def save(self, path) -> None:
        np.savez(
            path,
            images=np.stack(self.images),
            shares=np.stack(self.shares),
            names=np.array(self.names),
        )

    @classmethod
    def load(cls, path) -> Dataset:
        with np.load(path) as data:
            return cls(list(data["images"]), list(data["shares"]), [str(n) for n in data["names"]])


def render_map(preset: str, seed: int, held_out: bool) -> Dataset:
    """One map's variants: the drawn ones for training, :data:`HELD_OUT_VARIANTS` held out."""
    aerial = generate_map(1500, seed=seed, preset=preset)
    assert aerial.labels is not None
    label = f"{preset}-{seed}"
    shares = cell_shares(aerial.labels, CELL_PX).astype(np.float16)
    codecs: dict = {}
    variants = (
        [(name, variant, value, LINKS[link]) for name, variant, value, link in HELD_OUT_VARIANTS]
        if held_out
        else drawn_variants(label)
    )
    out = Dataset()
    for name, variant, value, link in variants:
        received = degrade(aerial.image, variant, value, link, label, codecs)
        analysis, _ = analysis_image(received, CELL_PX, EstimatorParams())
        out.images.append(analysis)
        out.shares.append(shares)
        out.names.append(f"{label}/{name}")
        if held_out:
            out.handmade_tau.append(
                estimate_traversability(received, CELL_PX, estimator="handmade")
            )
    return out


def _render(job: tuple[str, int, bool]) -> Dataset:
    torch.set_num_threads(1)
    return render_map(*job)


def collect(
    seeds: Iterable[tuple[str, int]],
    held_out: bool = False,
    workers: int = 2,
    progress: Callable[[str], None] = print,
) -> Dataset:
    """Every map's variants, rendered by ``workers`` processes, in the order of ``seeds``."""
    jobs = [(preset, seed, held_out) for preset, seed in seeds]
    dataset = Dataset()
    t0 = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(workers) as pool:
        for done, part in enumerate(pool.map(_render, jobs), 1):
            dataset.extend(part)
            progress(f"  maps {done}/{len(jobs)} ({time.perf_counter() - t0:.0f} s)")
    return dataset


def augment(images: torch.Tensor, generator: torch.Generator, grey_share: float) -> torch.Tensor:
    """(N, 3, H, W) in [0, 1]: per image colour gain, brightness and contrast, greyscale with
    probability ``grey_share``, and sensor noise."""
    n = images.shape[0]

    def uniform(low: float, high: float, *shape: int) -> torch.Tensor:
        return low + (high - low) * torch.rand(n, *shape, generator=generator)

    gain = uniform(0.85, 1.15, 3, 1, 1)
    contrast = uniform(0.7, 1.3, 1, 1, 1)
    brightness = uniform(-0.08, 0.08, 1, 1, 1)
    mean = images.mean(dim=(1, 2, 3), keepdim=True)
    out = (images * gain - mean) * contrast + mean + brightness
    luminance = (out * torch.tensor([0.299, 0.587, 0.114]).view(1, 3, 1, 1)).sum(1, keepdim=True)
    grey = torch.rand(n, 1, 1, 1, generator=generator) < grey_share
    out = torch.where(grey, luminance.expand_as(out), out)
    noise = uniform(0.0, 0.03, 1, 1, 1) * torch.randn(out.shape, generator=generator)
    return (out + noise).clamp(0.0, 1.0)


def sample_batch(
    dataset: Dataset, settings: LandCoverTrainConfig, cell: int, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Random crops with flips and quarter turns: (N, 3, H, W) images, (N, classes, R, C)."""
    images, targets = [], []
    size = settings.crop_cells
    for _ in range(settings.batch):
        index = int(torch.randint(len(dataset.images), (1,), generator=generator))
        shares = dataset.shares[index]
        top = int(torch.randint(shares.shape[0] - size + 1, (1,), generator=generator))
        left = int(torch.randint(shares.shape[1] - size + 1, (1,), generator=generator))
        image = dataset.images[index][
            top * cell : (top + size) * cell, left * cell : (left + size) * cell
        ]
        target = shares[top : top + size, left : left + size]
        turns = int(torch.randint(4, (1,), generator=generator))
        flip = bool(torch.randint(2, (1,), generator=generator))
        image, target = np.rot90(image, turns), np.rot90(target, turns)
        if flip:
            image, target = image[:, ::-1], target[:, ::-1]
        images.append(torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1))
        targets.append(torch.from_numpy(np.ascontiguousarray(target, np.float32)).permute(2, 0, 1))
    return torch.stack(images).float() / 255.0, torch.stack(targets)


def train(
    dataset: Dataset,
    settings: LandCoverTrainConfig,
    config: LandCoverConfig | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> LandCoverNet:
    """Adam with a cosine schedule on the weighted soft cross-entropy."""
    torch.manual_seed(derive_seed("landcover-init", settings.seed))
    generator = torch.Generator().manual_seed(derive_seed("landcover-batches", settings.seed))
    config = config or LandCoverConfig()
    network = LandCoverNet(config)
    optimiser = torch.optim.Adam(network.parameters(), lr=settings.learning_rate)
    schedule = torch.optim.lr_scheduler.OneCycleLR(
        optimiser, settings.learning_rate, total_steps=settings.steps, pct_start=0.05
    )
    network.train()
    for step in range(settings.steps):
        images, targets = sample_batch(dataset, settings, config.cell, generator)
        images = augment(images, generator, settings.grey_share)
        log_p = F.log_softmax(network(images), dim=1)
        obstacle = torch.from_numpy(obstacles_from_shares(targets.permute(0, 2, 3, 1).numpy()))
        weight = 1.0 + (settings.obstacle_weight - 1.0) * obstacle.float()
        loss = (-(targets * log_p).sum(1) * weight).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        if progress is not None:
            progress(step, float(loss.detach()))
    return network.eval()


def _recall_precision(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    hits = float(np.sum(predicted & truth))
    return {
        "obstacle_recall": hits / max(float(truth.sum()), 1.0),
        "obstacle_precision": hits / max(float(predicted.sum()), 1.0),
    }


def held_out_figures(model: LandCoverModel, dataset: Dataset) -> dict:
    """Per held-out variant and over all: per-class IoU (majority class per cell), obstacle
    recall and precision of the model and of the hand-made estimator (τ < τ_min)."""
    tau_min = CostModel().tau_min
    by_variant: dict[str, list[int]] = {}
    for i, name in enumerate(dataset.names):
        by_variant.setdefault(name.split("/", 1)[1], []).append(i)
    by_variant["all"] = list(range(len(dataset.names)))
    # Each image is read once; the variants and "all" pool the same predictions
    predictions = [model.shares(image).reshape(-1, len(CLASSES)) for image in dataset.images]
    figures: dict = {}
    for variant, rows in by_variant.items():
        truth_shares = np.concatenate(
            [dataset.shares[i].astype(np.float32).reshape(-1, len(CLASSES)) for i in rows]
        )
        predicted = np.concatenate([predictions[i] for i in rows])
        handmade = np.concatenate([dataset.handmade_tau[i].ravel() for i in rows])
        truth_obstacles = obstacles_from_shares(truth_shares)
        truth_class, predicted_class = truth_shares.argmax(1), predicted.argmax(1)
        iou = {}
        for k, name in enumerate(CLASSES):
            union = np.sum((truth_class == k) | (predicted_class == k))
            iou[f"iou_{name}"] = float(
                np.sum((truth_class == k) & (predicted_class == k)) / max(union, 1)
            )
        handmade_figures = _recall_precision(handmade < tau_min, truth_obstacles)
        figures[variant] = {
            "cells": len(truth_class),
            "obstacle_share": float(truth_obstacles.mean()),
            **iou,
            "mean_iou": float(np.mean(list(iou.values()))),
            **_recall_precision(obstacles_from_shares(predicted), truth_obstacles),
            **{f"handmade_{k}": v for k, v in handmade_figures.items()},
        }
    return figures


def single_core_ms(model: LandCoverModel, side: int = 1500, repeats: int = 5) -> float:
    """Median wall time in ms of the model on one ``side`` px map's analysis image, 1 thread."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        analysis = np.random.default_rng(0).integers(0, 256, (side // 2, side // 2, 3), np.uint8)
        model.shares(analysis)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            model.shares(analysis)
            times.append((time.perf_counter() - t0) * 1e3)
        return float(np.median(times))
    finally:
        torch.set_num_threads(previous)
