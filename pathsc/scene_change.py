"""The UAV's own view of change: send a tile whose scene changed at full detail once.

The UGV's frontier F_t (:mod:`pathsc.allocation.frontier`) can only follow what it receives.
A tile sent at a low δ_k comes back smooth, and a flood or a vehicle on it may not show: in
the closed loop at 12 dB, cells whose true traversability changed by more than 0.1 moved the
received τ̂ by a median of 0.011 when their tile was sent at δ ≈ 0.17, and the window missed
every one of them. The UAV, on the other hand, holds its previous capture at full resolution.

So each UAV compares its capture with the previous one. When the scene changed, it sends
this epoch's tile at ``refresh_delta`` (at least its commanded δ_k) instead of the command:
an event-triggered refresh, our extension to Algorithm 1. The packet carries the δ it was
sent at, so the UGV sees the change at full detail, its σ_τ² model knows the tile's
perturbation, and the δ change itself puts the tile in F_t. The next epoch the scene equals
the previous capture again and the UAV follows the command.

The test, on grey levels: both captures are averaged over ``block_px`` x ``block_px`` blocks
and the tile changed when some block's mean moved by more than ``threshold`` levels. Block
means average sensor noise down (σ = 5 levels per pixel is 1.4 on a 5 x 5 block's
difference), while a car-sized object moves its blocks by tens of levels. A refresh costs
channel uses: the closed-loop benchmark reports the mean δ sent on a changing map beside a
static one (``scripts/bench.py allocation``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class RefreshPolicy:
    refresh_delta: float = 1.0  # δ a changed tile is sent at; 0 turns refreshes off
    threshold: float = 24.0  # grey levels a block's mean must move
    block_px: int = 5

    def __post_init__(self) -> None:
        if not 0.0 <= self.refresh_delta <= 1.0:
            raise ValueError(f"refresh_delta {self.refresh_delta} outside [0, 1]")
        if self.threshold <= 0 or self.block_px < 1:
            raise ValueError("threshold must be positive and block_px at least 1")

    @property
    def enabled(self) -> bool:
        return self.refresh_delta > 0.0


class ChangeWatch:
    """One UAV's memory of its last capture, and the δ each new capture is sent at."""

    def __init__(self, policy: RefreshPolicy | None = None) -> None:
        self.policy = policy or RefreshPolicy()
        self._previous: np.ndarray | None = None
        self.refreshes = 0

    def delta_for(self, tile: np.ndarray, commanded: float) -> float:
        """The δ to send ``tile`` at: ``commanded``, or the refresh δ when the scene changed
        since the last capture. Remembers ``tile`` as the last capture."""
        blocks = self._block_means(tile)
        previous, self._previous = self._previous, blocks
        if not self.policy.enabled or previous is None or previous.shape != blocks.shape:
            return commanded
        if float(np.abs(blocks - previous).max()) <= self.policy.threshold:
            return commanded
        self.refreshes += 1
        return max(commanded, self.policy.refresh_delta)

    def _block_means(self, tile: np.ndarray) -> np.ndarray:
        grey = (
            cv2.cvtColor(np.ascontiguousarray(tile), cv2.COLOR_RGB2GRAY) if tile.ndim == 3 else tile
        )
        block = self.policy.block_px
        rows, cols = max(1, grey.shape[0] // block), max(1, grey.shape[1] // block)
        return cv2.resize(grey.astype(np.float32), (cols, rows), interpolation=cv2.INTER_AREA)
