"""One UAV: capture its tile each epoch, encode at its current δ_k, publish the packet.

Tiles come from ``/uav_<k>/image`` (``map_source:=topic``, fed by a camera driver, a tile
publisher or a bag) or from a map the node holds (``map_source:=synthetic`` or a file path),
captured at each epoch. An image is a capture: it becomes the epoch after the UAV's running
epoch (the newer of its last capture and its last command), so a second bag, or a loop of one,
carries on where the first ended; an image with the (non-zero) stamp of the last capture is a
duplicate.
No epoch is ever read from a message's frame_id.

Command epochs pass an :class:`pathsc.epochs.EpochWindow` around the running epoch: a command
far from it (2³² − 1, +1,000,000) is dropped and counted, and only two commands in a row from
elsewhere move the UAV there (a restarted UGV).

Epoch pacing (``pacing``) for a held map:
* ``event`` (default): epoch t + 1 is captured as soon as the DeltaCommand of epoch t arrives,
  or ``epoch_timeout_s`` after epoch t when none does (a missing UGV never stalls a UAV).
  At start-up the UAV waits up to ``join_timeout_s`` for a (latched) command, so that a UAV
  that restarts mid-run rejoins at the current epoch; otherwise it starts at epoch 0.
* ``rate``: one epoch every 1 / ``rate_hz`` seconds, commands applied when they come.
A DeltaCommand always applies from the next epoch on.

A capture whose scene changed since the UAV's last one is sent at ``refresh_delta`` (at least
the command) for that epoch: :mod:`pathsc.scene_change`. The packet carries the δ it was sent
at, and diagnostics count the refreshes.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from pathsc_msgs.msg import DeltaCommand, SemanticPacket
from sensor_msgs.msg import Image
from tf2_msgs.msg import TFMessage

from pathsc.codecs import load_transceiver
from pathsc.config import ConfigError
from pathsc.epochs import Admission, EpochWindow
from pathsc.maps import AerialMap, generate_map, load_image_map, panchromatic
from pathsc.scene_change import ChangeWatch
from pathsc.tiling import TileGrid
from pathsc.traversability.hints import tile_hint
from pathsc_ros.conversions import image_from_msg
from pathsc_ros.frames import system_of, tf_message, uav_transforms
from pathsc_ros.names import TF_STATIC, UAV_DELTA, UAV_IMAGE, UAV_PACKET, resolve
from pathsc_ros.node_support import PathScNode, run
from pathsc_ros.packets import packet_to_msg
from pathsc_ros.qos import LATCHED, STREAM, TF_STATIC_QOS


class UavEncoderNode(PathScNode):
    def __init__(
        self,
        uav_id: int | None = None,
        overrides: Mapping[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__("uav_encoder", **kwargs)
        if uav_id is not None:
            overrides = {**(overrides or {}), "uav_id": uav_id}
        config = self.declare_settings("uav", overrides)
        self.config = config
        self.uav_id = config.uav_id
        if self.get_namespace().rsplit("/", 1)[-1] != f"uav_{self.uav_id}":
            # Its topics are relative (packet, delta, image): only <system>/uav_<k> puts them
            # where the channel and the planner look (pathsc_ros.names).
            raise ConfigError(
                f"UAV {self.uav_id} runs in namespace <system>/uav_{self.uav_id}, not "
                f"{self.get_namespace()!r} (-r __ns:=/uav_{self.uav_id})"
            )
        self.grid_n = config.grid_n
        self.delta = config.delta
        self.codec = load_transceiver(
            config.codec, jpeg_quality=config.jpeg_quality, seed=config.seed
        )
        grid = TileGrid(config.map_size, config.map_size, self.grid_n)
        self.tile: np.ndarray | None = None
        self.hint_reading = config.hint_reading()  # topic-fed: margin 0 (SystemConfig checks)
        margin = 0 if self.hint_reading is None else self.hint_reading.margin_px
        self.footprint: np.ndarray | None = None  # what the camera sees: the tile and margin
        if config.map_source != "topic":
            aerial = _aerial_map(
                config.map_source, config.map_size, config.map_seed, config.map_preset
            )
            if aerial.fitting():
                self.get_logger().info(f"map {aerial.fitting()}")
            grid = TileGrid(aerial.shape[0], aerial.shape[1], self.grid_n)
            self.tile = grid.split(aerial.image)[self.uav_id]
            self.footprint = aerial.image[grid.footprint(self.uav_id, margin)]
        self.grid = grid
        self.tile_shape = grid.tile_shape(self.uav_id)
        # This UAV's part of the TF tree, latched as a tf2 static broadcaster latches it
        tf_static = resolve(system_of(self.get_namespace()), TF_STATIC)
        self.tf_static = self.create_publisher(TFMessage, tf_static, TF_STATIC_QOS)
        stamp = self.get_clock().now().to_msg()
        transforms = uav_transforms(grid, self.uav_id, config.metres_per_pixel)
        self.tf_static.publish(tf_message(transforms, stamp))
        self.change_watch = ChangeWatch(config.refresh_policy())

        self.epoch = -1  # last epoch captured
        self.pending_delta: float | None = None
        self.command_epoch = -1
        self.window = EpochWindow(config.epoch_look_ahead)
        self.last_stamp: tuple[int, int] | None = None  # of the last captured image
        self.started_at = time.monotonic()
        self.captured_at = 0.0
        self.packets_sent = 0
        self.publisher = self.create_publisher(SemanticPacket, UAV_PACKET, STREAM)
        self.create_subscription(DeltaCommand, UAV_DELTA, self.on_delta, LATCHED)
        # Topic-fed: the newest tile (and its capture stamp) while the channel is not matched.
        self.waiting_tile: tuple[np.ndarray, Time | None] | None = None
        if config.map_source == "topic":
            self.create_subscription(Image, UAV_IMAGE, self.on_image, STREAM)
            self.create_timer(0.02, self._send_waiting_tile)
        elif config.pacing == "rate":
            self.create_timer(1.0 / config.rate_hz, lambda: self.capture(self.epoch + 1))
        else:
            self.create_timer(0.02, self.on_tick)

    # -- inputs ------------------------------------------------------------------------

    def on_delta(self, msg: DeltaCommand) -> None:
        self.heard()
        if msg.uav_id != self.uav_id:
            self.drops.drop("delta_for_another_uav", f"got uav_id {msg.uav_id}")
            return
        delta = float(msg.delta)
        if not math.isfinite(delta):
            self.drops.drop("non_finite_delta")
            return
        if not 0.0 < delta <= 1.0:  # 0 is what an empty (default) DeltaCommand carries
            self.drops.drop("delta_out_of_range", f"{delta} outside (0, 1]; δ stays {self.delta}")
            return
        epoch = int(msg.epoch)
        admission = self.admit_epoch(self.window, epoch, "command", self.running)
        if admission is None:
            return
        if admission is Admission.RESYNC:
            self.epoch = self.command_epoch = epoch - 1
        elif epoch < self.command_epoch:
            self.drops.drop("stale_command", f"epoch {epoch} after {self.command_epoch}")
            return
        low, high = self.config.delta_min, self.config.delta_max
        if not low <= delta <= high:
            self.drops.drop("delta_clamped", f"{delta} outside [{low}, {high}]")
            delta = min(high, max(low, delta))
        self.pending_delta = delta
        self.command_epoch = max(self.command_epoch, epoch)
        self.window.advance(self.running)
        if self.config.map_source != "topic" and self.config.pacing == "event":
            self.on_tick()  # the command is the event: capture now, not at the next tick

    def on_image(self, msg: Image) -> None:
        self.heard()
        try:
            tile = image_from_msg(msg)
        except ValueError as error:
            self.drops.drop("bad_image", str(error))
            return
        if tile.ndim != 3 or tile.shape[:2] != tuple(self.tile_shape):
            self.drops.drop("wrong_tile_size", f"{tile.shape} instead of {self.tile_shape}")
            return
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if stamp == self.last_stamp and stamp != (0, 0):  # (0, 0): unstamped, not judged
            self.drops.drop("duplicate_tile", f"stamp {stamp[0]}.{stamp[1]:09d} again")
            return
        self.last_stamp = stamp
        captured = None if stamp == (0, 0) else msg.header.stamp  # the capture time, kept
        if self.publisher.get_subscription_count() == 0:
            # Nobody would receive it (the channel, maybe on another host, is not matched
            # yet): keep the newest tile until it is, as a held map's epoch 0 waits too.
            if self.waiting_tile is not None:
                self.drops.drop("tile_replaced_before_channel", "a newer tile came first")
            self.waiting_tile = (tile, captured)
            return
        self.capture(self.running + 1, tile, captured)

    def _send_waiting_tile(self) -> None:
        if self.waiting_tile is not None and self.publisher.get_subscription_count() > 0:
            (tile, captured), self.waiting_tile = self.waiting_tile, None
            self.capture(self.running + 1, tile, captured)

    @property
    def running(self) -> int:
        """The UAV's running epoch: its last capture or its last command, the newer."""
        return max(self.epoch, self.command_epoch)

    def on_tick(self) -> None:
        now = time.monotonic()
        if self.epoch < 0:
            if self.command_epoch >= 0:
                self.capture(self.command_epoch + 1)  # rejoin a running loop
            elif now - self.started_at >= self.config.join_timeout_s and (
                self.publisher.get_subscription_count() > 0
                or now - self.started_at >= self.config.starvation_s
            ):
                # Epoch 0 waits for the channel to subscribe (it may still be importing its
                # link), but never longer than the starvation limit.
                self.capture(0)
        elif (
            self.command_epoch >= self.epoch
            or now - self.captured_at >= self.config.epoch_timeout_s
        ):
            self.capture(self.running + 1)

    # -- the epoch -----------------------------------------------------------------------

    def capture(
        self, epoch: int, tile: np.ndarray | None = None, stamp: Time | None = None
    ) -> None:
        """Encode and send epoch ``epoch``'s tile (the held map's, or ``tile`` from a topic),
        stamped with its capture time: ``stamp`` (an image's), else now."""
        footprint = self.footprint if tile is None else tile  # a topic-fed UAV's is its tile
        tile = self.tile if tile is None else tile
        if tile is None or footprint is None:  # a topic-fed UAV captures when a tile arrives
            raise RuntimeError("capture() without a tile on a topic-fed UAV")
        grey = self.config.sensor == "grey"  # a one-band camera
        if grey:
            tile = panchromatic(tile)
        if self.pending_delta is not None:
            self.delta, self.pending_delta = self.pending_delta, None
        delta = self.change_watch.delta_for(tile, self.delta)  # a changed scene: refreshed
        packet = self.codec.encode(tile, delta, (epoch, self.uav_id))
        if self.hint_reading is not None:  # what this UAV reads on its footprint
            seen = panchromatic(footprint) if grey else footprint
            hint = tile_hint(seen, self.grid, self.uav_id, self.hint_reading)
            packet = packet.with_obstacle_hint(hint)
        row, col = divmod(self.uav_id, self.grid_n)
        packet = packet.with_channel(uav_id=self.uav_id, epoch=epoch, tile_row=row, tile_col=col)
        stamp = self.get_clock().now().to_msg() if stamp is None else stamp
        self.publisher.publish(packet_to_msg(packet, stamp))
        self.epoch = epoch
        self.window.advance(epoch)
        self.captured_at = time.monotonic()
        self.packets_sent += 1

    def diagnostics_values(self) -> dict[str, object]:
        return {
            "epoch": self.epoch,
            "delta": self.delta,
            "packets_sent": self.packets_sent,
            "refreshes": self.change_watch.refreshes,
        }


@functools.lru_cache(maxsize=2)
def _aerial_map(source: str, size: int, seed: int, preset: str) -> AerialMap:
    """The map every UAV photographs one tile of, made once per process: 16 UAVs composed
    in one process would otherwise generate the same 1500-px map 16 times (1.4 s each)."""
    if source == "synthetic":
        return generate_map(size, seed=seed, preset=preset)
    try:
        return load_image_map(source, size=size)
    except ValueError as error:  # unreadable, or too small to tile
        raise ConfigError(f"map_source: {error}") from error


def main(args: list[str] | None = None) -> int:
    return run([UavEncoderNode], args)


if __name__ == "__main__":
    sys.exit(main())
