"""Digital image codecs, the separation baseline: OpenCV JPEG, AVIF (AV1 intra) and JPEG XL
(libjxl), the latter two through imagecodecs, whose bytes cross the coded link
(:mod:`pathsc.digital`).

Two ways to encode a tile:

* at a fixed quality and full resolution (the paper's JPEG baseline, quality 30);
* fitted to a channel-use budget (:class:`TileBudget`), as a rate-adaptive transmitter would:
  the MCS is link adaptation's for the link, it fixes how many payload bytes the budget
  carries, and among the operating points (resolution scale x quality) whose bytes fit, the
  transmitter sends the one whose reconstruction has the highest PSNR against the tile. No
  point fits: nothing is sent and the tile is lost.

The decoder never raises on bad bytes: an undecodable payload, or one whose header declares a
size larger than the tile (a forged packet that would decode to hundreds of MB), becomes a
mid-grey tile flagged as lost. A reduced-resolution payload is resized back to the tile.
Pillow reads JPEG's and AVIF's headers; a JPEG XL payload is decoded into a buffer of each
size a transmitter may send (the tile at each of :data:`SCALES`), which libjxl refuses from
the header, before it decodes a pixel, when the size differs.
"""

from __future__ import annotations

import functools
import hashlib
import io
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from pathsc.codecs.base import (
    IMAGE_CODECS,
    JPEG_QUALITY,
    NO_MCS,
    DecodedTile,
    Packet,
    grey_tile,
)
from pathsc.codecs.native_messages import capture
from pathsc.digital.accounting import payload_capacity_bits
from pathsc.digital.mcs import Mcs

SCALES = (1.0, 0.5, 0.25, 0.125)  # resolutions a budgeted transmitter may fall back to
QUALITIES = tuple(range(5, 100, 5))
AVIF_SPEED = 8  # libavif's encoder speed (0 slowest/best .. 10): a UAV's real-time setting
# libjxl's encoder effort (1 fastest .. 9; cjxl's default 7): on a 375 px development tile,
# effort 5 encodes in 34 ms, about AVIF's time at speed 8, and 1 dB above effort 3 at the
# same quality
JPEGXL_EFFORT = 5


@dataclass(frozen=True)
class TileBudget:
    """What one tile may cost: ``channel_uses`` at the MCS link adaptation chose."""

    channel_uses: int
    scheme: Mcs
    # Bytes of the same coded payload the image leaves to what follows it (the UAV's
    # obstacle hint rides after the image, in the same code blocks)
    reserved_bytes: int = 0

    @property
    def payload_bytes(self) -> int:
        return max(
            0, payload_capacity_bits(self.channel_uses, self.scheme) // 8 - self.reserved_bytes
        )


@dataclass(frozen=True)
class OperatingPoint:
    scale: float
    quality: int
    payload: bytes
    psnr_db: float


def encode_image(codec: str, image: np.ndarray, quality: int) -> bytes:
    """(H, W, 3) uint8 RGB -> the codec's bytes at ``quality`` (1-100)."""
    if codec == "jpeg":
        bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
        ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise ValueError("OpenCV could not JPEG-encode the tile")
        return data.tobytes()
    if codec == "avif":
        import imagecodecs

        return bytes(
            imagecodecs.avif_encode(
                np.ascontiguousarray(image), level=quality, speed=AVIF_SPEED, numthreads=1
            )
        )
    if codec == "jxl":
        import imagecodecs

        return bytes(
            imagecodecs.jpegxl_encode(
                np.ascontiguousarray(image), level=quality, effort=JPEGXL_EFFORT, numthreads=1
            )
        )
    raise ValueError(f"unknown image codec {codec!r}; choose from {IMAGE_CODECS}")


# Pillow's names of the formats: its opener reads a file's header (JPEG's frame header,
# AVIF's image properties through libavif) and leaves the pixels undecoded.
_HEADER_FORMATS = {"jpeg": "JPEG", "avif": "AVIF"}


def image_dimensions(codec: str, data: bytes) -> tuple[int, int] | None:
    """(height, width) the payload's header declares, read by Pillow without decoding the
    pixels; None where there is no header of ``codec``'s format, or where it declares more
    pixels than Pillow opens at all (its decompression-bomb limit)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data), formats=[_HEADER_FORMATS[codec]]) as image:
            width, height = image.size
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, ValueError):
        return None
    return int(height), int(width)


def sent_shapes(height: int, width: int) -> list[tuple[int, int]]:
    """The sizes a transmitter sends a ``height`` x ``width`` tile at, one per scale."""
    return [(max(1, round(height * s)), max(1, round(width * s))) for s in SCALES]


def _decode_jpegxl(data: bytes, tile_shape: tuple[int, int]) -> np.ndarray | None:
    """A JPEG XL payload decoded into a buffer of a size it may have been sent at, or None."""
    import imagecodecs

    for height, width in sent_shapes(*tile_shape):
        try:
            return np.asarray(
                imagecodecs.jpegxl_decode(
                    data, numthreads=1, out=np.empty((height, width, 3), np.uint8)
                )
            )
        except ValueError:  # another size (refused from the header): try the next
            continue
        except (RuntimeError, imagecodecs.JpegxlError):
            return None
    return None


def decode_image(codec: str, data: bytes, max_shape: tuple[int, int]) -> np.ndarray | None:
    """The RGB image of a payload, or None when it is undecodable or larger than
    ``max_shape``."""
    if codec == "jxl":
        return _decode_jpegxl(data, max_shape)
    shape = image_dimensions(codec, data)
    if shape is None or not (0 < shape[0] <= max_shape[0] and 0 < shape[1] <= max_shape[1]):
        return None
    try:
        if codec == "jpeg":
            with capture():  # libjpeg's "Corrupt JPEG data" lines are counted, not printed
                bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
            image = None if bgr is None else cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        else:
            import imagecodecs

            image = imagecodecs.avif_decode(data, numthreads=1)
    except (cv2.error, RuntimeError, ValueError):
        return None
    if image is None or image.ndim != 3 or image.shape[:2] != shape or image.shape[2] < 3:
        return None
    return np.ascontiguousarray(image[..., :3], dtype=np.uint8)


def _resized(image: np.ndarray, height: int, width: int) -> np.ndarray:
    if image.shape[:2] == (height, width):
        return image
    shrinking = image.shape[0] > height
    interpolation = cv2.INTER_AREA if shrinking else cv2.INTER_CUBIC
    return cv2.resize(image, (width, height), interpolation=interpolation)


def psnr_db(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


@functools.lru_cache(maxsize=64)
def _encodings_of(digest: str) -> dict[tuple[str, float, int], bytes]:
    """The payloads of one tile (by content digest) encoded so far: a sweep fits the same tile
    to several budgets and channels. Keyed by digest, so the cache holds payloads of a few
    KB each and never the tiles themselves."""
    return {}


def _encoded(codec: str, tile: np.ndarray, digest: str, scale: float, quality: int) -> bytes:
    """The tile's payload at one operating point."""
    table = _encodings_of(digest)
    key = (codec, scale, quality)
    if key not in table:
        height, width = tile.shape[:2]
        small = _resized(tile, max(1, round(height * scale)), max(1, round(width * scale)))
        table[key] = encode_image(codec, small, quality)
    return table[key]


def _point(
    codec: str, tile: np.ndarray, digest: str, scale: float, quality: int
) -> OperatingPoint | None:
    """One operating point with the PSNR of its reconstruction (None: undecodable)."""
    payload = _encoded(codec, tile, digest, scale, quality)
    decoded = decode_image(codec, payload, tile.shape[:2])
    if decoded is None:
        return None
    reconstruction = _resized(decoded, tile.shape[0], tile.shape[1])
    return OperatingPoint(scale, quality, payload, psnr_db(reconstruction, tile))


def best_fit(codec: str, tile: np.ndarray, payload_bytes: int) -> OperatingPoint | None:
    """Rate control: the highest-PSNR operating point whose payload fits ``payload_bytes``.

    At each resolution scale the payload grows with the quality setting, and so does the
    PSNR, so the best fit at a scale is the highest quality that fits: found by bisection
    over :data:`QUALITIES` (5 encodes instead of 19), as an encoder's rate control searches
    its quantiser. The scales' fits are then decoded and the highest PSNR wins.
    """
    tile = np.ascontiguousarray(tile, dtype=np.uint8)
    digest = hashlib.sha256(tile.tobytes() + repr(tile.shape).encode()).hexdigest()
    fits = []
    for scale in SCALES:
        low, high, found = 0, len(QUALITIES) - 1, None
        while low <= high:
            middle = (low + high) // 2
            size = len(_encoded(codec, tile, digest, scale, QUALITIES[middle]))
            if size <= payload_bytes:
                found, low = middle, middle + 1
            else:
                high = middle - 1
        if found is not None:
            point = _point(codec, tile, digest, scale, QUALITIES[found])
            if point is not None:
                fits.append(point)
    return max(fits, key=lambda p: (p.psnr_db, p.scale, p.quality)) if fits else None


class ImageTransceiver:
    """JPEG, AVIF or JPEG XL, at a fixed quality or fitted to a :class:`TileBudget`."""

    def __init__(
        self, name: str = "jpeg", quality: int = JPEG_QUALITY, budget: TileBudget | None = None
    ) -> None:
        if name not in IMAGE_CODECS:
            raise ValueError(f"unknown image codec {name!r}; choose from {IMAGE_CODECS}")
        if not 1 <= quality <= 100:
            raise ValueError(f"{name} quality must be in [1, 100], got {quality}")
        self.name, self.quality, self.budget = name, quality, budget

    def reserving(self, extra_bytes: int) -> ImageTransceiver:
        """This transmitter with ``extra_bytes`` of its tile budget left to what follows the
        image in the payload; without a budget, itself."""
        if self.budget is None:
            return self
        budget = replace(self.budget, reserved_bytes=self.budget.reserved_bytes + extra_bytes)
        return ImageTransceiver(self.name, self.quality, budget)

    def choose(self, tile: np.ndarray) -> OperatingPoint | None:
        """What the transmitter sends for ``tile``: its budget's best fit, or full resolution
        at the fixed quality."""
        if self.budget is None:
            payload = encode_image(self.name, tile, self.quality)
            return OperatingPoint(1.0, self.quality, payload, float("nan"))
        return best_fit(self.name, tile, self.budget.payload_bytes)

    def encode(self, tile: np.ndarray, delta: float = 1.0, key: tuple = ()) -> Packet:
        """``delta`` and ``key`` are unused: an image codec sends the whole tile and draws
        nothing at random."""
        point = self.choose(tile)
        payload = b"" if point is None else point.payload
        return Packet(
            codec=self.name,
            delta=1.0,
            tile_height=int(tile.shape[0]),
            tile_width=int(tile.shape[1]),
            payload=payload,
            payload_bits=8 * len(payload),
            mcs=NO_MCS if self.budget is None else self.budget.scheme.index,
        )

    def check(self, packet: Packet) -> None:
        packet.validate()

    def decode_batch(self, packets: Sequence[Packet]) -> list[DecodedTile]:
        """Image codecs decode tile by tile: there is no batch to share."""
        return [self.decode(packet) for packet in packets]

    def decode(self, packet: Packet) -> DecodedTile:
        height, width = packet.tile_height, packet.tile_width
        if packet.erased or not packet.payload:
            return DecodedTile(grey_tile(height, width), ok=False)
        image = decode_image(packet.codec, bytes(packet.payload), (height, width))
        if image is None:
            return DecodedTile(grey_tile(height, width), ok=False)
        return DecodedTile(_resized(image, height, width), ok=True)
