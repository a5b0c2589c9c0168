"""The planning grid's cells on an image: r x r pixel blocks, partial ones at the edges."""

from __future__ import annotations

import cv2
import numpy as np


def grid_shape(image_shape: tuple[int, ...], cell_px: int) -> tuple[int, int]:
    """Cells per side: partial cells at the right and bottom edges count as cells."""
    if cell_px < 1:
        raise ValueError(f"cell size must be at least 1 px, got {cell_px}")
    return -(-int(image_shape[0]) // cell_px), -(-int(image_shape[1]) // cell_px)


def pad_to_cells(array: np.ndarray, cell: int) -> np.ndarray:
    """``array`` with its last rows and columns repeated up to whole cells."""
    rows = (-array.shape[0]) % cell
    cols = (-array.shape[1]) % cell
    if rows or cols:
        return cv2.copyMakeBorder(array, 0, rows, 0, cols, cv2.BORDER_REPLICATE)
    return array


def cell_means(array: np.ndarray, cell: int) -> np.ndarray:
    """Mean over non-overlapping cell x cell blocks (array already padded)."""
    rows, cols = array.shape[0] // cell, array.shape[1] // cell
    return cv2.resize(array, (cols, rows), interpolation=cv2.INTER_AREA)
