"""Decode every received packet and publish each epoch's stitched map.

A map goes out when all n² tiles of its epoch arrived, or ``timeout_s`` after its first tile
with the missing ones marked unknown; late packets of published epochs, and epochs outside the
window around the last published one, are dropped and counted
(:class:`pathsc.assembly.EpochAssembler`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from pathsc_msgs.msg import ReceivedMap, SemanticPacket
from sensor_msgs.msg import Image

from pathsc.assembly import AssembledMap, EpochAssembler
from pathsc.codecs import DecodedTile, Packet, Transceiver, load_transceiver
from pathsc.codecs.native_messages import NATIVE_MESSAGES
from pathsc.codecs.semantic import SemanticTransceiver
from pathsc.tiling import TileGrid
from pathsc_ros.conversions import image_to_msg, to_msg_array
from pathsc_ros.names import UGV_MAP_IMAGE, UGV_RECEIVED_MAP, UGV_RX_PACKET
from pathsc_ros.node_support import PathScNode, run
from pathsc_ros.packets import packet_from_msg
from pathsc_ros.qos import FLEET_STREAM, LATEST


class UgvDecoderNode(PathScNode):
    def __init__(self, overrides: Mapping[str, Any] | None = None, **kwargs: Any) -> None:
        super().__init__("ugv_decoder", **kwargs)
        self.config = self.declare_settings("decoder", overrides)
        size = self.config.map_size
        self.grid = TileGrid(size, size, self.config.grid_n)
        self.assembler = EpochAssembler(
            self.grid,
            timeout_s=self.config.timeout_s,
            decode=self._decode_batch,
            look_ahead=self.config.epoch_look_ahead,
        )
        self.codecs: dict[str, Transceiver] = {}
        self.channel = ("", 0.0)
        self.codec_name = ""
        self.maps_published = 0
        self.map_publisher = self.create_publisher(ReceivedMap, UGV_RECEIVED_MAP, LATEST)
        self.image_publisher = self.create_publisher(Image, UGV_MAP_IMAGE, LATEST)
        self.create_subscription(SemanticPacket, UGV_RX_PACKET, self.on_packet, FLEET_STREAM)
        self.create_timer(0.05, lambda: self._assemble(lambda now: self.assembler.poll(now)))

    def _codec(self, name: str) -> Transceiver:
        if name not in self.codecs:
            codec = load_transceiver(
                name, seed=self.config.seed, precision=self.config.decoder_precision
            )
            if isinstance(codec, SemanticTransceiver):
                self.get_logger().info(
                    f"{name} decodes in {codec.precision} ({codec.precision_reason})"
                )
            self.codecs[name] = codec
        return self.codecs[name]

    def _decode_batch(self, packets: Sequence[Packet]) -> list[DecodedTile]:
        """An epoch's packets, decoded per codec as one batch each (in arrival order)."""
        decoded: dict[int, DecodedTile] = {}
        for codec in {p.codec for p in packets}:
            group = [i for i, p in enumerate(packets) if p.codec == codec]
            tiles = self._codec(codec).decode_batch([packets[i] for i in group])
            decoded.update(zip(group, tiles, strict=True))
        return [decoded[i] for i in range(len(packets))]

    def _assemble(self, step: Callable[[float], list[AssembledMap]]) -> None:
        """Run one assembler step; count its new drops and publish the maps it finished."""
        before, absent = dict(self.assembler.drops), set(self.assembler.absent)
        finished = step(time.monotonic())
        for cause, count in self.assembler.drops.items():
            for _ in range(count - before.get(cause, 0)):
                self.drops.drop(cause)
        if self.assembler.absent - absent:
            self.get_logger().warning(
                f"UAVs {sorted(self.assembler.absent - absent)} sent no tile within "
                f"{self.config.timeout_s} s of a map's first: not waiting for them until "
                "they are back (pathsc.assembly)"
            )
        if absent - self.assembler.absent:
            self.get_logger().info(f"UAVs {sorted(absent - self.assembler.absent)} are back")
        self.publish(finished)

    def on_packet(self, msg: SemanticPacket) -> None:
        self.heard()
        try:
            packet = packet_from_msg(msg)
            packet.validate()
            if packet.uav_id >= self.grid.count:
                self.drops.drop("unknown_uav", f"uav_id {packet.uav_id}")
                return
            packet.validate_link()
            if (packet.tile_height, packet.tile_width) != self.grid.tile_shape(packet.uav_id):
                raise ValueError(
                    f"tile {packet.tile_height}x{packet.tile_width} does not fit "
                    f"UAV {packet.uav_id}'s place in the map"
                )
            self._codec(packet.codec).check(packet)  # now: one bad packet never spoils a batch
        except (ValueError, TypeError, RuntimeError) as error:
            self.drops.drop("undecodable_packet", str(error))
            return
        self.codec_name = packet.codec
        self.channel = (packet.channel_model, packet.snr_db)
        stamp_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self._assemble(
            lambda now: self.assembler.add(
                packet.epoch,
                packet.uav_id,
                packet,  # decoded with its epoch's batch when the map is published
                packet.delta,
                packet.payload_bits,
                packet.channel_uses,
                packet.airtime_s,
                now,
                stamp_ns,
                packet.obstacle_hint,
            )
        )

    def publish(self, maps: list[AssembledMap]) -> None:
        for assembled in maps:
            # Stamped with the epoch's capture time (the newest of its packets), not now.
            if assembled.stamp_ns:
                sec, nanosec = divmod(assembled.stamp_ns, 10**9)
                stamp = Time(sec=sec, nanosec=nanosec)
            else:
                stamp = self.get_clock().now().to_msg()
            image = image_to_msg(assembled.image, "map", stamp)
            msg = ReceivedMap(
                epoch=assembled.epoch,
                image=image,
                data_volume_bits=int(assembled.data_bits),
                channel_uses=int(assembled.channel_uses),
                airtime_s=float(assembled.airtime_s),
                complete=bool(assembled.complete),
                codec=self.codec_name,
                channel_model=self.channel[0],
                snr_db=float(self.channel[1]),
            )
            msg.header.stamp = stamp
            msg.header.frame_id = "map"
            msg.tile_received = [bool(v) for v in assembled.received]
            msg.delta = to_msg_array(np.nan_to_num(assembled.delta, nan=0.0), np.float32)
            if assembled.hints:  # the planner decodes them: it knows the cells
                hints = [assembled.hints.get(k, b"") for k in range(self.grid.count)]
                msg.obstacle_hints = b"".join(hints)
                msg.obstacle_hint_lengths = [len(h) for h in hints]
            self.map_publisher.publish(msg)
            if self.image_publisher.get_subscription_count() > 0:
                self.image_publisher.publish(image)
            self.maps_published += 1

    def diagnostics_values(self) -> dict[str, object]:
        absent = sorted(self.assembler.absent)
        values: dict[str, object] = {
            "maps_published": self.maps_published,
            "maps_timed_out": self.assembler.timeouts,  # went out short of a UAV waited for
            "absent_uavs": absent,
        }
        # libjpeg's warnings on damaged payloads (this process's), counted instead of printed.
        values.update({f"codec.{k}": n for k, n in NATIVE_MESSAGES.items()})
        return values


def main(args: list[str] | None = None) -> int:
    return run([UgvDecoderNode], args)


if __name__ == "__main__":
    sys.exit(main())
