"""The coded digital link: 5G NR LDPC and QAM (Sionna), modulation-and-coding schemes and
link adaptation, and the channel-use accounting every packet pays."""

from pathsc.digital.accounting import (
    analog_channel_uses,
    coded_channel_uses,
    payload_capacity_bits,
)
from pathsc.digital.mcs import MCS_TABLE, LinkAdaptation, Mcs

__all__ = [
    "MCS_TABLE",
    "LinkAdaptation",
    "Mcs",
    "analog_channel_uses",
    "coded_channel_uses",
    "payload_capacity_bits",
]
