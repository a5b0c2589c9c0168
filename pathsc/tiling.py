"""The n x n grid of UAV observation tiles over a map; UAV k covers tile (k // n, k % n).

Tile edges are ``round(i * size / n)``, so a map that n does not divide gets tiles that
differ by at most one pixel, and split and stitch stay exact inverses.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np


def extent(window: tuple[slice, slice]) -> tuple[int, int]:
    """The (rows, cols) a window of rows and columns (stepless slices) spans."""
    rows, cols = window
    return rows.stop - rows.start, cols.stop - cols.start


@dataclass(frozen=True)
class TileGrid:
    height: int
    width: int
    n: int = 4

    def __post_init__(self) -> None:
        if self.n < 1 or self.height < self.n or self.width < self.n:
            raise ValueError(f"cannot cut a {self.height}x{self.width} map into {self.n}x{self.n}")

    @property
    def count(self) -> int:
        return self.n * self.n

    @cached_property
    def row_edges(self) -> np.ndarray:
        return np.round(np.linspace(0, self.height, self.n + 1)).astype(int)

    @cached_property
    def col_edges(self) -> np.ndarray:
        return np.round(np.linspace(0, self.width, self.n + 1)).astype(int)

    def position(self, uav_id: int) -> tuple[int, int]:
        if not 0 <= uav_id < self.count:
            raise ValueError(f"uav_id {uav_id} outside [0, {self.count})")
        return divmod(uav_id, self.n)

    def bounds(self, uav_id: int) -> tuple[slice, slice]:
        """Pixel rows and columns of UAV ``uav_id``'s tile."""
        row, col = self.position(uav_id)
        return (
            slice(int(self.row_edges[row]), int(self.row_edges[row + 1])),
            slice(int(self.col_edges[col]), int(self.col_edges[col + 1])),
        )

    def footprint(self, uav_id: int, margin_px: int = 0) -> tuple[slice, slice]:
        """Pixel rows and columns UAV ``uav_id``'s camera sees: its tile widened by
        ``margin_px`` on every side, clipped to the map (neighbours' footprints overlap)."""
        if margin_px < 0:
            raise ValueError(f"a footprint margin of {margin_px} px")
        rows, cols = self.bounds(uav_id)
        return (
            slice(max(0, rows.start - margin_px), min(self.height, rows.stop + margin_px)),
            slice(max(0, cols.start - margin_px), min(self.width, cols.stop + margin_px)),
        )

    def tile_shape(self, uav_id: int) -> tuple[int, int]:
        return extent(self.bounds(uav_id))

    def split(self, image: np.ndarray) -> list[np.ndarray]:
        if image.shape[:2] != (self.height, self.width):
            raise ValueError(f"image {image.shape[:2]} is not {self.height}x{self.width}")
        return [np.ascontiguousarray(image[self.bounds(k)]) for k in range(self.count)]

    def stitch(
        self, tiles: list[np.ndarray | None], fill: int = 128, channels: int | None = None
    ) -> np.ndarray:
        """The map from its tiles; a missing tile (None) is filled with ``fill``.

        ``channels`` fixes the output's channel count, which matters when no tile arrived.
        """
        if len(tiles) != self.count:
            raise ValueError(f"expected {self.count} tiles, got {len(tiles)}")
        sample = next((t for t in tiles if t is not None), None)
        extra = () if sample is None else sample.shape[2:]
        if channels is not None:
            extra = (channels,)
        dtype = np.uint8 if sample is None else sample.dtype
        out = np.full((self.height, self.width, *extra), fill, dtype=dtype)
        for k, tile in enumerate(tiles):
            if tile is None:
                continue
            if tile.shape[:2] != self.tile_shape(k):
                raise ValueError(f"tile {k} is {tile.shape[:2]}, expected {self.tile_shape(k)}")
            out[self.bounds(k)] = tile
        return out

    def cell_owners(self, grid_rows: int, grid_cols: int) -> np.ndarray:
        """For a traversability grid over this map: the UAV whose tile holds each cell's centre.

        Cached (read-only): the planner, the allocator and the planner node ask every epoch.
        """
        return _cell_owners(self, grid_rows, grid_cols)

    def crossed_by(self, path: np.ndarray, grid_rows: int, grid_cols: int) -> np.ndarray:
        """(n²,) bool: the tiles that hold a cell of ``path`` ((k, 2) grid cells)."""
        crossed = np.zeros(self.count, dtype=bool)
        crossed[self.cell_owners(grid_rows, grid_cols)[path[:, 0], path[:, 1]]] = True
        return crossed


@lru_cache(maxsize=16)
def _cell_owners(grid: TileGrid, grid_rows: int, grid_cols: int) -> np.ndarray:
    centre_r = (np.arange(grid_rows) + 0.5) * grid.height / grid_rows
    centre_c = (np.arange(grid_cols) + 0.5) * grid.width / grid_cols
    tile_r = np.searchsorted(grid.row_edges, centre_r, side="right") - 1
    tile_c = np.searchsorted(grid.col_edges, centre_c, side="right") - 1
    owners = (tile_r[:, None] * grid.n + tile_c[None, :]).astype(np.int32)
    owners.setflags(write=False)
    return owners
