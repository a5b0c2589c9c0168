"""The frontier F_t of Algorithm 1: the vertices whose traversability changed since t − 1.

The paper marks u when |τ̂_t(u) − τ̂_{t−1}(u)| exceeds a tolerance (``rule="paper"``). In a
closed loop, every epoch's received map carries fresh channel noise and new δ_k, so that
reading marks almost every cell: W_t covered 92-96 % of the map, and online MC-LBC cost more
than the offline pass.

``rule="noise"`` (our reading, the default) marks the changes that the link does not explain:

1. **Cells.** u is in F_t when |Δτ̂(u)| exceeds the level that channel noise alone reaches
   in only a small share of cells (the 99.9th percentile), for u's tile under both epochs'
   conditions (codec, δ_k, SNR, channel); the larger of the two levels counts. The level is
   calibrated like σ_τ² (``scripts/calibrate.py``): each held-out map is sent twice at the same
   δ through independent channel draws, and |τ̂_a − τ̂_b| is measured per cell
   (``frontier_noise.json``). Where no calibration covers a codec, the analytic channel term
   of :class:`pathsc.allocation.perturbation.AnalyticPerturbation` stands in.
2. **Tiles.** A tile whose δ_k (or SNR) changed enough to change its σ_τ² by more than
   ``sigma_change`` (relative) joins F_t whole: its vertex variances, and so the priorities of
   the paths through it, are not those of t − 1.

3. **Refreshed tiles.** A tile sent at a δ above the one the allocator commanded for it joins
   F_t whole: a UAV does that only when its own capture changed (:mod:`pathsc.scene_change`),
   so the deviation is the UAV's report of a change, at no extra bit. It also covers the
   changes that the cell test cannot tell from noise (a change of 0.1-0.3 in τ is within the
   noise level of a tile at δ ≈ 0.9) and a tile whose σ_τ² hardly moved (0.92 to 1.0). A
   command lost on the way makes a false report at worst: a larger window.

A true change of the scene (a flood, a vehicle, rubble) moves τ̂ by far more than channel
noise, so it passes the cell test; a static scene under noise passes it in about one cell in
a thousand.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pathsc.allocation.perturbation import (
    CalibrationTable,
    LinkState,
    PerturbationModel,
    calibrated_file,
)
from pathsc.traversability.estimator import DEFAULT_ESTIMATOR

FRONTIER_RULES = ("noise", "paper")
SHIPPED_NOISE_TABLE = Path(__file__).with_name("frontier_noise.json")


class NoiseLevels:
    """|Δτ̂| that channel noise alone exceeds in one cell in a thousand, per tile."""

    def __init__(self, table: CalibrationTable | None) -> None:
        self.table = table

    @classmethod
    def shipped(cls, estimator: str = DEFAULT_ESTIMATOR) -> NoiseLevels:
        """The levels calibrated for ``estimator``'s τ̂ (``calibrated_file``)."""
        path = calibrated_file(SHIPPED_NOISE_TABLE, estimator)
        return cls(CalibrationTable.load(path) if path.exists() else None)

    def level(self, codec: str, delta: np.ndarray, snr_db: float, channel: str) -> np.ndarray:
        if self.table is not None:
            try:
                return self.table.lookup(codec, delta, snr_db, channel)
            except KeyError:
                pass
        return analytic_level(np.asarray(delta, float), snr_db, channel)


def analytic_level(delta: np.ndarray, snr_db: float, channel: str) -> np.ndarray:
    """Fallback: 4 standard deviations of the difference of two draws of the analytic
    channel term 0.1·10^(−SNR/20) (x1.6 on Rayleigh), plus a floor of 0.02."""
    sigma = 0.1 * 10.0 ** (-snr_db / 20.0) * (1.6 if channel.startswith("rayleigh") else 1.0)
    return np.full(np.shape(delta), 4.0 * np.sqrt(2.0) * sigma + 0.02)


@dataclass(frozen=True)
class EpochLink:
    """What the frontier needs of one epoch besides τ̂: each tile's δ_k and the link."""

    tau: np.ndarray
    delta: np.ndarray  # (n²,)
    link: LinkState


def noise_frontier(
    current: EpochLink,
    previous: EpochLink,
    owners: np.ndarray,
    levels: NoiseLevels,
    perturbation: PerturbationModel,
    sigma_change: float,
) -> np.ndarray:
    """F_t by the noise rule (module docstring); ``owners`` maps each cell to its tile."""

    def level(epoch: EpochLink) -> np.ndarray:
        link = epoch.link
        return levels.level(link.codec, epoch.delta, link.snr_db, link.channel)

    def variance(epoch: EpochLink) -> np.ndarray:
        link = epoch.link
        return perturbation.tau_variance(link.codec, epoch.delta, link.snr_db, link.channel)

    cells = np.abs(current.tau - previous.tau) > np.maximum(level(current), level(previous))[owners]
    now, before = variance(current), variance(previous)
    tiles = np.abs(now - before) > sigma_change * np.maximum(before, 1e-12)
    return cells | tiles[owners]


REFRESH_TOLERANCE = 1e-3  # δ travels as float32 and is clamped by the UAV: not a deviation


def refreshed_tiles(sent: np.ndarray, commanded: np.ndarray) -> np.ndarray:
    """(n²,) the tiles sent above their commanded δ (rule 3 of the module docstring)."""
    return np.asarray(sent, float) > np.asarray(commanded, float) + REFRESH_TOLERANCE
