"""One UAV: capture its tile each epoch, encode at its current δ_k, publish the packet.

Tiles come from ``/uav_<k>/image`` (``map_source:=topic``, fed by a tile publisher or a bag;
the epoch is read from ``header.frame_id`` = ``pathsc_epoch_<t>``) or from a map the node holds
(``map_source:=synthetic`` or a file path), captured at each epoch.

Epoch pacing (``pacing``) for a held map:
* ``event`` (default): epoch t + 1 is captured as soon as the DeltaCommand of epoch t arrives,
  or ``epoch_timeout_s`` after epoch t when none does (a missing UGV never stalls a UAV).
  At start-up the UAV waits up to ``join_timeout_s`` for a (latched) command, so that a UAV
  that restarts mid-run rejoins at the current epoch; otherwise it starts at epoch 0.
* ``rate``: one epoch every 1 / ``rate_hz`` seconds, commands applied when they come.
A DeltaCommand always applies from the next epoch on.
"""

from __future__ import annotations

import math
import sys
import time
from functools import lru_cache

import numpy as np
from pathsc_msgs.msg import DeltaCommand, SemanticPacket
from sensor_msgs.msg import Image

from pathsc.codecs import CODECS, load_transceiver
from pathsc.maps import generate_map, load_image_map
from pathsc.tiling import TileGrid
from pathsc_ros.conversions import image_from_msg
from pathsc_ros.node_support import (
    PathScNode,
    in_range,
    one_of,
    parse_epoch,
    run,
    uav_topic,
)
from pathsc_ros.packets import packet_to_msg
from pathsc_ros.qos import LATCHED, STREAM


@lru_cache(maxsize=2)
def _shared_map(size: int, seed: int, preset: str):
    """UAV nodes in one process photograph the same map: generate it once."""
    return generate_map(size, seed=seed, preset=preset)


class UavEncoderNode(PathScNode):
    def __init__(
        self, uav_id: int | None = None, overrides: dict | None = None, **kwargs: object
    ) -> None:
        parameter_overrides = kwargs.pop("parameter_overrides", [])
        # Every parameter is read-only: no parameter services, which keeps 16 UAVs on one
        # executor from multiplying the entities each spin has to wait on.
        kwargs.setdefault("start_parameter_services", False)
        super().__init__("uav_encoder", parameter_overrides=parameter_overrides, **kwargs)
        defaults = {"uav_id": 0 if uav_id is None else uav_id, **(overrides or {})}
        get = defaults.get
        self.uav_id = int(
            self.declare("uav_id", get("uav_id", 0), "this UAV's index k", in_range(0, 255))
        )
        self.grid_n, map_size = self.declare_map_geometry(get)
        codec = self.declare("codec", get("codec", "path_sc"), "transceiver", one_of(CODECS))
        self.delta = float(
            self.declare("delta", get("delta", 0.5), "initial keep ratio δ_k", in_range(0.0, 1.0))
        )
        self.map_source = str(
            self.declare(
                "map_source",
                get("map_source", "synthetic"),
                "'topic' (tiles on /uav_<k>/image), 'synthetic', or an image file path",
            )
        )
        map_seed = int(self.declare("map_seed", get("map_seed", 0), "synthetic map seed"))
        preset = self.declare(
            "map_preset", get("map_preset", "rural"), "synthetic preset", one_of(("rural", "urban"))
        )
        self.pacing = self.declare(
            "pacing", get("pacing", "event"), "epoch pacing", one_of(("event", "rate"))
        )
        rate_hz = float(
            self.declare("rate_hz", get("rate_hz", 1.0), "epochs per second", in_range(0.01, 100.0))
        )
        self.epoch_timeout_s = float(
            self.declare(
                "epoch_timeout_s",
                get("epoch_timeout_s", 5.0),
                "event pacing: next epoch after this long without a command",
                in_range(0.1, 600),
            )
        )
        self.join_timeout_s = float(
            self.declare(
                "join_timeout_s",
                get("join_timeout_s", 1.0),
                "event pacing: wait this long for a latched command before starting at epoch 0",
                in_range(0.0, 600),
            )
        )
        seed = int(self.declare("seed", get("seed", 0), "random seed (MAE-SC masks)"))
        quality = int(
            self.declare("jpeg_quality", get("jpeg_quality", 30), "JPEG quality", in_range(1, 100))
        )
        if self.uav_id >= self.grid_n**2:
            raise ValueError(f"uav_id {self.uav_id} outside a {self.grid_n}x{self.grid_n} grid")

        self.codec = load_transceiver(codec, jpeg_quality=quality, seed=seed * 1000 + self.uav_id)
        self.tile: np.ndarray | None = None
        if self.map_source != "topic":
            aerial = (
                generate_map(map_size, seed=map_seed, preset=preset)
                if self.map_source == "synthetic"
                else load_image_map(self.map_source, size=map_size)
            )
            grid = TileGrid(aerial.shape[0], aerial.shape[1], self.grid_n)
            self.tile = grid.split(aerial.image)[self.uav_id]
            self.tile_shape = self.tile.shape[:2]
        else:
            self.tile_shape = TileGrid(map_size, map_size, self.grid_n).tile_shape(self.uav_id)

        self.epoch = -1  # last epoch captured
        self.pending_delta: float | None = None
        self.command_epoch = -1
        self.started_at = time.monotonic()
        self.captured_at = 0.0
        self.packets_sent = 0
        self.publisher = self.create_publisher(
            SemanticPacket, uav_topic(self.uav_id, "packet"), STREAM
        )
        self.create_subscription(
            DeltaCommand, uav_topic(self.uav_id, "delta"), self.on_delta, LATCHED
        )
        if self.map_source == "topic":
            self.create_subscription(Image, uav_topic(self.uav_id, "image"), self.on_image, STREAM)
        elif self.pacing == "rate":
            self.create_timer(1.0 / rate_hz, lambda: self.capture(self.epoch + 1))
        else:
            self.create_timer(0.02, self.on_tick)

    # -- inputs ------------------------------------------------------------------------

    def on_delta(self, msg: DeltaCommand) -> None:
        if msg.uav_id != self.uav_id:
            self.drops.drop("delta_for_another_uav", f"got uav_id {msg.uav_id}")
            return
        delta = float(msg.delta)
        if not math.isfinite(delta):
            self.drops.drop("non_finite_delta")
            return
        if not 0.0 <= delta <= 1.0:
            self.drops.drop("delta_clamped", f"{delta} outside [0, 1]")
            delta = min(1.0, max(0.0, delta))
        self.pending_delta = delta
        self.command_epoch = max(self.command_epoch, int(msg.epoch))
        if self.map_source != "topic" and self.pacing == "event":
            self.on_tick()  # the command is the event: capture now, not at the next tick

    def on_image(self, msg: Image) -> None:
        try:
            tile = image_from_msg(msg)
        except ValueError as error:
            self.drops.drop("bad_image", str(error))
            return
        if tile.ndim != 3 or tile.shape[:2] != tuple(self.tile_shape):
            self.drops.drop("wrong_tile_size", f"{tile.shape} instead of {self.tile_shape}")
            return
        epoch = parse_epoch(msg.header.frame_id)
        epoch = self.epoch + 1 if epoch is None else epoch
        if epoch <= self.epoch:
            self.drops.drop("stale_or_duplicate_tile", f"epoch {epoch} after {self.epoch}")
            return
        self.capture(epoch, tile)

    def on_tick(self) -> None:
        now = time.monotonic()
        if self.epoch < 0:
            if self.command_epoch >= 0:
                self.capture(self.command_epoch + 1)  # rejoin a running loop
            elif now - self.started_at >= self.join_timeout_s:
                self.capture(0)
        elif self.command_epoch >= self.epoch or now - self.captured_at >= self.epoch_timeout_s:
            self.capture(max(self.epoch, self.command_epoch) + 1)

    # -- the epoch -----------------------------------------------------------------------

    def capture(self, epoch: int, tile: np.ndarray | None = None) -> None:
        tile = self.tile if tile is None else tile
        if self.pending_delta is not None:
            self.delta, self.pending_delta = self.pending_delta, None
        packet = self.codec.encode(tile, self.delta)
        row, col = divmod(self.uav_id, self.grid_n)
        packet = packet.with_channel(uav_id=self.uav_id, epoch=epoch, tile_row=row, tile_col=col)
        self.publisher.publish(packet_to_msg(packet, self.get_clock().now().to_msg()))
        self.epoch = epoch
        self.captured_at = time.monotonic()
        self.packets_sent += 1

    def diagnostics_values(self) -> dict[str, object]:
        return {"epoch": self.epoch, "delta": self.delta, "packets_sent": self.packets_sent}


def main(args: list[str] | None = None) -> int:
    return run([UavEncoderNode], args)


if __name__ == "__main__":
    sys.exit(main())
