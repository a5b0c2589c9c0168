"""The whole closed loop without ROS: 16 UAV encoders, the uplink, the UGV decoder and planner.

The ROS nodes run exactly these steps, one per process or callback; this module is the
reference they are checked against, the evaluation's engine and the benchmark's baseline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pathsc.allocation import LinkState
from pathsc.assembly import AssembledMap, EpochAssembler
from pathsc.codecs import Packet, Transceiver, load_transceiver
from pathsc.codecs.image import ImageTransceiver
from pathsc.config import SystemConfig
from pathsc.link import Uplink
from pathsc.maps.base import panchromatic
from pathsc.planner import PlanResult, UgvPlanner
from pathsc.scene_change import ChangeWatch
from pathsc.seeds import Identity
from pathsc.tiling import TileGrid
from pathsc.traversability.cells import grid_shape
from pathsc.traversability.hints import HintReading, hint_map, tile_hint


@dataclass
class EpochResult:
    epoch: int
    packets: list[Packet]
    assembled: AssembledMap
    plan: PlanResult
    delta_sent: np.ndarray
    encode_ms: float  # per tile, median
    decode_ms: float  # the epoch's batch
    assemble_ms: float
    epoch_ms: float

    @property
    def ugv_ms(self) -> float:
        """What the UGV does per epoch: decode, stitch, traversability, graph, Dijkstra,
        MC-LBC."""
        return self.decode_ms + self.assemble_ms + self.plan.ugv_ms


class DirectPipeline:
    def __init__(
        self,
        map_shape: tuple[int, int],
        config: SystemConfig | None = None,
        transceiver: Transceiver | None = None,
    ) -> None:
        self.config = config = config or SystemConfig()
        self.grid = TileGrid(map_shape[0], map_shape[1], config.grid_n)
        self.codec = transceiver or load_transceiver(
            config.codec,
            jpeg_quality=config.jpeg_quality,
            seed=config.seed,
            precision=config.decoder_precision,
        )
        self.channel = config.channel_config()
        self.uplink = config.uplink()
        self.planner = UgvPlanner(
            self.grid, config.planner_config(adaptive=config.codec == "path_sc")
        )
        self.delta = np.full(self.grid.count, config.delta)  # epoch 0: a uniform δ
        # Each UAV's memory of its last capture: a changed scene is sent at the refresh δ.
        self.watches = [ChangeWatch(config.refresh_policy()) for _ in range(self.grid.count)]
        self.epoch = 0

    def run_epoch(self, image: np.ndarray) -> EpochResult:
        start = time.perf_counter()
        epoch = self.epoch
        if self.config.sensor == "grey":
            image = panchromatic(image)
        delta_sent = np.array(
            [
                watch.delta_for(tile, float(commanded))
                # Views of the tiles: send_map cuts the copies it encodes.
                for watch, tile, commanded in zip(
                    self.watches,
                    (image[self.grid.bounds(k)] for k in range(self.grid.count)),
                    self.delta,
                    strict=True,
                )
            ]
        )
        sent = send_map(
            self.codec,
            self.grid,
            image,
            delta_sent,
            self.uplink,
            epoch,
            hints=self.config.hint_reading(),
        )
        assembled = sent.assembled
        plan = self.planner.plan(
            epoch,
            assembled.image,
            assembled.received,
            assembled.delta,
            LinkState(self.config.codec, self.channel.snr_db, self.channel.model),
            sent.hints,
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
            sent.decode_ms,
            sent.assemble_ms,
            (time.perf_counter() - start) * 1e3,
        )


@dataclass
class SentMap:
    packets: list[Packet]
    assembled: AssembledMap
    encode_ms: list[float]  # per tile (the UAVs encode in parallel)
    decode_ms: float  # the UGV decoding every tile of the epoch, as one batch
    assemble_ms: float  # the UGV stitching the decoded tiles into the map
    # The UAVs' obstacle hints as received (HINT_UNKNOWN where none arrived); None: no UAV
    # sent hints
    hints: np.ndarray | None = None
    hint_drops: int = 0  # hints that arrived and did not decode (left unknown)
    captured: tuple[Packet, ...] = ()  # what the UAVs sent, before the channel


def send_map(
    codec: Transceiver,
    grid: TileGrid,
    image: np.ndarray,
    delta: np.ndarray,
    uplink: Uplink,
    epoch: int = 0,
    key: tuple[Identity, ...] = (),
    hints: HintReading | None = None,
) -> SentMap:
    """Every UAV encodes its tile at its δ, the uplink carries it, the UGV decodes the
    epoch's tiles as one batch and stitches them: one epoch of the transmission, timed.
    ``key`` names the scene (a sweep's map); each capture's random draws are keyed by it,
    the epoch and the UAV, as the UAV nodes key theirs by epoch and UAV. With ``hints``
    each UAV also sends its obstacle hint (:mod:`pathsc.traversability.hints`), read so on
    its footprint of ``image``, in the packet's side information, its encode time included."""
    captured, encode = [], []
    for uav_id, tile in enumerate(grid.split(image)):
        t0 = time.perf_counter()
        hint = b""
        if hints is not None:
            footprint = image[grid.footprint(uav_id, hints.margin_px)]
            hint = tile_hint(footprint, grid, uav_id, hints)
        # A budgeted image leaves room for the hint that follows it in the same payload
        sender = codec.reserving(len(hint)) if isinstance(codec, ImageTransceiver) else codec
        packet = sender.encode(tile, float(delta[uav_id]), (*key, epoch, uav_id))
        if hints is not None:
            packet = packet.with_obstacle_hint(hint)
        encode.append((time.perf_counter() - t0) * 1e3)
        row, col = grid.position(uav_id)
        captured.append(packet.with_channel(uav_id=uav_id, epoch=epoch, tile_row=row, tile_col=col))
    # The epoch's packets cross together: the same draws as one by one, their coded side
    # information decoded in shared calls.
    packets = uplink.send_many(captured)
    t1 = time.perf_counter()
    decoded = codec.decode_batch(packets)
    decode_ms = (time.perf_counter() - t1) * 1e3
    t2 = time.perf_counter()
    assembler = EpochAssembler(grid, timeout_s=float("inf"))  # every tile arrives here
    finished: list[AssembledMap] = []
    for received, decoded_tile in zip(packets, decoded, strict=True):
        finished += assembler.add(
            epoch,
            received.uav_id,
            decoded_tile.image if decoded_tile.ok else None,
            received.delta,
            received.payload_bits,
            received.channel_uses,
            received.airtime_s,
            now=0.0,
            hint=received.obstacle_hint,
        )
    assemble_ms = (time.perf_counter() - t2) * 1e3
    assembled = finished[-1]
    sent = tuple(captured)
    if hints is None:
        return SentMap(packets, assembled, encode, decode_ms, assemble_ms, captured=sent)
    # The decoded tiles' hints, as the assembler kept them (the decoder node's too)
    cells = grid_shape(image.shape, hints.cell_px)
    hinted, dropped = hint_map(assembled.hints, grid, cells, hints.kind)
    return SentMap(
        packets, assembled, encode, decode_ms, assemble_ms, hinted, len(dropped), captured=sent
    )
