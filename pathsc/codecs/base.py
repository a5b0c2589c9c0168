"""What every transceiver produces and consumes: the ROS-free twin of pathsc_msgs/SemanticPacket."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from pathsc.channels import MODELS
from pathsc.digital.mcs import MCS_TABLE
from pathsc.seeds import Identity

MCS_COUNT = len(MCS_TABLE)

SEMANTIC_CODECS = ("path_sc", "deit_sc", "mae_sc")
# Image codecs: their bytes cross the coded digital link
IMAGE_CODECS = ("jpeg", "avif", "jxl")
# Everything sent on the coded digital link: the image codecs, and the UAVs' obstacle hints
# alone (no image: pathsc.codecs.hints_only)
DIGITAL_CODECS = (*IMAGE_CODECS, "hints")
CODECS = (*SEMANTIC_CODECS, *DIGITAL_CODECS)
NO_MCS = 255  # Packet.mcs of a packet that sent nothing digitally (or before the link)
CHECKPOINT_DIR = Path(__file__).with_name("checkpoints")  # the shipped checkpoints
JPEG_HEADER_ALLOWANCE = 4096  # bytes a JPEG may carry beyond the raw pixels (headers, tables)
JPEG_QUALITY = 30  # ≈ 1.2 Mbit per map, the paper's JPEG data volume


@dataclass(frozen=True)
class Packet:
    """One UAV's encoded tile. ``symbols`` holds len(kept_indices)·symbol_dim reals (complex
    symbols, real and imaginary interleaved); ``payload`` the bytes of a digital codec."""

    codec: str
    delta: float
    tile_height: int
    tile_width: int
    token_rows: int = 0
    token_cols: int = 0
    kept_indices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint16))
    symbol_dim: int = 0
    symbols: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    payload: bytes = b""
    payload_bits: int = 0  # the data volume (Table I); never the airtime of analog symbols
    # The UAV's obstacle hint of the cells it owns (pathsc.traversability.hints), sent in
    # the coded side information; empty without hints. Checked where it is decoded (its
    # cells are the map's, which the packet does not know).
    obstacle_hint: bytes = b""
    # The MCS of the packet's digital part (a digital codec's bytes, a semantic codec's
    # side information): set by a transmitter that adapts to the link, else by the link.
    mcs: int = NO_MCS
    uav_id: int = 0
    epoch: int = 0
    tile_row: int = 0
    tile_col: int = 0
    # Filled by the channel.
    snr_db: float = float("nan")
    channel_model: str = ""
    fading_gain: float = 1.0
    channel_uses: int = 0  # complex channel uses on the air, side information included
    airtime_s: float = 0.0  # channel_uses / bandwidth
    erased: bool = False

    def with_channel(self, **fields: Any) -> Packet:
        return replace(self, **fields)

    def with_obstacle_hint(self, hint: bytes) -> Packet:
        """The packet carrying the UAV's obstacle hint, its bits counted in the data volume."""
        return replace(
            self,
            obstacle_hint=bytes(hint),
            payload_bits=self.payload_bits + 8 * (len(hint) - len(self.obstacle_hint)),
        )

    def validate_link(self) -> None:
        """Raise ``ValueError`` when the channel's fields of a received packet are not a
        channel's: a NaN SNR, an infinite airtime or an unknown channel model."""
        if not -30.0 <= self.snr_db <= 60.0:  # also false for NaN
            raise ValueError(f"SNR {self.snr_db} dB outside [-30, 60]")
        if not (math.isfinite(self.airtime_s) and self.airtime_s >= 0):
            raise ValueError(f"airtime {self.airtime_s} s is not a finite duration")
        if not (math.isfinite(self.fading_gain) and self.fading_gain >= 0):
            raise ValueError(f"fading gain {self.fading_gain} is not finite and >= 0")
        if self.channel_model not in MODELS:
            raise ValueError(f"unknown channel model {self.channel_model!r}")

    def validate(self) -> None:
        """Raise ``ValueError`` when the packet's fields contradict each other."""
        if self.codec not in CODECS:
            raise ValueError(f"unknown codec {self.codec!r}")
        if not 0.0 <= self.delta <= 1.0 or not np.isfinite(self.delta):
            raise ValueError(f"delta {self.delta} outside [0, 1]")
        if self.tile_height <= 0 or self.tile_width <= 0:
            raise ValueError(f"bad tile size {self.tile_height}x{self.tile_width}")
        if self.mcs != NO_MCS and self.mcs >= MCS_COUNT:
            raise ValueError(f"MCS index {self.mcs} outside the table")
        if self.codec in DIGITAL_CODECS:
            raw = self.tile_height * self.tile_width * 3
            if len(self.payload) > raw + JPEG_HEADER_ALLOWANCE:
                # Only a forged packet is larger than the raw tile it claims to compress.
                raise ValueError(
                    f"{self.codec} payload of {len(self.payload)} bytes for a {raw}-byte tile"
                )
            return
        tokens = self.token_rows * self.token_cols
        k = len(self.kept_indices)
        if tokens == 0 or self.symbol_dim == 0:
            raise ValueError("semantic packet without a token grid or symbol dimension")
        if k == 0 or k > tokens or (k and int(np.max(self.kept_indices)) >= tokens):
            raise ValueError(f"{k} kept indices do not fit a {tokens}-token grid")
        if len(np.unique(self.kept_indices)) != k:
            raise ValueError("duplicate kept indices")
        if len(self.symbols) != k * self.symbol_dim:
            raise ValueError(f"{len(self.symbols)} symbols for {k} tokens x {self.symbol_dim}")
        if not np.all(np.isfinite(self.symbols)):
            raise ValueError("non-finite symbols (NaN or Inf)")


@dataclass(frozen=True)
class DecodedTile:
    image: np.ndarray  # (H, W, 3) uint8 RGB
    ok: bool  # False: undecodable (erased, outage, corrupt bytes); image is mid-grey


class Transceiver(Protocol):
    name: str

    def encode(self, tile: np.ndarray, delta: float, key: tuple[Identity, ...] = ()) -> Packet:
        """``key`` names the capture (at least epoch and UAV); any random draw of the
        encoding is seeded by it (:mod:`pathsc.seeds`)."""
        ...

    def check(self, packet: Packet) -> None:
        """Raise ``ValueError`` for a packet this transceiver cannot decode."""
        ...

    def decode(self, packet: Packet) -> DecodedTile: ...

    def decode_batch(self, packets: Sequence[Packet]) -> list[DecodedTile]:
        """The tiles of ``packets``, in order; equal to decoding each one alone."""
        ...


def grey_tile(height: int, width: int) -> np.ndarray:
    return np.full((height, width, 3), 128, dtype=np.uint8)


def index_side_bits(kept: int, tokens: int) -> int:
    """Bits of the kept-index side information: a bitmap or an index list, the smaller.

    Delivered error-free (a protected header), as the decoder must know where tokens go.
    """
    if kept >= tokens:
        return 0  # every token is sent: nothing to signal
    per_index = max(1, int(np.ceil(np.log2(tokens))))
    return min(tokens, kept * per_index)


def side_information(kept_indices: np.ndarray, tokens: int) -> bytes:
    """The kept-index side information as sent: a bitmap of the token grid, or the indices at
    ceil(log2 N) bits each, whichever :func:`index_side_bits` counts; zero-padded to bytes."""
    kept = len(kept_indices)
    bits = index_side_bits(kept, tokens)
    if bits == 0:
        return b""
    if bits == tokens:
        flags = np.zeros(tokens, np.uint8)
        flags[np.asarray(kept_indices, np.int64)] = 1
        return np.packbits(flags).tobytes()
    per_index = bits // kept
    shifts = np.arange(per_index - 1, -1, -1)
    fields = (np.asarray(kept_indices, np.int64)[:, None] >> shifts) & 1
    return np.packbits(fields.astype(np.uint8).ravel()).tobytes()
