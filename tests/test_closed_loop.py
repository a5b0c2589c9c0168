"""The UGV's closed loop as it runs: the frontier tells change from noise, the epoch's tiles
decode as one batch equal to per-tile decoding, and scenes change reproducibly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pathsc.allocation import AllocationParams, EpochInputs, LinkState, MCLBCAllocator
from pathsc.allocation.frontier import NoiseLevels
from pathsc.assembly import EpochAssembler
from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.codecs.base import CHECKPOINT_DIR
from pathsc.config import SystemConfig
from pathsc.link import Uplink
from pathsc.maps import generate_map
from pathsc.maps.changes import CHANGE_KINDS, SceneChanges
from pathsc.pipeline import DirectPipeline, send_map
from pathsc.planning import CostModel, choose_endpoints
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability

pytestmark = pytest.mark.skipif(
    not (CHECKPOINT_DIR / "path_sc.pt").exists(), reason="no shipped Path-SC checkpoint"
)
GRID = TileGrid(1500, 1500)
# The noise rule's tests read the hand-made estimator, whose τ̂ moves continuously under
# channel noise. The learned estimator's τ̂ flips between obstacle (0.02) and open (0.6-1.0),
# so its noise level (frontier_noise.json) is about the size of a flip, and the cell test
# tells few changes from noise (the research log, 2026-12-24).
ESTIMATOR = "handmade"
LINK = LinkState("path_sc", 12.0, "awgn")


@pytest.fixture(scope="module")
def noisy_pair():
    """One held-out map (seed 61, never calibrated on) sent twice at the same δ through
    independent channel draws: a static scene, only noise between the two."""
    image = generate_map(1500, seed=61).image
    codec = load_transceiver("path_sc")
    uplink = Uplink(ChannelConfig("awgn", 12.0), seed=3)
    delta = np.full(16, 0.5)
    first, second = (send_map(codec, GRID, image, delta, uplink, epoch) for epoch in (0, 1))
    taus = [
        estimate_traversability(s.assembled.image, estimator=ESTIMATOR) for s in (first, second)
    ]
    start, goal = choose_endpoints(CostModel().traversable(taus[0]), seed=0)
    return taus, start, goal, delta


def _frontier(rule: str, before: EpochInputs, after: EpochInputs) -> np.ndarray:
    allocator = MCLBCAllocator(
        GRID,
        params=AllocationParams(frontier_rule=rule),
        noise_levels=NoiseLevels.shipped(ESTIMATOR),
    )
    allocator.remember(before)
    return allocator.frontier(after)


def test_the_frontier_of_a_static_noisy_pair_is_small_and_the_paper_rule_is_not(noisy_pair):
    (tau_a, tau_b), start, goal, delta = noisy_pair
    before = EpochInputs(tau_a, start, goal, delta, LINK)
    after = EpochInputs(tau_b, start, goal, delta, LINK)
    assert _frontier("noise", before, after).mean() < 0.01
    assert _frontier("paper", before, after).mean() > 0.3  # the control: noise marks it all


def test_a_changed_tile_enters_the_frontier_on_top_of_noise(noisy_pair):
    (tau_a, tau_b), start, goal, delta = noisy_pair
    flooded = tau_b.copy()
    rows, cols = GRID.bounds(6)
    block = (
        slice(rows.start // 10 + 8, rows.start // 10 + 20),
        slice(cols.start // 10 + 8, cols.start // 10 + 20),
    )
    flooded[block] = 0.02  # a flood: far below what the field was
    before = EpochInputs(tau_a, start, goal, delta, LINK)
    frontier = _frontier("noise", before, EpochInputs(flooded, start, goal, delta, LINK))
    big = np.zeros(tau_a.shape, bool)
    big[block] = np.abs(flooded - tau_a)[block] > 0.6
    assert big.sum() > 50 and frontier[big].all()


def test_a_tile_whose_delta_changed_its_variance_joins_the_frontier_whole(noisy_pair):
    (tau_a, _), start, goal, delta = noisy_pair
    lowered = delta.copy()
    lowered[9] = 0.15  # σ_τ² of tile 9 rises well beyond 20 %
    nudged = delta.copy()
    nudged[9] = 0.52  # a change the σ² table barely notices
    before = EpochInputs(tau_a, start, goal, delta, LINK)
    owners = GRID.cell_owners(*tau_a.shape)
    frontier = _frontier("noise", before, EpochInputs(tau_a, start, goal, lowered, LINK))
    assert frontier[owners == 9].all() and not frontier[owners != 9].any()
    unchanged = _frontier("noise", before, EpochInputs(tau_a, start, goal, nudged, LINK))
    assert not unchanged.any()


def test_the_loop_window_shrinks_once_delta_settles_and_the_paper_rule_does_not():
    image = generate_map(1500, seed=62).image
    shares = {}
    for rule in ("noise", "paper"):
        config = SystemConfig(seed=1, estimator=ESTIMATOR)
        pipeline = DirectPipeline(image.shape[:2], config)
        pipeline.planner.allocator.params = AllocationParams(frontier_rule=rule)
        results = [pipeline.run_epoch(image) for _ in range(3)]
        allocation = results[-1].plan.allocation
        assert allocation is not None and allocation.mode == "online"
        shares[rule] = allocation.window_vertices / allocation.total_vertices
    assert shares["noise"] < 0.5 and shares["paper"] > 0.8, shares


def test_batched_decoding_equals_decoding_each_tile_alone():
    codec = load_transceiver("path_sc")
    tiles = GRID.split(generate_map(1500, seed=63).image)
    uplink = Uplink(ChannelConfig("awgn", 6.0), seed=2)
    deltas = np.linspace(0.1, 1.0, 16)
    packets = [
        uplink.send(codec.encode(tile, float(d)).with_channel(uav_id=k, epoch=0))
        for k, (tile, d) in enumerate(zip(tiles, deltas, strict=True))
    ]
    packets[4] = packets[4].with_channel(erased=True)
    batch = codec.decode_batch(packets)
    for packet, tile in zip(packets, batch, strict=True):
        alone = codec.decode(packet)
        assert tile.ok is alone.ok
        assert np.abs(tile.image.astype(int) - alone.image.astype(int)).max() <= 1
    assert not batch[4].ok and np.all(batch[4].image == 128)
    differs = np.abs(batch[0].image.astype(int) - batch[15].image.astype(int)).max()
    assert differs > 50  # the control: tiles are not mixed up within a batch


def test_the_assembler_decodes_a_map_once_as_a_batch_when_it_is_published():
    calls: list[int] = []

    def decode(packets):
        from pathsc.codecs.base import DecodedTile

        calls.append(len(packets))
        return [DecodedTile(np.full((375, 375, 3), p, np.uint8), ok=p != 7) for p in packets]

    assembler = EpochAssembler(GRID, timeout_s=1.0, decode=decode)
    for k in range(15):
        assert assembler.add(0, k, k, 0.5, 10, 5, 0.0, now=0.0) == []
    assert calls == []  # nothing decoded before the map is published
    (published,) = assembler.poll(now=1.5)  # UAV 15 never came
    assert calls == [15]
    assert published.received.sum() == 14 and not published.received[7]
    assert assembler.drops["tile_lost_on_channel"] == 1


def test_scene_changes_are_reproducible_and_each_epoch_independent_of_the_rest():
    base = generate_map(600, seed=5).image
    changes = SceneChanges(seed=11)
    four, six = changes.scenes(base, 4), changes.scenes(base, 6)
    for a, b in zip(four, six, strict=False):
        np.testing.assert_array_equal(a, b)
    assert all(np.any(six[t] != six[t - 1]) for t in range(1, 6))
    other = SceneChanges(seed=12).scenes(base, 2)[1]
    assert np.any(other != six[1])
    floods = SceneChanges(kinds=("flood",), seed=11).scenes(base, 2)
    changed = np.any(floods[1] != base, axis=2)
    assert 0.005 < changed.mean() < 0.05  # one pond of radius 25-60 px on a 600 px map


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kinds": ("meteor",)}, f"change kinds must be from {CHANGE_KINDS}"),
        ({"kinds": ()}, "change kinds must be from"),
        ({"per_epoch": -1}, "per_epoch must be >= 0"),
    ],
)
def test_scene_changes_reject_bad_settings(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        SceneChanges(**kwargs)


def test_a_tile_sent_above_its_command_joins_the_frontier_whole(noisy_pair):
    # Rule 3: a UAV sends above its command only when its own scene changed. The σ² rule is
    # turned off here, so that what joins is rule 3's alone.
    (tau_a, tau_b), start, goal, delta = noisy_pair
    params = AllocationParams(frontier_sigma_change=1e9)
    allocator = MCLBCAllocator(GRID, params=params)
    commanded = allocator.offline(EpochInputs(tau_a, start, goal, delta, LINK)).delta
    owners = GRID.cell_owners(*tau_a.shape)
    k = int(np.argmin(commanded))
    raised = commanded.copy()
    raised[k] = 1.0
    as_commanded = allocator.frontier(EpochInputs(tau_b, start, goal, commanded, LINK))
    refreshed = allocator.frontier(EpochInputs(tau_b, start, goal, raised, LINK))
    assert commanded[k] < 0.9 and as_commanded.mean() < 0.01
    assert np.array_equal(refreshed, as_commanded | (owners == k))
    # A command's float32 rounding on the way is not a deviation.
    rounded = commanded.astype(np.float32).astype(float)
    assert np.array_equal(
        allocator.frontier(EpochInputs(tau_b, start, goal, rounded, LINK)), as_commanded
    )


def _changed_cells_covered(refresh_delta: float) -> tuple[list[float], list[float]]:
    """The benchmark's changing map (seed 0) for epochs 0-2: per epoch t ≥ 1, the share of
    the cells whose clean-scene τ changed by > 0.1 that W_t covers, and the δ sent."""
    frames = SceneChanges(seed=0).scenes(generate_map(1500, seed=0).image, 3)
    pipeline = DirectPipeline((1500, 1500), SystemConfig(seed=0, refresh_delta=refresh_delta))
    # The paper's eq. (19) where no path is kept: MC-LBC's fallback to p̂*'s tiles sends the
    # changed tile higher at epoch 2, and the premise of the control (a change on a tile sent
    # at low δ) is the refresh's case, not the fallback's
    allocator = pipeline.planner.allocator
    allocator.params = dataclasses.replace(allocator.params, route_when_none_kept=False)
    covered, sent = [], []
    truth = [estimate_traversability(frame) for frame in frames]
    for epoch, frame in enumerate(frames):
        result = pipeline.run_epoch(frame)
        if epoch == 0:
            continue
        changed = np.abs(truth[epoch] - truth[epoch - 1]) > 0.1
        window = result.plan.allocation.window
        covered.append(float((window & changed).sum() / changed.sum()))
        sent.append(float(result.delta_sent.max()))
    return covered, sent


def test_the_window_follows_a_changing_scene_because_changed_tiles_are_refreshed():
    covered, sent = _changed_cells_covered(refresh_delta=1.0)
    assert covered == [1.0, 1.0] and sent == [1.0, 1.0]
    # Control: without the refresh, epoch 2's change lies on a tile sent at δ ≈ 0.18, which
    # comes back smooth, and the window misses it.
    covered_without, _ = _changed_cells_covered(refresh_delta=0.0)
    assert covered_without[1] < 0.5
