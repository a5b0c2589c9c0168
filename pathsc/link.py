"""One packet across the uplink: what the channel node does, callable without ROS.

Semantic packets: the real symbols are paired into complex ones and sent through
:func:`pathsc.channels.transmit`; airtime at capacity. Digital (JPEG) packets: the bytes cross
:class:`pathsc.channels.DigitalLink`; an outage or erasure empties the payload. Each packet's
noise comes from a generator seeded by (seed, epoch, uav_id), so the result does not depend on
the order in which packets arrive: the ROS system and the direct pipeline agree exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pathsc.channels import (
    ChannelConfig,
    DigitalLink,
    capacity_airtime,
    complex_to_reals,
    reals_to_complex,
    transmit,
)
from pathsc.codecs.base import Packet


@dataclass
class Uplink:
    config: ChannelConfig = field(default_factory=ChannelConfig)
    digital: DigitalLink = field(default_factory=DigitalLink)
    seed: int = 0

    def send(self, packet: Packet) -> Packet:
        rng = np.random.default_rng([self.seed, packet.epoch, packet.uav_id])
        if packet.codec == "jpeg":
            received, outage, gain = self.digital.send(packet.payload, self.config, rng)
            erased = outage or bool(rng.random() < self.config.erasure_probability)
            return packet.with_channel(
                payload=b"" if erased else received,
                erased=erased,
                fading_gain=gain,
                snr_db=self.config.snr_db,
                channel_model=self.config.model,
                airtime_s=self.digital.airtime(packet.payload_bits, self.config),
            )
        out = transmit(reals_to_complex(packet.symbols), self.config, rng)
        return packet.with_channel(
            symbols=complex_to_reals(out.symbols, len(packet.symbols)).astype(np.float32),
            erased=out.erased,
            fading_gain=out.fading_gain,
            snr_db=self.config.snr_db,
            channel_model=self.config.model,
            airtime_s=capacity_airtime(packet.payload_bits, self.config),
        )
