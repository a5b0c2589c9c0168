"""Held-out measurements of the transceivers: the σ² table the allocator reads, and the
quality figures of the model card.

For a codec sent at a uniform δ over a channel, the received map's traversability τ̂ is
compared cell by cell with the original's τ: ε_u = τ̂_u − τ_u. Var(ε) per (codec, δ, SNR,
channel) is the perturbation model of Section IV (:class:`CalibrationTable`); the share of
cells whose traversable/non-traversable class survives, the τ MAE and the PSNR are the model
card's quality figures.

Every figure is taken over the tiles that arrived, and the share that did not is its own
figure. Under block fading a tile whose coded side information (Path-SC's keep mask, MAE-SC's
mask) falls in an outage does not arrive; the UGV knows that and treats it by its own rule
(:mod:`pathsc.planner`: the prior τ and the unseen-ground obstacle share), so σ_τ² describes a
tile that was received. Counting the mid-grey stand-in as decoder error would inflate σ_τ²
(Path-SC at 0 dB block Rayleigh, δ = 0.5, on the two calibration maps: 10 of 32 tiles lost,
0.109 against 0.087 over the arrived ones) and would lift the frontier's noise level to
|Δτ̂| ≈ 1, which no change exceeds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from pathsc.allocation.perturbation import CalibrationTable
from pathsc.channels import ChannelConfig
from pathsc.codecs import Transceiver
from pathsc.link import Uplink
from pathsc.pipeline import send_map
from pathsc.planning import CostModel
from pathsc.tiling import TileGrid
from pathsc.traversability import DEFAULT_ESTIMATOR, estimate_traversability


@dataclass(frozen=True)
class Quality:
    psnr_db: float
    class_agreement: float  # share of cells with the same traversable/non-traversable class
    tau_mae: float
    tau_variance: float  # Var(τ̂ − τ)
    bits_per_map: float
    tiles_lost: float = 0.0  # share of tiles that did not arrive (the figures above exclude them)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0**2 / mse)


def measure(
    codec: Transceiver,
    images: list[np.ndarray],
    delta: float,
    channel: str,
    snr_db: float,
    seed: int = 0,
    digital: str = "ldpc",
    estimator: str = DEFAULT_ESTIMATOR,
) -> Quality:
    """Send every image at a uniform δ and compare what arrives with the original, over the
    tiles that arrived (see the module's docstring)."""
    model = CostModel()
    errors, agreement, psnrs, bits, lost = [], [], [], [], []
    for index, image in enumerate(images):
        grid = TileGrid(image.shape[0], image.shape[1], 4)
        uplink = Uplink(ChannelConfig(channel, snr_db), digital, seed + index)
        sent = send_map(codec, grid, image, np.full(grid.count, delta), uplink)
        arrived = sent.assembled.received
        lost.append(1.0 - float(np.mean(arrived)))
        bits.append(sent.assembled.data_bits)
        if not arrived.any():
            continue
        tau = estimate_traversability(image, estimator=estimator)
        tau_hat = estimate_traversability(sent.assembled.image, estimator=estimator)
        cells = arrived[grid.cell_owners(*tau.shape)]
        errors.append(tau_hat[cells] - tau[cells])
        agreement.append(
            np.mean(model.traversable(tau)[cells] == model.traversable(tau_hat)[cells])
        )
        pixels = arrived[grid.cell_owners(*image.shape[:2])]
        psnrs.append(psnr(sent.assembled.image[pixels], image[pixels]))
    if not errors:
        raise ValueError(f"no tile arrived at {channel} {snr_db:g} dB, δ = {delta:g}")
    error = np.concatenate(errors)
    return Quality(
        float(np.mean(psnrs)),
        float(np.mean(agreement)),
        float(np.mean(np.abs(error))),
        float(np.var(error)),
        float(np.mean(bits)),
        float(np.mean(lost)),
    )


def _grid(
    codecs: dict[str, Transceiver],
    deltas: tuple[float, ...],
    snrs: tuple[float, ...],
    channels: tuple[str, ...],
    value: Callable[[str, Transceiver, float, str, float], float],
    progress: Callable[[], None] | None,
) -> CalibrationTable:
    """``value(name, codec, δ, channel, SNR)`` on a δ x SNR grid per codec/channel. Only
    Path-SC depends on δ: the other codecs are measured once per SNR, at δ = 1."""
    tables = {}
    for name, codec in codecs.items():
        fixed = name != "path_sc"  # DeiT-SC, MAE-SC and JPEG do not depend on δ
        for channel in channels:
            grid = np.zeros((len(deltas), len(snrs)))
            for j, snr in enumerate(snrs):
                for i, delta in enumerate(deltas):
                    if fixed and i > 0:
                        grid[i, j] = grid[0, j]
                        continue
                    grid[i, j] = value(name, codec, 1.0 if fixed else delta, channel, snr)
                    if progress:
                        progress()
            tables[f"{name}/{'rayleigh' if channel.startswith('rayleigh') else channel}"] = grid
    return CalibrationTable(np.array(deltas, float), np.array(snrs, float), tables)


def calibrate(
    codecs: dict[str, Transceiver],
    images: list[np.ndarray],
    deltas: tuple[float, ...],
    snrs: tuple[float, ...],
    channels: tuple[str, ...],
    progress: Callable[[], None] | None = None,
    estimator: str = DEFAULT_ESTIMATOR,
) -> tuple[CalibrationTable, dict]:
    """The σ_τ² table of ``estimator``'s τ̂ on a δ x SNR grid per codec/channel, and every
    measurement made."""
    measured: dict[str, dict] = {}

    def variance(name: str, codec: Transceiver, delta: float, channel: str, snr: float) -> float:
        quality = measure(codec, images, delta, channel, snr, estimator=estimator)
        measured[f"{name}/{channel}/{delta:g}/{snr:g}"] = asdict(quality)
        return quality.tau_variance

    return _grid(codecs, deltas, snrs, channels, variance, progress), measured


def noise_quantile(
    codec: Transceiver,
    images: list[np.ndarray],
    delta: float,
    channel: str,
    snr_db: float,
    quantile: float,
    seed: int = 0,
    estimator: str = DEFAULT_ESTIMATOR,
) -> float:
    """The ``quantile`` of |τ̂_a − τ̂_b| over cells, for each image sent twice at the same δ
    through independent channel draws (epochs 0 and 1): what noise alone moves τ̂ by. Cells
    of a tile lost in either epoch are left out: the UGV knows it lost the tile, and the
    mid-grey stand-in's |Δτ̂| is no noise level."""
    changes = []
    for index, image in enumerate(images):
        grid = TileGrid(image.shape[0], image.shape[1], 4)
        uplink = Uplink(ChannelConfig(channel, snr_db), seed=seed + index)
        delta_k = np.full(grid.count, delta)
        first, second = (send_map(codec, grid, image, delta_k, uplink, epoch) for epoch in (0, 1))
        a = estimate_traversability(first.assembled.image, estimator=estimator)
        b = estimate_traversability(second.assembled.image, estimator=estimator)
        both = (first.assembled.received & second.assembled.received)[grid.cell_owners(*a.shape)]
        changes.append(np.abs(a - b)[both])
    change = np.concatenate(changes)
    if change.size == 0:
        raise ValueError(f"no tile arrived twice at {channel} {snr_db:g} dB, δ = {delta:g}")
    return float(np.quantile(change, quantile))


def frontier_noise(
    codecs: dict[str, Transceiver],
    images: list[np.ndarray],
    deltas: tuple[float, ...],
    snrs: tuple[float, ...],
    channels: tuple[str, ...],
    quantile: float = 0.999,
    progress: Callable[[], None] | None = None,
    estimator: str = DEFAULT_ESTIMATOR,
) -> CalibrationTable:
    """The frontier's noise levels (:mod:`pathsc.allocation.frontier`) on a δ x SNR grid per
    codec/channel: the |Δτ̂| that channel noise alone exceeds in 1 − ``quantile`` of cells."""

    def level(_: str, codec: Transceiver, delta: float, channel: str, snr: float) -> float:
        return noise_quantile(codec, images, delta, channel, snr, quantile, estimator=estimator)

    return _grid(codecs, deltas, snrs, channels, level, progress)
