"""The uplink: every UAV's packets through AWGN or Rayleigh fading to ``/ugv/rx_packet``.

Parameters ``snr_db`` and ``erasure_probability`` can be changed at run time; the channel of
each packet is seeded by (seed, epoch, uav_id) (see :mod:`pathsc.link`).
"""

from __future__ import annotations

import sys

from pathsc_msgs.msg import SemanticPacket

from pathsc.channels import MODELS, MODULATIONS, ChannelConfig, DigitalLink
from pathsc.link import Uplink
from pathsc_ros.node_support import PathScNode, in_range, one_of, run, uav_topic
from pathsc_ros.packets import packet_from_msg, packet_to_msg
from pathsc_ros.qos import STREAM


class ChannelSimNode(PathScNode):
    def __init__(self, overrides: dict | None = None, **kwargs: object) -> None:
        super().__init__("channel_sim", **kwargs)
        get = (overrides or {}).get
        self.num_uavs = int(
            self.declare("num_uavs", get("num_uavs", 16), "UAVs to listen to", in_range(1, 256))
        )
        self.model = self.declare(
            "channel_model", get("channel_model", "awgn"), "channel model", one_of(MODELS)
        )
        self.snr_db = float(
            self.declare(
                "snr_db",
                get("snr_db", 12.0),
                "SNR per complex symbol, dB",
                in_range(-30.0, 60.0),
                read_only=False,
                on_change=self._set_snr,
            )
        )
        self.erasure = float(
            self.declare(
                "erasure_probability",
                get("erasure_probability", 0.0),
                "packet erasure probability",
                in_range(0.0, 1.0),
                read_only=False,
                on_change=self._set_erasure,
            )
        )
        self.bandwidth = float(
            self.declare(
                "bandwidth_hz", get("bandwidth_hz", 10e6), "uplink bandwidth", in_range(1e3, 1e10)
            )
        )
        self.seed = int(self.declare("seed", get("seed", 0), "channel noise seed"))
        scheme = self.declare(
            "digital_scheme",
            get("digital_scheme", "qpsk"),
            "digital (JPEG) link",
            one_of((*MODULATIONS, "ideal_code")),
        )
        self.digital = DigitalLink(scheme)
        self.uplink = self._uplink()
        self.forwarded = 0
        self.publisher = self.create_publisher(SemanticPacket, "/ugv/rx_packet", STREAM)
        for uav_id in range(self.num_uavs):
            self.create_subscription(
                SemanticPacket,
                uav_topic(uav_id, "packet"),
                lambda msg, k=uav_id: self.on_packet(k, msg),
                STREAM,
            )

    def _uplink(self) -> Uplink:
        config = ChannelConfig(self.model, self.snr_db, self.bandwidth, self.erasure)
        return Uplink(config, self.digital, self.seed)

    def _set_snr(self, value: object) -> None:
        self.snr_db = float(value)
        self.uplink = self._uplink()
        self.get_logger().info(f"SNR set to {self.snr_db} dB")

    def _set_erasure(self, value: object) -> None:
        self.erasure = float(value)
        self.uplink = self._uplink()

    def on_packet(self, topic_uav: int, msg: SemanticPacket) -> None:
        if msg.uav_id != topic_uav:
            self.drops.drop("uav_id_mismatch", f"uav_id {msg.uav_id} on /uav_{topic_uav}")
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
        return {"forwarded": self.forwarded, "snr_db": self.snr_db, "model": self.model}


def main(args: list[str] | None = None) -> int:
    return run([ChannelSimNode], args)


if __name__ == "__main__":
    sys.exit(main())
