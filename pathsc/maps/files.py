"""User maps: any PNG/JPEG/TIFF/GeoTIFF file, and LandCover.ai checkouts cut into maps."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from pathsc.maps.base import MIN_MAP_SIDE, AerialMap, fit_to_size


def _read_rgb(path: Path) -> np.ndarray:
    if not path.is_file():  # before OpenCV, which would log its own warning line
        raise ValueError(f"no such image file: {path}")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"cannot read an image from {path}")
    if image.dtype != np.uint8:  # 16-bit or float GeoTIFFs: stretch to 8 bits
        image = image.astype(np.float64)
        low, high = np.percentile(image, (0.5, 99.5))
        image = np.clip((image - low) / max(high - low, 1e-9) * 255, 0, 255).astype(np.uint8)
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2RGB)


def load_image_map(
    path: str | Path, size: int | None = 1500, metres_per_pixel: float | None = None
) -> AerialMap:
    """Any image file as a map: centre-cropped square, scaled to ``size`` (None keeps it);
    :meth:`AerialMap.fitting` says what was done. Raises ``ValueError`` for a file that is
    not an image or is smaller than ``MIN_MAP_SIDE`` on a side."""
    path = Path(path)
    rgb = _read_rgb(path)
    if min(rgb.shape[:2]) < MIN_MAP_SIDE:
        raise ValueError(
            f"{path} is {rgb.shape[0]}x{rgb.shape[1]} px: a map needs {MIN_MAP_SIDE} px a side"
        )
    image, _, scale = fit_to_size(rgb, size or min(rgb.shape[:2]))
    return AerialMap(
        image=image,
        name=path.stem,
        source=str(path),
        metres_per_pixel=None if metres_per_pixel is None else metres_per_pixel / scale,
        source_shape=(int(rgb.shape[0]), int(rgb.shape[1])),
    )


def landcover_ai_maps(root: str | Path, size: int = 1500) -> Iterator[AerialMap]:
    """Cut a LandCover.ai checkout (``images/*.tif`` + ``masks/*.tif``) into size x size maps.

    As in the paper, each orthophoto is split into non-overlapping windows; the remainder at
    the right and bottom edges is dropped. Masks carry the same five classes as LandCover.
    """
    root = Path(root)
    images = sorted((root / "images").glob("*.tif"))
    if not images:
        raise ValueError(f"no images/*.tif under {root}: not a LandCover.ai checkout")
    for image_path in images:
        mask_path = root / "masks" / image_path.name
        if not mask_path.exists():
            raise ValueError(f"mask {mask_path} missing for {image_path.name}")
        rgb = _read_rgb(image_path)
        mask = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
        if mask is None or mask.shape[:2] != rgb.shape[:2]:
            raise ValueError(f"mask {mask_path} unreadable or of another size than its image")
        if mask.ndim == 3:
            mask = mask[:, :, 0]
        for top in range(0, rgb.shape[0] - size + 1, size):
            for left in range(0, rgb.shape[1] - size + 1, size):
                window = (slice(top, top + size), slice(left, left + size))
                yield AerialMap(
                    image=np.ascontiguousarray(rgb[window]),
                    labels=np.ascontiguousarray(mask[window]).astype(np.uint8),
                    name=f"{image_path.stem}-r{top // size}-c{left // size}",
                    source=str(image_path),
                    metres_per_pixel=0.25 if "M-33" in image_path.stem else None,
                )
