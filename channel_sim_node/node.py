"""The uplink: every UAV's packets through AWGN or Rayleigh fading to ``/ugv/rx_packet``.

Parameters ``snr_db`` and ``erasure_probability`` can be changed at run time; the channel of
each packet is seeded by (seed, epoch, uav_id) (see :mod:`pathsc.link`).

The channel is a medium, not a participant: it keeps no running epoch (the decoder's window
judges epochs), but it drops epochs no node could ever admit (``pathsc.epochs.EPOCH_LIMIT``).
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Mapping
from typing import Any

from pathsc_msgs.msg import SemanticPacket

from pathsc.epochs import EPOCH_LIMIT, Admission
from pathsc.link import Uplink
from pathsc_ros.names import UGV_RX_PACKET, uav_topic
from pathsc_ros.node_support import PathScNode, run
from pathsc_ros.packets import packet_from_msg, packet_to_msg
from pathsc_ros.qos import FLEET_STREAM, STREAM


class ChannelSimNode(PathScNode):
    def __init__(self, overrides: Mapping[str, Any] | None = None, **kwargs: Any) -> None:
        super().__init__("channel_sim", **kwargs)
        self.config = self.declare_settings("channel", overrides)
        self.on_change("snr_db", self._set_snr)
        self.on_change("erasure_probability", self._set_erasure)
        self.uplink = self._uplink()
        if self.uplink.digital == "ldpc":
            self.uplink.coded.prepare()  # before subscribing: no packet waits for Sionna
        self.forwarded = 0
        self.publisher = self.create_publisher(SemanticPacket, UGV_RX_PACKET, FLEET_STREAM)
        for uav_id in range(self.config.uavs):
            self.create_subscription(
                SemanticPacket,
                uav_topic(uav_id, "packet"),
                functools.partial(self.on_packet, uav_id),
                STREAM,
            )

    def _uplink(self) -> Uplink:
        return self.config.uplink()

    def _set_snr(self, value: float) -> None:
        self._change(snr_db=float(value))

    def _set_erasure(self, value: float) -> None:
        self._change(erasure_probability=float(value))

    def _change(self, **values: float) -> None:
        self.config = self.config.replace(**values)
        self.uplink = self._uplink()
        self.get_logger().warning(  # a changed link changes every result: never silently
            f"link changed at run time: {self.config.channel_model} at {self.config.snr_db} dB, "
            f"erasure probability {self.config.erasure_probability}"
        )

    def on_packet(self, topic_uav: int, msg: SemanticPacket) -> None:
        self.heard()
        if msg.uav_id != topic_uav:
            self.drops.drop("uav_id_mismatch", f"uav_id {msg.uav_id} on /uav_{topic_uav}")
            return
        if msg.epoch >= EPOCH_LIMIT:
            self.drops.drop(Admission.OUT_OF_RANGE.value, f"epoch {msg.epoch}")
            return
        try:
            packet = packet_from_msg(msg)
            packet.validate()
        except (ValueError, TypeError) as error:
            self.drops.drop("malformed_packet", str(error))
            return
        received = self.uplink.send(packet)
        out = packet_to_msg(received)
        out.header = msg.header
        self.publisher.publish(out)
        self.forwarded += 1

    def diagnostics_values(self) -> dict[str, object]:
        return {
            "forwarded": self.forwarded,
            "snr_db": self.config.snr_db,
            "model": self.config.channel_model,
        }


def main(args: list[str] | None = None) -> int:
    return run([ChannelSimNode], args)


if __name__ == "__main__":
    sys.exit(main())
