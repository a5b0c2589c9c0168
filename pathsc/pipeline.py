"""The whole closed loop without ROS: 16 UAV encoders, the uplink, the UGV decoder and planner.

The ROS nodes run exactly these steps, one per process or callback; this module is the
reference they are checked against, the evaluation's engine and the benchmark's baseline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from pathsc.assembly import AssembledMap, EpochAssembler
from pathsc.channels import ChannelConfig, DigitalLink
from pathsc.codecs import Packet, Transceiver, load_transceiver
from pathsc.codecs.base import DecodedTile
from pathsc.link import Uplink
from pathsc.tiling import TileGrid
from pathsc.ugv import PlannerConfig, PlanResult, UgvPlanner


@dataclass(frozen=True)
class SystemConfig:
    codec: str = "path_sc"
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    digital: DigitalLink = field(default_factory=DigitalLink)
    grid_n: int = 4
    initial_delta: float = 0.5  # epoch 0 is sent at a uniform δ
    seed: int = 0
    planner: PlannerConfig = field(default_factory=PlannerConfig)


@dataclass
class EpochResult:
    epoch: int
    packets: list[Packet]
    assembled: AssembledMap
    plan: PlanResult
    delta_sent: np.ndarray
    encode_ms: float  # per tile, median
    decode_ms: float  # per tile, median
    epoch_ms: float


class DirectPipeline:
    def __init__(
        self,
        map_shape: tuple[int, int],
        config: SystemConfig | None = None,
        transceiver: Transceiver | None = None,
    ) -> None:
        self.config = config or SystemConfig()
        self.grid = TileGrid(map_shape[0], map_shape[1], self.config.grid_n)
        self.codec = transceiver or load_transceiver(self.config.codec, seed=self.config.seed)
        self.uplink = Uplink(self.config.channel, self.config.digital, self.config.seed)
        planner = self.config.planner
        if planner.adaptive and self.config.codec != "path_sc":
            planner = replace(planner, adaptive=False)
        self.planner = UgvPlanner(self.grid, planner)
        self.delta = np.full(self.grid.count, self.config.initial_delta)
        self.epoch = 0

    def run_epoch(self, image: np.ndarray) -> EpochResult:
        start = time.perf_counter()
        epoch = self.epoch
        delta_sent = self.delta.copy()
        sent = send_map(self.codec, self.grid, image, delta_sent, self.uplink, epoch)
        assembled = sent.assembled
        plan = self.planner.plan(
            epoch,
            assembled.image,
            assembled.received,
            assembled.delta,
            self.config.codec,
            self.config.channel.snr_db,
            self.config.channel.model,
        )
        if self.config.codec == "path_sc":
            self.delta = plan.delta_next
        self.epoch += 1
        return EpochResult(
            epoch,
            sent.packets,
            assembled,
            plan,
            delta_sent,
            float(np.median(sent.encode_ms)),
            float(np.median(sent.decode_ms)),
            (time.perf_counter() - start) * 1e3,
        )


@dataclass
class SentMap:
    packets: list[Packet]
    assembled: AssembledMap
    encode_ms: list[float]
    decode_ms: list[float]


def send_map(
    codec: Transceiver,
    grid: TileGrid,
    image: np.ndarray,
    delta: np.ndarray,
    uplink: Uplink,
    epoch: int = 0,
) -> SentMap:
    """Every UAV encodes its tile at its δ, the uplink carries it, the UGV decodes and
    stitches: one epoch of the transmission, timed per tile."""
    assembler = EpochAssembler(grid, timeout_s=float("inf"))
    packets, encode, decode, finished = [], [], [], []
    for uav_id, tile in enumerate(grid.split(image)):
        t0 = time.perf_counter()
        packet = codec.encode(tile, float(delta[uav_id]))
        encode.append((time.perf_counter() - t0) * 1e3)
        row, col = grid.position(uav_id)
        received = uplink.send(
            packet.with_channel(uav_id=uav_id, epoch=epoch, tile_row=row, tile_col=col)
        )
        packets.append(received)
        t1 = time.perf_counter()
        decoded: DecodedTile = codec.decode(received)
        decode.append((time.perf_counter() - t1) * 1e3)
        finished += assembler.add(
            epoch,
            uav_id,
            decoded.image if decoded.ok else None,
            received.delta,
            received.payload_bits,
            received.airtime_s,
            now=0.0,
        )
    return SentMap(packets, finished[-1], encode, decode)
