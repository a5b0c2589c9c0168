"""The path priority ξ = f(z) = |z|·φ(z) (Proposition 1) and the accuracy estimate Q (eq. 10)."""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)


def z_scores(weight_gap: np.ndarray, var_optimal: float, var_candidates: np.ndarray) -> np.ndarray:
    """z = Δw_j / sqrt(σ²_{p*} + σ²_{p_j}) with Δw_j = W(p*) − W(p_j) (eq. 9)."""
    spread = np.sqrt(np.maximum(var_optimal + np.asarray(var_candidates, float), 1e-300))
    return np.asarray(weight_gap, float) / spread


def priority(z: np.ndarray) -> np.ndarray:
    """ξ = |z|·φ(z): how fast Q changes with the candidate's variance; peaks at |z| = 1."""
    z = np.asarray(z, float)
    return np.abs(z) * _INV_SQRT_2PI * np.exp(-0.5 * z * z)


def path_accuracy(weight_gap: np.ndarray, var_optimal: float, var_candidates: np.ndarray) -> float:
    """Q(p* = p̂*) = Π_j Φ(Δw_j / sqrt(σ²_{p*} + σ²_{p_j})) under independence (eq. 10).

    Δw_j = W(p*) − W(p_j) ≤ 0 for candidates heavier than the optimum, so with the paper's
    sign each factor is P(Δŵ_j ≥ 0) read as "p* stays lighter than p_j": Φ(−Δw_j/σ).
    """
    z = z_scores(weight_gap, var_optimal, var_candidates)
    return float(np.prod(ndtr(-z)))
