"""The vertex perturbation model: Var(ε_u) as a function of codec, δ_k, SNR and channel.

The calibration (``scripts/calibrate.py``, codec issue) measures σ_τ², the variance of the
received traversability τ̂_u − τ_u, per (codec, channel) on a δ x SNR grid; this module reads
it. The allocator needs the variance of the vertex COST c = (κ/τ)², which the delta method
gives: Var(c_u) ≈ (dc/dτ)² σ_τ² = (2κ²/τ_u³)² σ_τ², with τ_u clipped at τ_min so that
blocked vertices do not dominate. Both the cost gaps Δw and these variances scale with κ²,
so z, ξ and δ do not depend on κ.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from pathsc.traversability.estimator import DEFAULT_ESTIMATOR, ESTIMATORS


@dataclass(frozen=True)
class LinkState:
    """How an epoch's tiles crossed the uplink: what the perturbation model reads."""

    codec: str
    snr_db: float
    channel: str


class PerturbationModel(Protocol):
    def tau_variance(
        self, codec: str, delta: np.ndarray, snr_db: float, channel: str
    ) -> np.ndarray:
        """σ_τ² for tiles sent with keep ratios ``delta`` (any shape, broadcast)."""
        ...


@dataclass(frozen=True)
class AnalyticPerturbation:
    """Default until a calibration table is shipped: σ_τ = base + sparsity·(1 − δ) + noise·√N0.

    Reasoning behind the form: dropped tokens are inpainted, so the error grows with the
    dropped share (1 − δ); channel noise adds error in proportion to the noise amplitude
    √N0 = 10^(−SNR/20); Rayleigh fading is worse by a constant factor at equal mean SNR.
    """

    base: float = 0.02
    sparsity: float = 0.12
    noise: float = 0.10
    rayleigh_factor: float = 1.6

    def tau_variance(
        self, codec: str, delta: np.ndarray, snr_db: float, channel: str
    ) -> np.ndarray:
        delta = np.clip(np.asarray(delta, float), 0.0, 1.0)
        noise = self.noise * 10.0 ** (-snr_db / 20.0)
        if channel.startswith("rayleigh"):
            noise *= self.rayleigh_factor
        sigma = self.base + self.sparsity * (1.0 - delta) + noise
        return sigma**2


@dataclass(frozen=True)
class CalibrationTable:
    """Measured σ_τ² on a (δ, SNR) grid per (codec, channel), interpolated bilinearly (the
    frontier's noise levels use the same layout, :mod:`pathsc.allocation.frontier`).

    JSON layout: ``{"deltas": [...], "snr_db": [...], "tables": {"codec/channel":
    [[σ² per SNR] per δ]}}``. Queries outside the grid are clamped to its edge.
    """

    deltas: np.ndarray
    snr_db: np.ndarray
    tables: dict[str, np.ndarray]

    @classmethod
    def load(cls, path: str | Path) -> CalibrationTable:
        data = json.loads(Path(path).read_text())
        tables = {key: np.asarray(v, float) for key, v in data["tables"].items()}
        table = cls(np.asarray(data["deltas"], float), np.asarray(data["snr_db"], float), tables)
        for key, values in tables.items():
            if values.shape != (len(table.deltas), len(table.snr_db)):
                raise ValueError(
                    f"calibration {key}: shape {values.shape} does not match the "
                    f"{len(table.deltas)}x{len(table.snr_db)} grid"
                )
        return table

    def save(self, path: str | Path) -> None:
        data = {
            "deltas": self.deltas.tolist(),
            "snr_db": self.snr_db.tolist(),
            "tables": {k: v.tolist() for k, v in self.tables.items()},
        }
        Path(path).write_text(json.dumps(data, indent=1))

    def tau_variance(
        self, codec: str, delta: np.ndarray, snr_db: float, channel: str
    ) -> np.ndarray:
        return self.lookup(codec, delta, snr_db, channel)

    def lookup(self, codec: str, delta: np.ndarray, snr_db: float, channel: str) -> np.ndarray:
        """The tabled value for tiles sent with keep ratios ``delta`` (any shape)."""
        key = f"{codec}/{'rayleigh' if channel.startswith('rayleigh') else channel}"
        if key not in self.tables:
            raise KeyError(f"no calibration for {key}; have {sorted(self.tables)}")
        interpolate = RegularGridInterpolator((self.deltas, self.snr_db), self.tables[key])
        delta = np.clip(np.asarray(delta, float), self.deltas[0], self.deltas[-1])
        snr = np.full_like(delta, np.clip(snr_db, self.snr_db[0], self.snr_db[-1]))
        return interpolate(np.stack([delta, snr], axis=-1))


def vertex_cost_variance(
    tau_hat: np.ndarray, tau_variance: np.ndarray, kappa: float, tau_min: float
) -> np.ndarray:
    """Var(c_u) by the delta method: (2κ²/τ³)²·σ_τ², τ clipped at τ_min."""
    tau = np.maximum(np.asarray(tau_hat, float), tau_min)
    slope = 2.0 * kappa**2 / tau**3
    return slope**2 * tau_variance


SHIPPED_TABLE = Path(__file__).with_name("sigma2_table.json")


def calibrated_file(default: Path, estimator: str) -> Path:
    """The shipped calibration file for ``estimator``: σ_τ² and the frontier's noise levels
    are statistics of τ̂, so each estimator has its own (``NAME.json`` for the default,
    ``NAME.<estimator>.json`` for another; ``scripts/calibrate.py --estimator``)."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}: expected one of {ESTIMATORS}")
    if estimator == DEFAULT_ESTIMATOR:
        return default
    return default.with_name(f"{default.stem}.{estimator}{default.suffix}")


def default_perturbation(estimator: str = DEFAULT_ESTIMATOR) -> PerturbationModel:
    """The shipped calibration table of ``estimator`` when there is one, the analytic model
    otherwise."""
    path = calibrated_file(SHIPPED_TABLE, estimator)
    if path.exists():
        return _TableWithFallback(CalibrationTable.load(path), AnalyticPerturbation())
    return AnalyticPerturbation()


@dataclass(frozen=True)
class _TableWithFallback:
    """The table for the codecs and channels it covers, the analytic model for the rest."""

    table: CalibrationTable
    fallback: AnalyticPerturbation

    def tau_variance(
        self, codec: str, delta: np.ndarray, snr_db: float, channel: str
    ) -> np.ndarray:
        try:
            return self.table.tau_variance(codec, delta, snr_db, channel)
        except KeyError:
            return self.fallback.tau_variance(codec, delta, snr_db, channel)
