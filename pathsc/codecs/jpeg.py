"""JPEG over the digital link: OpenCV JPEG bytes, whatever the channel does to them.

The decoder never raises on corrupt bytes: an undecodable tile (or one whose header now
claims another size) becomes mid-grey and is flagged.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from pathsc.codecs.base import JPEG_QUALITY, DecodedTile, Packet, grey_tile


class JpegTransceiver:
    name = "jpeg"

    def __init__(self, quality: int = JPEG_QUALITY) -> None:
        if not 1 <= quality <= 100:
            raise ValueError(f"JPEG quality must be in [1, 100], got {quality}")
        self.quality = quality

    def encode(self, tile: np.ndarray, delta: float = 1.0) -> Packet:
        ok, data = cv2.imencode(
            ".jpg", cv2.cvtColor(tile, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, self.quality]
        )
        if not ok:
            raise ValueError("OpenCV could not JPEG-encode the tile")
        payload = data.tobytes()
        return Packet(
            codec="jpeg",
            delta=1.0,
            tile_height=int(tile.shape[0]),
            tile_width=int(tile.shape[1]),
            payload=payload,
            payload_bits=8 * len(payload),
        )

    def check(self, packet: Packet) -> None:
        packet.validate()

    def decode_batch(self, packets: Sequence[Packet]) -> list[DecodedTile]:
        """JPEG decodes tile by tile: libjpeg has no batch to share."""
        return [self.decode(packet) for packet in packets]

    def decode(self, packet: Packet) -> DecodedTile:
        height, width = packet.tile_height, packet.tile_width
        if packet.erased or not packet.payload:
            return DecodedTile(grey_tile(height, width), ok=False)
        if jpeg_dimensions(bytes(packet.payload)) != (height, width):
            # A header that declares another size (bit errors, or a forged packet that would
            # decode to hundreds of MB) is not decoded at all.
            return DecodedTile(grey_tile(height, width), ok=False)
        try:
            bgr = cv2.imdecode(np.frombuffer(bytes(packet.payload), np.uint8), cv2.IMREAD_COLOR)
        except cv2.error:
            bgr = None
        if bgr is None or bgr.shape[:2] != (height, width):
            return DecodedTile(grey_tile(height, width), ok=False)
        return DecodedTile(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), ok=True)


# Start-of-frame markers: baseline, extended, progressive and lossless JPEG (not DHT 0xC4,
# JPG 0xC8 or DAC 0xCC, which share the range).
_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def jpeg_dimensions(data: bytes) -> tuple[int, int] | None:
    """(height, width) from a JPEG's frame header, without decoding; None if there is none.

    Walks the marker segments from SOI to the first start-of-frame (ITU T.81, B.2): each
    segment is 0xFF, a marker byte and a big-endian length that includes itself.
    """
    if len(data) < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return None
    position = 2
    while position + 4 <= len(data):
        if data[position] != 0xFF:
            return None
        marker = data[position + 1]
        if marker == 0xFF:  # fill byte
            position += 1
            continue
        length = int.from_bytes(data[position + 2 : position + 4], "big")
        if marker in _SOF_MARKERS:
            if length < 7 or position + 9 > len(data):
                return None
            height = int.from_bytes(data[position + 5 : position + 7], "big")
            width = int.from_bytes(data[position + 7 : position + 9], "big")
            return height, width
        if marker == 0xDA or length < 2:  # start of scan before any frame header
            return None
        position += 2 + length
    return None
