"""pathsc Packet <-> pathsc_msgs/SemanticPacket, the only place that maps their fields."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from pathsc_msgs.msg import SemanticPacket

from pathsc.codecs.base import Packet
from pathsc_ros.conversions import from_msg_array, to_msg_array
from pathsc_ros.frames import optical_frame

_SCALARS = (
    "uav_id",
    "epoch",
    "codec",
    "delta",
    "tile_row",
    "tile_col",
    "tile_height",
    "tile_width",
    "token_rows",
    "token_cols",
    "symbol_dim",
    "payload_bits",
    "mcs",
    "snr_db",
    "channel_model",
    "fading_gain",
    "channel_uses",
    "airtime_s",
    "erased",
)


def packet_to_msg(packet: Packet, stamp: Time | None = None) -> SemanticPacket:
    msg = SemanticPacket()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = optical_frame(packet.uav_id)  # where it was captured
    for name in _SCALARS:
        value = getattr(packet, name)
        if name == "snr_db" and not np.isfinite(value):
            value = 0.0
        setattr(msg, name, value)
    msg.kept_indices = to_msg_array(packet.kept_indices, np.uint16)
    msg.symbols = to_msg_array(packet.symbols, np.float32)
    msg.payload = bytes(packet.payload)
    msg.obstacle_hint = bytes(packet.obstacle_hint)
    return msg


def packet_from_msg(msg: SemanticPacket) -> Packet:
    """A Packet from a message; ``Packet.validate`` is the caller's check of its contents."""
    values = {name: getattr(msg, name) for name in _SCALARS}
    return Packet(
        kept_indices=from_msg_array(msg.kept_indices, np.uint16).copy(),
        symbols=from_msg_array(msg.symbols, np.float32).copy(),
        payload=bytes(msg.payload),
        obstacle_hint=bytes(msg.obstacle_hint),
        **values,
    )
