"""Split and stitch are exact inverses; cells map to the UAV whose tile holds them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathsc.tiling import TileGrid


def test_default_grid_is_16_tiles_of_375_px():
    grid = TileGrid(1500, 1500)
    assert grid.count == 16
    assert all(grid.tile_shape(k) == (375, 375) for k in range(16))
    assert grid.position(6) == (1, 2)
    assert grid.bounds(6) == (slice(375, 750), slice(750, 1125))


@settings(max_examples=30, deadline=None)
@given(height=st.integers(8, 300), width=st.integers(8, 300), n=st.integers(1, 7))
def test_split_then_stitch_is_identity_for_any_size(height, width, n):
    image = np.random.default_rng(height * width).integers(0, 256, (height, width, 3), np.uint8)
    grid = TileGrid(height, width, n)
    tiles = grid.split(image)
    assert len(tiles) == n * n
    heights, widths = np.diff(grid.row_edges), np.diff(grid.col_edges)
    assert np.ptp(heights) <= 1 and np.ptp(widths) <= 1
    np.testing.assert_array_equal(grid.stitch(tiles), image)


def test_missing_tiles_are_filled_and_wrong_sizes_rejected():
    grid = TileGrid(100, 100, 2)
    tiles = grid.split(np.zeros((100, 100), np.uint8))
    tiles[3] = None
    stitched = grid.stitch(tiles, fill=7)
    assert np.all(stitched[50:, 50:] == 7) and np.all(stitched[:50] == 0)
    tiles[3] = np.zeros((49, 50), np.uint8)
    with pytest.raises(ValueError, match="tile 3"):
        grid.stitch(tiles)
    with pytest.raises(ValueError):
        grid.position(4)


def test_cell_owners_follow_the_tiles():
    owners = TileGrid(1500, 1500).cell_owners(150, 150)
    assert owners.shape == (150, 150)
    assert owners[0, 0] == 0 and owners[0, 149] == 3 and owners[149, 0] == 12
    assert owners[149, 149] == 15 and owners[40, 80] == 1 * 4 + 2
    counts = np.bincount(owners.ravel(), minlength=16)
    assert counts.sum() == 150 * 150 and counts.min() >= 37 * 37


def test_a_map_with_no_tile_at_all_is_still_rgb():
    grid = TileGrid(40, 40, 2)
    stitched = grid.stitch([None] * 4, channels=3)
    assert stitched.shape == (40, 40, 3) and np.all(stitched == 128)


def test_a_footprint_widens_the_tile_by_its_margin_within_the_map():
    grid = TileGrid(375, 410, 4)  # rows cut at 94, 188, 281; columns at 102, 205, 308
    assert grid.footprint(5) == grid.bounds(5)
    assert grid.footprint(5, 30) == (slice(64, 218), slice(72, 235))
    assert grid.footprint(0, 30) == (slice(0, 124), slice(0, 132))  # clipped at the map
    assert grid.footprint(15, 500) == (slice(0, 375), slice(0, 410))
    # Neighbours overlap by twice the margin
    right = grid.footprint(6, 30)[1]
    assert grid.footprint(5, 30)[1].stop - right.start == 60
    with pytest.raises(ValueError, match="a footprint margin of -1 px"):
        grid.footprint(5, -1)
