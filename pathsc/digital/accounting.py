"""What crosses the channel, in complex channel uses: the one cost unit of every codec.

* Analog (semantic) symbols: two reals per complex use.
* Digital bits: split into code blocks of at most 8,448 bits (the 5G NR LDPC base graph 1
  limit, TS 38.212 §5.2.2), each carrying a 24-bit CRC, encoded at the scheme's rate and
  mapped to QAM: a block of k bits takes ceil(k / r / m) uses. Block sizes are rounded up to
  ``BLOCK_GRANULE`` bits (zero fill, counted) so that a sweep builds few distinct codes.

Airtime is channel uses / bandwidth (one complex use per second per hertz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pathsc.digital.mcs import Mcs

CRC_BITS = 24  # CRC24A per code block
MAX_BLOCK_BITS = 8448  # K_cb of base graph 1, CRC included
BLOCK_GRANULE = 32


@dataclass(frozen=True)
class Segmentation:
    """How a payload of ``payload_bits`` becomes code blocks under one scheme."""

    payload_bits: int
    blocks: int
    block_bits: int  # k: information bits per block, CRC and zero fill included
    coded_bits: int  # n: coded bits per block, a multiple of the bits per symbol
    bits_per_symbol: int

    @property
    def channel_uses(self) -> int:
        return self.blocks * self.coded_bits // self.bits_per_symbol

    @classmethod
    def of_blocks(
        cls, payload_bits: int, blocks: int, block_bits: int, scheme: Mcs
    ) -> Segmentation:
        """``blocks`` blocks of ``block_bits`` (CRC included), coded at the scheme's rate."""
        m = scheme.bits_per_symbol
        n = m * math.ceil(block_bits / scheme.code_rate / m)
        return cls(payload_bits, blocks, block_bits, n, m)


def segment(payload_bits: int, scheme: Mcs) -> Segmentation:
    if payload_bits < 0:
        raise ValueError(f"payload of {payload_bits} bits")
    m = scheme.bits_per_symbol
    if payload_bits == 0:
        return Segmentation(0, 0, 0, 0, m)
    room = MAX_BLOCK_BITS - CRC_BITS
    blocks = math.ceil(payload_bits / room)
    per_block = min(room, BLOCK_GRANULE * math.ceil(payload_bits / blocks / BLOCK_GRANULE))
    return Segmentation.of_blocks(payload_bits, blocks, per_block + CRC_BITS, scheme)


def coded_channel_uses(payload_bits: int, scheme: Mcs) -> int:
    """Complex channel uses of ``payload_bits`` sent coded with ``scheme``."""
    return segment(payload_bits, scheme).channel_uses


def analog_channel_uses(reals: int) -> int:
    """Complex channel uses of ``reals`` analog amplitudes: two per use."""
    return math.ceil(reals / 2)


def payload_capacity_bits(channel_uses: int, scheme: Mcs) -> int:
    """The largest payload, in bits, that ``scheme`` sends in at most ``channel_uses``."""
    if channel_uses <= 0:
        return 0
    low, high = 0, channel_uses * scheme.bits_per_symbol  # uses(high) > channel_uses
    while high - low > 1:  # invariant: uses(low) <= channel_uses < uses(high)
        mid = (low + high) // 2
        if coded_channel_uses(mid, scheme) <= channel_uses:
            low = mid
        else:
            high = mid
    return low
