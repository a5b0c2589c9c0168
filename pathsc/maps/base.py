"""The map type every source produces."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import cv2
import numpy as np


class LandCover(IntEnum):
    """LandCover.ai classes, also used for the synthetic maps' ground truth."""

    BACKGROUND = 0  # fields, meadows, bare ground
    BUILDING = 1
    WOODLAND = 2
    WATER = 3
    ROAD = 4


MIN_MAP_SIDE = 64  # px: a 4x4 fleet's 16-px tiles are the least a codec or a ViT patch takes


@dataclass(frozen=True)
class AerialMap:
    """An RGB aerial image, with land-cover labels where the source has them."""

    image: np.ndarray  # (H, W, 3) uint8, RGB
    name: str
    source: str
    labels: np.ndarray | None = None  # (H, W) uint8 LandCover, or None
    metres_per_pixel: float | None = None
    source_shape: tuple[int, int] | None = None  # (H, W) of the file before fitting, if read

    def fitting(self) -> str:
        """How the file was fitted to the map ("" when it was used as it is), for a log line:
        a map is never cropped or rescaled without saying so."""
        if self.source_shape is None or self.source_shape == self.shape:
            return ""
        height, width = self.source_shape
        side = min(height, width)
        steps = (
            [f"cropped {height}x{width} px to the centre {side}x{side}"] if height != width else []
        )
        if side != self.shape[0]:
            steps.append(f"scaled x{self.shape[0] / side:.3g} to {self.shape[0]}x{self.shape[1]}")
        return f"{self.source}: {' and '.join(steps)}"

    def __post_init__(self) -> None:
        if self.image.dtype != np.uint8 or self.image.ndim != 3 or self.image.shape[2] != 3:
            raise ValueError(
                f"image must be (H, W, 3) uint8, got {self.image.dtype} {self.image.shape}"
            )
        if self.labels is not None and self.labels.shape != self.image.shape[:2]:
            raise ValueError(
                f"labels {self.labels.shape} do not match image {self.image.shape[:2]}"
            )

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.image.shape[0]), int(self.image.shape[1])


def panchromatic(image: np.ndarray) -> np.ndarray:
    """An (H, W, 3) RGB image as a one-band (panchromatic) sensor would deliver it: the
    luminance (ITU-R BT.601 weights), repeated in three channels so every codec takes it."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return np.repeat(grey[..., None], 3, axis=2)


def fit_to_size(
    image: np.ndarray, size: int, labels: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None, float]:
    """Centre-crop to a square and resize to ``size``; returns the scale applied (out/in px)."""
    height, width = image.shape[:2]
    side = min(height, width)
    top, left = (height - side) // 2, (width - side) // 2
    image = image[top : top + side, left : left + side]
    scale = size / side
    if side != size:
        interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC
        image = cv2.resize(image, (size, size), interpolation=interpolation)
    if labels is not None:
        labels = labels[top : top + side, left : left + side]
        if side != size:
            labels = cv2.resize(labels, (size, size), interpolation=cv2.INTER_NEAREST)
    return np.ascontiguousarray(image), labels, scale
