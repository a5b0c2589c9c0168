"""numpy <-> ROS message field conversions, in one place.

Assigning an ndarray to a message array field goes element by element (~26 ms per MB);
``array.array.frombytes`` copies the buffer (~0.1 ms per MB). Received array fields expose
the buffer protocol, so ``np.frombuffer`` reads them without a copy.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import Image

_TYPECODES = {
    np.dtype(np.float32): "f",
    np.dtype(np.float64): "d",
    np.dtype(np.uint8): "B",
    np.dtype(np.int8): "b",
    np.dtype(np.uint16): "H",
    np.dtype(np.uint32): "I",
    np.dtype(np.int32): "i",
}


def to_msg_array(values: np.ndarray | list | tuple, dtype: np.dtype | type) -> array.array:
    """A contiguous ``array.array`` of ``dtype`` for a message sequence field."""
    dtype = np.dtype(dtype)
    typecode = _TYPECODES[dtype]
    out = array.array(typecode)
    out.frombytes(np.ascontiguousarray(values, dtype=dtype).tobytes())
    return out


def from_msg_array(
    field: Sequence[float] | bytes | array.array, dtype: np.dtype | type
) -> np.ndarray:
    """A read-only numpy view of a received message sequence field."""
    dtype = np.dtype(dtype)
    if isinstance(field, (bytes, bytearray, memoryview, array.array)):
        return np.frombuffer(field, dtype=dtype)
    return np.asarray(field, dtype=dtype)


def image_to_msg(image: np.ndarray, frame_id: str = "", stamp: Time | None = None) -> Image:
    """An ``rgb8`` (HxWx3) or ``mono8`` (HxW) uint8 array as a sensor_msgs/Image."""
    from sensor_msgs.msg import Image

    if (
        image.dtype != np.uint8
        or image.ndim not in (2, 3)
        or (image.ndim == 3 and image.shape[2] != 3)
    ):
        raise ValueError(f"expected uint8 HxW or HxWx3, got {image.dtype} {image.shape}")
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(image.shape[0]), int(image.shape[1])
    msg.encoding = "rgb8" if image.ndim == 3 else "mono8"
    channels = 3 if image.ndim == 3 else 1
    msg.step = msg.width * channels
    msg.is_bigendian = 0
    msg.data = np.ascontiguousarray(image).tobytes()
    return msg


def image_from_msg(msg: Image) -> np.ndarray:
    """The pixels of an ``rgb8``/``bgr8``/``mono8`` sensor_msgs/Image as an RGB or grey array.

    Raises ``ValueError`` on another encoding or a data size that does not match the header.
    """
    channels = {"rgb8": 3, "bgr8": 3, "mono8": 1}.get(msg.encoding)
    if channels is None:
        raise ValueError(f"unsupported image encoding {msg.encoding!r}")
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = width * channels
    if height == 0 or width == 0 or step < row_bytes or len(msg.data) != step * height:
        raise ValueError(
            f"image size mismatch: {height}x{width} {msg.encoding} step {step}, "
            f"{len(msg.data)} data bytes"
        )
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(height, step)[:, :row_bytes]
    pixels = rows.reshape(height, width, channels)
    if msg.encoding == "bgr8":
        pixels = pixels[:, :, ::-1]
    return pixels[:, :, 0] if channels == 1 else pixels


# OccupancyGrid values as nav2's static layer and RViz's map display read them.
LETHAL = 100  # nav2's lethal_cost_threshold default: non-traversable
UNKNOWN = -1  # tiles that did not arrive
MAX_FREE = 99  # the highest cost of a traversable cell


def occupancy_values(tau: np.ndarray, known: np.ndarray, tau_min: float) -> np.ndarray:
    """τ on the planning grid (row 0 = the image's top, i.e. north) as OccupancyGrid data in
    REP 103 order: row 0 is the southern edge, x east along a row, y north across rows.

    Mapping: τ < ``tau_min`` (the planner's non-traversable) -> 100 (lethal); τ in
    [tau_min, 1] -> round(99 · (1 − τ) / (1 − tau_min)), so τ = 1 is 0 and τ = tau_min is 99;
    cells of tiles that did not arrive (``known`` False) -> −1.
    """
    tau = np.asarray(tau, dtype=float)
    span = max(1.0 - tau_min, 1e-9)
    cost = np.round(MAX_FREE * np.clip((1.0 - tau) / span, 0.0, 1.0))
    values = np.where(tau < tau_min, LETHAL, cost).astype(np.int8)
    values[~np.asarray(known, dtype=bool)] = UNKNOWN
    return values[::-1]  # north-up image rows -> y-up grid rows


def cell_centre(row: int, col: int, rows: int, resolution: float) -> tuple[float, float]:
    """(x, y) in the map frame of planning cell (row, col), row 0 being the image's top: the
    grid's origin is the map's south-west corner (REP 103: x east, y north)."""
    return (col + 0.5) * resolution, (rows - row - 0.5) * resolution


def cell_of(x: float, y: float, rows: int, resolution: float) -> tuple[int, int]:
    """The planning cell (row, col) that map-frame point (x, y) falls in: the inverse of
    :func:`cell_centre`."""
    return rows - 1 - int(y // resolution), int(x // resolution)
