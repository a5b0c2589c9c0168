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
        try:
            bgr = cv2.imdecode(np.frombuffer(bytes(packet.payload), np.uint8), cv2.IMREAD_COLOR)
        except cv2.error:
            bgr = None
        if bgr is None or bgr.shape[:2] != (height, width):
            return DecodedTile(grey_tile(height, width), ok=False)
        return DecodedTile(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), ok=True)
