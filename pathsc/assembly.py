"""The UGV's epoch assembler: tiles in, whole maps out, never waiting forever.

An epoch's map is complete when all n² tiles arrived, or when ``timeout_s`` passed since its
first tile (the missing tiles are then unknown). Tiles of an epoch already published, or older
than the newest epoch by more than ``max_open`` epochs, are stale: dropped and counted, as are
duplicates. Time comes in as an argument, so the logic is testable without clocks.

A UAV whose tile is missing from a map that had to time out is taken for absent: later maps
are published as soon as every other UAV's tile is in, instead of waiting ``timeout_s`` each
epoch for a UAV that is down. Any packet from it, even a stale one, makes it expected again.

With a ``decode`` function the assembler takes packets and decodes each map's tiles when the
map is published, as one batch (one decoder forward for the 16 tiles of an epoch instead of
16); tiles that do not decode are unknown and counted as ``tile_lost_on_channel``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pathsc.codecs.base import DecodedTile
from pathsc.tiling import TileGrid

BatchDecoder = Callable[[Sequence[Any]], list[DecodedTile]]


@dataclass
class AssembledMap:
    epoch: int
    image: np.ndarray  # (H, W, 3) uint8, missing tiles mid-grey
    received: np.ndarray  # (n²,) bool
    delta: np.ndarray  # (n²,) δ each tile was sent with (nan where missing)
    data_bits: int
    channel_uses: int  # complex channel uses of every packet that arrived
    airtime_s: float
    complete: bool


@dataclass
class _Pending:
    first_seen: float
    tiles: dict[int, Any] = field(default_factory=dict)  # decoded tiles, or packets
    delta: dict[int, float] = field(default_factory=dict)
    bits: int = 0
    channel_uses: int = 0
    airtime: float = 0.0


class EpochAssembler:
    def __init__(
        self,
        grid: TileGrid,
        timeout_s: float,
        max_open: int = 3,
        decode: BatchDecoder | None = None,
    ) -> None:
        self.grid = grid
        self.timeout_s = timeout_s
        self.max_open = max_open
        self.decode = decode
        self._pending: dict[int, _Pending] = {}
        self._last_published = -1
        self.absent: set[int] = set()  # UAVs missing from the last map that timed out
        self.drops: Counter[str] = Counter()

    def add(
        self,
        epoch: int,
        uav_id: int,
        tile: Any,
        delta: float,
        bits: int,
        channel_uses: int,
        airtime_s: float,
        now: float,
    ) -> list[AssembledMap]:
        """Add one tile: a decoded (H, W, 3) array, None when it arrived but could not be
        decoded, or (with ``decode``) the packet itself. Returns the finished maps."""
        if not 0 <= uav_id < self.grid.count:
            self.drops["unknown_uav"] += 1
            return self.poll(now)
        self.absent.discard(uav_id)  # it is sending: wait for it again
        if epoch <= self._last_published:
            self.drops["stale_epoch"] += 1
            return self.poll(now)
        pending = self._pending.setdefault(epoch, _Pending(first_seen=now))
        if uav_id in pending.tiles or uav_id in pending.delta:
            self.drops["duplicate"] += 1
            return self.poll(now)
        if tile is not None:
            pending.tiles[uav_id] = tile
        pending.delta[uav_id] = delta
        pending.bits += bits
        pending.channel_uses += channel_uses
        pending.airtime += airtime_s
        return self.poll(now)

    def poll(self, now: float) -> list[AssembledMap]:
        """Maps that are complete (every UAV, or every UAV not absent) or timed out, oldest
        first; older epochs are given up."""
        finished = []
        for epoch in sorted(self._pending):
            pending = self._pending[epoch]
            complete = len(pending.delta) == self.grid.count
            alive = len(pending.delta) + len(self.absent) == self.grid.count and not (
                self.absent & pending.delta.keys()
            )
            newest = max(self._pending)
            expired = now - pending.first_seen >= self.timeout_s
            overtaken = newest - epoch >= self.max_open
            if complete or alive or expired or overtaken:
                if not (complete or alive):  # it had to time out: who did not send is down
                    self.absent = set(range(self.grid.count)) - pending.delta.keys()
                finished.append(self._publish(epoch, complete))
        return finished

    def _publish(self, epoch: int, complete: bool) -> AssembledMap:
        pending = self._pending.pop(epoch)
        # Everything older than a published epoch is stale from now on.
        for older in [e for e in self._pending if e < epoch]:
            self.drops["stale_epoch"] += len(self._pending.pop(older).delta)
        self._last_published = max(self._last_published, epoch)
        if self.decode is not None and pending.tiles:
            uavs = sorted(pending.tiles)
            decoded = self.decode([pending.tiles[k] for k in uavs])
            self.drops["tile_lost_on_channel"] += sum(not d.ok for d in decoded)
            pending.tiles = {k: d.image for k, d in zip(uavs, decoded, strict=True) if d.ok}
        tiles = [pending.tiles.get(k) for k in range(self.grid.count)]
        received = np.array([t is not None for t in tiles])
        delta = np.array([pending.delta.get(k, np.nan) for k in range(self.grid.count)])
        return AssembledMap(
            epoch,
            self.grid.stitch(tiles, channels=3),
            received,
            delta,
            pending.bits,
            pending.channel_uses,
            pending.airtime,
            complete and bool(received.all()),
        )
