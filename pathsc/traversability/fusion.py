"""The UGV's traversability map fused over epochs (our extension, ``PlannerConfig.fuse_epochs``).

The paper's UGV plans each epoch on that epoch's received map alone. But in the closed loop
every epoch brings a new reception of the same ground: fresh channel noise and, since
Path-SC's δ_k move between epochs, other kept tokens and so another reconstruction. One
epoch's map can open a single obstacle cell (the route then crosses it); the next epoch's
rarely opens the same one. Fusion keeps what the UGV already received.

Estimator, per cell: the precision-weighted mean of τ̂ over the epochs since the cell last
changed, each epoch weighted by 1/σ_τ² of the cell's tile as sent (the calibrated
perturbation model at the tile's codec, δ_k, SNR and channel), so a tile sent at δ 0.9
outweighs the same tile at δ 0.2.

Changes of the scene must not be averaged away. A cell restarts from the new epoch's value
when its τ̂ differs from the fused value by more than ``z`` standard deviations of what two
receptions of the same ground differ by, sqrt(σ_τ²(new) + 1/Σ 1/σ_τ²(fused)); z = 3.29 is
two-sided 0.1 % under a normal error. σ_τ², not the channel noise alone, sets the scale
because receptions at different δ_k reconstruct the same ground differently. A whole tile
restarts when the caller says so (a UAV that sent above its command reports a changed
capture). Tiles that did not arrive keep their fused value; cells never received read NaN.

What the weights are not: σ_τ² includes the reconstruction's bias, which repeats when a tile
is sent again at the same δ, so the fused precision is a weighting, not a variance; the
planner's σ_τ-based extensions keep reading the per-epoch σ_τ.

A companion per cell, pooled with the same weights and restarts: the probability that the
cell is an obstacle (the hidden-obstacle model's p of each epoch's own reception, 1 where
that epoch read the cell as blocked). Averaging τ̂ first and asking the model afterwards
would show it a smoother map than the single receptions it was fitted on, and would let two
open readings outvote one that saw the obstacle; pooling the per-epoch probabilities
(a linear opinion pool, which does not assume the receptions' errors independent: they share
the decoder's bias) keeps each epoch's evidence at its own weight.
"""

from __future__ import annotations

import numpy as np

CHANGE_Z = 3.29  # |Δτ̂| beyond this many standard deviations restarts a cell


class TraversabilityFusion:
    """Running precision-weighted τ̂ per cell of a fixed grid of tiles."""

    def __init__(self, owners: np.ndarray, tiles: int, change_z: float = CHANGE_Z) -> None:
        if not change_z > 0:
            raise ValueError(f"change_z must be positive, not {change_z}")
        self.change_z = change_z
        self.owners = np.asarray(owners)  # (rows, cols) tile index of each cell
        if self.owners.size and not 0 <= self.owners.min() <= self.owners.max() < tiles:
            raise ValueError(f"cell owners must index {tiles} tiles")
        self.tiles = tiles
        self.precision = np.zeros(self.owners.shape)  # Σ 1/σ² of the fused receptions
        self.weighted = np.zeros(self.owners.shape)  # Σ τ̂/σ²
        self.weighted_blocked: np.ndarray | None = None  # Σ p/σ², once p is given

    def update(
        self,
        tau: np.ndarray,
        variance: np.ndarray,
        received: np.ndarray,
        restart: np.ndarray | None = None,
        p_blocked: np.ndarray | None = None,
    ) -> np.ndarray:
        """Fuse one epoch; returns the fused τ̂ (grid shape, NaN where nothing arrived yet).

        ``tau``: the epoch's τ̂ (grid shape); per tile (n²,): ``variance`` σ_τ² as sent,
        ``received`` whether the tile arrived, ``restart`` tiles whose history is void (a
        reported change); ``p_blocked`` (grid shape, in [0, 1]): the epoch's obstacle
        probability per cell, pooled beside τ̂ (:meth:`pooled_blocked`). Give it in every
        epoch or in none."""
        tau = np.asarray(tau, float)
        per_tile = {"variance": variance, "received": received}
        if restart is not None:
            per_tile["restart"] = restart
        for name, values in per_tile.items():
            if np.shape(values) != (self.tiles,):
                raise ValueError(
                    f"{name} needs one value per tile ({self.tiles},), got {np.shape(values)}"
                )
        if tau.shape != self.owners.shape:
            raise ValueError(f"tau has shape {tau.shape}, the grid {self.owners.shape}")
        pooling = self.weighted_blocked is not None
        if (p_blocked is None and pooling) or (
            p_blocked is not None and not pooling and self.precision.any()
        ):
            raise ValueError("p_blocked must be given in every epoch or in none")
        if p_blocked is not None:
            p_blocked = np.asarray(p_blocked, float)
            if p_blocked.shape != self.owners.shape:
                raise ValueError(
                    f"p_blocked has shape {p_blocked.shape}, the grid {self.owners.shape}"
                )
            if not np.all((p_blocked >= 0) & (p_blocked <= 1)):
                raise ValueError("p_blocked must be in [0, 1] on every cell")
            if self.weighted_blocked is None:
                self.weighted_blocked = np.zeros(self.owners.shape)
        variance = np.asarray(variance, float)
        if np.any(~(variance > 0)):
            raise ValueError("variance must be positive on every tile")
        arrived = np.asarray(received, bool)
        fresh = arrived[self.owners]
        known = self.precision > 0
        fused = np.divide(self.weighted, self.precision, out=np.zeros_like(tau), where=known)
        spread = variance[self.owners] + np.divide(
            1.0, self.precision, out=np.zeros_like(tau), where=known
        )
        changed = known & (np.abs(tau - fused) > self.change_z * np.sqrt(spread))
        if restart is not None:
            changed |= np.asarray(restart, bool)[self.owners]
        reset = fresh & changed
        self.precision[reset] = 0.0
        self.weighted[reset] = 0.0
        weight = 1.0 / variance[self.owners]
        self.precision[fresh] += weight[fresh]
        self.weighted[fresh] += (weight * tau)[fresh]
        if p_blocked is not None and self.weighted_blocked is not None:
            self.weighted_blocked[reset] = 0.0
            self.weighted_blocked[fresh] += (weight * p_blocked)[fresh]
        return self.estimate()

    def estimate(self) -> np.ndarray:
        """The fused τ̂ (grid shape), NaN on cells no reception has covered."""
        return self._weighted_mean(self.weighted)

    def pooled_blocked(self) -> np.ndarray:
        """The obstacle probability pooled over the fused epochs (grid shape), weighted as τ̂
        is; NaN on cells no reception has covered."""
        if self.weighted_blocked is None:
            raise ValueError("no p_blocked was given to pool")
        return self._weighted_mean(self.weighted_blocked)

    def _weighted_mean(self, weighted: np.ndarray) -> np.ndarray:
        out = np.full(self.owners.shape, np.nan)
        np.divide(weighted, self.precision, out=out, where=self.precision > 0)
        return out
