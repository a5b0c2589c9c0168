"""The UAV's change watch: a changed scene is refreshed once, sensor noise is not a change."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.maps import generate_map
from pathsc.maps.changes import SceneChanges
from pathsc.scene_change import ChangeWatch, RefreshPolicy
from pathsc.tiling import TileGrid

GRID = TileGrid(1500, 1500)


@pytest.fixture(scope="module")
def scenes():
    """Epoch 0 and epoch 1 of a map where one vehicle appears, and the tile it is on."""
    base = generate_map(1500, seed=31).image
    before, after = SceneChanges(kinds=("vehicle",), seed=4).scenes(base, 2)
    moved = [
        k
        for k, (a, b) in enumerate(zip(GRID.split(before), GRID.split(after), strict=True))
        if not np.array_equal(a, b)
    ]
    assert len(moved) in (1, 2)  # a vehicle may straddle two tiles
    return before, after, moved


def _deltas(watch_per_tile, scene, commanded=0.2):
    return [
        w.delta_for(t, commanded) for w, t in zip(watch_per_tile, GRID.split(scene), strict=True)
    ]


def test_a_changed_tile_is_sent_at_the_refresh_delta_once(scenes):
    before, after, moved = scenes
    watches = [ChangeWatch() for _ in range(GRID.count)]
    assert _deltas(watches, before) == [0.2] * 16  # the first capture has nothing to compare
    refreshed = _deltas(watches, after)
    assert [k for k, d in enumerate(refreshed) if d == 1.0] == moved
    assert all(d == 0.2 for k, d in enumerate(refreshed) if k not in moved)
    assert _deltas(watches, after) == [0.2] * 16  # same scene again: the command
    assert [w.refreshes for w in watches] == [int(k in moved) for k in range(16)]


def test_sensor_noise_is_not_a_change_but_the_same_noise_on_a_vehicle_is(scenes):
    before, after, moved = scenes
    rng = np.random.default_rng(0)

    def noisy(image):  # σ = 5 grey levels of sensor noise per pixel and channel
        return np.clip(image + rng.normal(0, 5, image.shape), 0, 255).astype(np.uint8)

    watches = [ChangeWatch() for _ in range(GRID.count)]
    _deltas(watches, noisy(before))
    assert _deltas(watches, noisy(before)) == [0.2] * 16
    assert [k for k, d in enumerate(_deltas(watches, noisy(after))) if d == 1.0] == moved


def test_the_refresh_never_lowers_the_command_and_can_be_turned_off(scenes):
    before, after, moved = scenes
    tile = moved[0]
    low = ChangeWatch(RefreshPolicy(refresh_delta=0.6))
    low.delta_for(GRID.split(before)[tile], 0.9)
    assert low.delta_for(GRID.split(after)[tile], 0.9) == 0.9
    off = ChangeWatch(RefreshPolicy(refresh_delta=0.0))
    off.delta_for(GRID.split(before)[tile], 0.3)
    assert off.delta_for(GRID.split(after)[tile], 0.3) == 0.3 and off.refreshes == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"refresh_delta": 1.5}, "refresh_delta 1.5 outside"),
        ({"threshold": 0.0}, "threshold must be positive"),
        ({"block_px": 0}, "block_px at least 1"),
    ],
)
def test_refresh_policies_reject_bad_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RefreshPolicy(**kwargs)
