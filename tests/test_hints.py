"""The UAVs' obstacle hints: their code, the cells each UAV owns, the UGV's use of them, and
what they cost on the link."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pathsc.allocation import LinkState
from pathsc.channels import ChannelConfig
from pathsc.codecs.base import Packet, grey_tile
from pathsc.link import Uplink
from pathsc.maps.synthetic import generate_map
from pathsc.planner import PlannerConfig, UgvPlanner
from pathsc.planning import CostModel
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.traversability.cells import grid_shape
from pathsc.traversability.hints import (
    HINT_BLOCKED,
    HINT_OPEN,
    HINT_TAU0,
    HINT_UNKNOWN,
    TAU_LEVELS,
    HintError,
    HintReading,
    apply_hints,
    cell_aligned_capture,
    decode_hint,
    decode_levels,
    encode_hint,
    encode_levels,
    hint_map,
    level_tau,
    owned_cells,
    quantise_tau,
    split_hints,
    tile_obstacles,
    tile_traversability,
)


@pytest.mark.parametrize("shape", [(1, 1), (3, 7), (38, 38), (37, 38)])
def test_hints_decode_to_the_mask_they_encode(shape):
    rng = np.random.default_rng(shape)
    masks = [
        np.zeros(shape, bool),
        np.ones(shape, bool),
        rng.random(shape) < 0.03,  # a few obstacles, as on the maps
        rng.random(shape) < 0.5,
        (np.indices(shape).sum(axis=0) % 2).astype(bool),  # the longest code: runs of 1
    ]
    for mask in masks:
        data = encode_hint(mask)
        assert np.array_equal(decode_hint(data, shape), mask)
        # Elias gamma takes at most 2 bits a cell of runs, plus the first value's bit
        assert 8 * len(data) <= 2 * mask.size + 8
    # Long runs are cheap: an empty 38 x 38 tile costs 22 bits (1 + gamma(1444) = 1 + 21)
    assert len(encode_hint(np.zeros((38, 38), bool))) == 3


def test_a_malformed_hint_is_refused_with_the_reason():
    mask = np.zeros((10, 10), bool)
    mask[4, :] = True
    data = encode_hint(mask)
    with pytest.raises(HintError, match="empty hint"):
        decode_hint(b"", (10, 10))
    with pytest.raises(HintError, match=r"runs over its 64 cells \(50 \+ 50\)"):
        decode_hint(data, (8, 8))  # fewer cells than the hint describes
    with pytest.raises(HintError, match="ends inside a run length after 0 of 100 cells"):
        decode_hint(data[:1], (10, 10))  # cut short
    with pytest.raises(HintError, match="bits after its 100 cells"):
        decode_hint(data + b"\x00", (10, 10))  # a byte too many
    with pytest.raises(HintError, match="ends inside a run length after 100 of 144"):
        decode_hint(data, (12, 12))  # more cells than it describes
    with pytest.raises(HintError, match="an empty mask"):
        encode_hint(np.zeros((0, 4), bool))


def test_every_cell_is_owned_by_the_uav_whose_tile_holds_its_centre():
    grid = TileGrid(375, 410, 4)  # neither side a multiple of the 10 px cell
    shape = grid_shape((375, 410), 10)
    owner = np.full(shape, -1)
    for uav in range(grid.count):
        rows, cols = owned_cells(grid, uav, shape)
        assert (owner[rows, cols] == -1).all()  # no cell owned twice
        owner[rows, cols] = uav
        bounds = grid.bounds(uav)
        # Independent of cell_owners: the centre pixel of each owned cell lies in the tile
        centres_r = (np.arange(rows.start, rows.stop) + 0.5) * 375 / shape[0]
        centres_c = (np.arange(cols.start, cols.stop) + 0.5) * 410 / shape[1]
        assert bounds[0].start <= centres_r.min() and centres_r.max() < bounds[0].stop
        assert bounds[1].start <= centres_c.min() and centres_c.max() < bounds[1].stop
    assert (owner >= 0).all()


def test_a_uav_reads_the_cells_it_owns_on_its_own_pixels():
    image = np.random.default_rng(1).integers(0, 256, (375, 375, 3), np.uint8)
    grid = TileGrid(375, 375, 4)  # tiles start at 0, 94, 188, 281: cells straddle them
    shape = grid_shape(image.shape, 10)
    for uav in (0, 5, 15):
        bounds = grid.bounds(uav)
        aligned, inner = cell_aligned_capture(image[bounds], grid, uav, 10)
        rows, cols = owned_cells(grid, uav, shape)
        assert aligned.shape == (10 * (rows.stop - rows.start), 10 * (cols.stop - cols.start), 3)
        # No margin: only its own cells (``inner`` indexes cells)
        assert inner == (slice(0, rows.stop - rows.start), slice(0, cols.stop - cols.start))
        # Where the cells' pixels lie in the tile, they are the map's own
        top = max(bounds[0].start, 10 * rows.start)
        bottom = min(bounds[0].stop, 10 * rows.stop)
        left = max(bounds[1].start, 10 * cols.start)
        right = min(bounds[1].stop, 10 * cols.stop)
        inside = aligned[top - 10 * rows.start : bottom - 10 * rows.start,
                         left - 10 * cols.start : right - 10 * cols.start]  # fmt: skip
        assert np.array_equal(inside, image[top:bottom, left:right])
        # Pixels of the neighbour's tile are the tile's edge repeated, not the neighbour's
        if 10 * rows.start < bounds[0].start:
            reach = bounds[0].start - 10 * rows.start
            assert np.array_equal(aligned[0], aligned[reach])
    with pytest.raises(HintError, match=r"capture of \(10, 10\) px, UAV 1 sees \(94, 94\)"):
        cell_aligned_capture(image[:10, :10], grid, 1, 10)


def test_a_uav_with_a_margin_reads_its_cells_in_the_context_of_the_ground_around_them():
    image = np.random.default_rng(2).integers(0, 256, (375, 375, 3), np.uint8)
    grid = TileGrid(375, 375, 4)
    shape = grid_shape(image.shape, 10)
    for uav in (0, 5, 15):
        footprint = grid.footprint(uav, 25)
        region, inner = cell_aligned_capture(image[footprint], grid, uav, 10, 25)
        rows, cols = owned_cells(grid, uav, shape)
        # Its cells and 3 cells (25 px, rounded up to whole cells) on every side but the map's
        first_r, first_c = max(0, rows.start - 3), max(0, cols.start - 3)
        last_r, last_c = min(shape[0], rows.stop + 3), min(shape[1], cols.stop + 3)
        assert region.shape[:2] == (10 * (last_r - first_r), 10 * (last_c - first_c))
        assert (inner[0].start, inner[1].start) == (rows.start - first_r, cols.start - first_c)
        # What the footprint saw is the map's own, the slivers of straddling cells included
        top, left = max(10 * first_r, footprint[0].start), max(10 * first_c, footprint[1].start)
        bottom = min(10 * last_r, footprint[0].stop)
        right = min(10 * last_c, footprint[1].stop)
        seen = region[top - 10 * first_r : bottom - 10 * first_r,
                      left - 10 * first_c : right - 10 * first_c]  # fmt: skip
        assert np.array_equal(seen, image[top:bottom, left:right])
    # UAV 5's cells start at row 100 (the first whose centre, scaled to the map, is in its
    # tile), 3 cells before at 70, 3 after its last at 220; its footprint 73-208 (its tile
    # 94-187 and 21 px): rows 70-72 replicate row 73
    region, _ = cell_aligned_capture(image[grid.footprint(5, 21)], grid, 5, 10, 21)
    assert np.array_equal(region[0], region[3]) and np.array_equal(region[2], region[3])
    assert not np.array_equal(region[3], region[4])
    assert np.array_equal(region[3, 3:139], image[73, 73:209])  # columns 73-208 seen


def test_the_uavs_hints_agree_with_the_whole_maps_obstacles():
    scene = generate_map(750, 1000, "rural")
    image = scene.image
    grid = TileGrid(750, 750, 4)  # 187.5 px tiles: every inner tile edge cuts cells
    tau = estimate_traversability(image, 10)
    blocked = tau < 0.1
    shape = tau.shape
    reading = HintReading("rgb", 0.1, 10)
    hints = hint_map(
        {
            uav: encode_hint(
                tile_obstacles(image[grid.footprint(uav, reading.margin_px)], grid, uav, reading)
            )
            for uav in range(grid.count)
        },
        grid,
        shape,
    )[0]
    assert blocked.sum() > 100 and (hints != HINT_UNKNOWN).all()
    hinted = hints == HINT_BLOCKED
    # Measured: 0-3 of 600-800 obstacles missed and as many added on 1500 px held-out maps
    assert (blocked & ~hinted).sum() <= 0.02 * blocked.sum()
    assert (hinted & ~blocked).sum() <= 0.02 * blocked.sum()


# Obstacles on the whole grey map, and those missed with a 40 px margin and on the tiles
# alone (the control), measured: the learned estimator's context reaches further than the
# hand-made grey cues' 7 cells, so its margin recovers less of what the tiles alone miss.
GREY_EDGE_CASES = {"handmade": (50, 2, 10), "learned": (1832, 62, 140)}


@pytest.mark.parametrize("estimator", sorted(GREY_EDGE_CASES))
def test_a_grey_uav_needs_the_ground_beyond_its_tile_to_read_the_cells_near_its_edge(estimator):
    from pathsc.maps import panchromatic

    image = panchromatic(generate_map(750, 4, "rural").image)
    grid = TileGrid(750, 750, 4)
    blocked = estimate_traversability(image, 10, sensor="grey", estimator=estimator) < 0.1
    obstacles, most_missed_with_margin, least_missed_alone = GREY_EDGE_CASES[estimator]

    def missed(margin: int) -> int:
        hinted = np.zeros_like(blocked)
        reading = HintReading("grey", 0.1, 10, margin, estimator)
        for uav in range(grid.count):
            capture = image[grid.footprint(uav, margin)]
            hinted[owned_cells(grid, uav, blocked.shape)] = tile_obstacles(
                capture, grid, uav, reading
            )
        return int((blocked & ~hinted).sum())

    assert blocked.sum() == obstacles
    # Measured: hand-made 1 of 50 missed with the margin, 14 alone; learned 60 and 152
    assert missed(40) <= most_missed_with_margin
    assert missed(0) >= least_missed_alone


def test_the_ugv_keeps_the_hints_that_arrive_and_drops_the_ones_that_do_not_decode():
    grid = TileGrid(100, 100, 2)
    shape = (10, 10)
    masks = {uav: np.zeros((5, 5), bool) for uav in range(4)}
    masks[0][2, 2] = True
    hints = {0: encode_hint(masks[0]), 1: encode_hint(masks[1]), 2: b"\xff\xff\xff"}
    out, dropped = hint_map(hints, grid, shape)  # UAV 3 sent none (its packet was lost)
    assert out[2, 2] == HINT_BLOCKED and out[0, 7] == HINT_OPEN
    assert (out[5:, 5:] == HINT_UNKNOWN).all()
    assert (out[5:, :5] == HINT_UNKNOWN).all()  # UAV 2's hint did not decode
    assert [uav for uav, _ in dropped] == [
        2
    ] and "ends inside a run length after 23 of 25" in dropped[0][1]


def test_hints_decide_obstacles_and_leave_costs_to_the_reconstruction():
    tau = np.array([[0.5, 0.05, 0.9, 0.05]], np.float32)
    hints = np.array([[HINT_BLOCKED, HINT_OPEN, HINT_UNKNOWN, HINT_UNKNOWN]], np.int8)
    assert np.allclose(apply_hints(tau, hints, 0.1), [[0.01, 0.1, 0.9, 0.05]])
    assert apply_hints(tau, hints, 0.1).dtype == np.float32
    with pytest.raises(HintError, match=r"hint map \(2, 2\) for a τ̂ of \(1, 4\)"):
        apply_hints(tau, np.zeros((2, 2), np.int8), 0.1)


def test_a_hinted_wall_turns_the_route_through_its_gap():
    grid = TileGrid(100, 100, 2)
    image = np.full((100, 100, 3), 200, np.uint8)  # flat, bright ground: open everywhere
    hints = np.full((10, 10), HINT_OPEN, np.int8)
    hints[:, 5] = HINT_BLOCKED
    hints[8, 5] = HINT_OPEN  # the wall's one gap
    link = LinkState("deit_sc", 12.0, "awgn")
    config = PlannerConfig(start=(1, 0), goal=(1, 9), adaptive=False)
    plain = UgvPlanner(grid, config).plan(0, image, np.ones(4, bool), np.ones(4), link)
    hinted = UgvPlanner(grid, config).plan(0, image, np.ones(4, bool), np.ones(4), link, hints)
    assert len(plain.path.vertices) == 10  # control: 9 moves straight across, no wall
    cells = {tuple(v) for v in hinted.path.as_list()}
    assert (8, 5) in cells and not any(c == 5 and r != 8 for r, c in cells)
    assert len(hinted.path.vertices) == 15  # 7 moves down to the gap, 7 back up
    assert CostModel().traversable(hinted.tau).sum() == 91


def test_a_hint_rides_in_the_coded_side_information_and_pays_for_it():
    rng = np.random.default_rng(3)
    packet = Packet(
        "deit_sc",
        1.0,
        64,
        64,
        4,
        4,
        np.arange(16, dtype=np.uint16),
        8,
        rng.standard_normal(128).astype(np.float32),
    )
    mask = rng.random((7, 7)) < 0.2
    hinted = packet.with_channel(obstacle_hint=encode_hint(mask))
    uplink = Uplink(ChannelConfig("awgn", 12.0), seed=5)
    plain_rx, hinted_rx = uplink.send(packet), uplink.send(hinted)
    # Every token kept: no side information without the hint, coded uses with it
    assert plain_rx.channel_uses == 64 and hinted_rx.channel_uses > 64
    assert np.array_equal(plain_rx.symbols, hinted_rx.symbols)  # the same noise on the tokens
    assert not hinted_rx.erased
    # On a link that loses every side information the hinted packet is lost with its hint
    dead = Uplink(ChannelConfig("awgn", -20.0), seed=5)
    assert dead.send(hinted).erased and not dead.send(packet).erased


def test_the_direct_pipeline_plans_on_its_uavs_hints_and_charges_them():
    from pathsc.config import SystemConfig
    from pathsc.pipeline import DirectPipeline

    image = generate_map(750, 4, "rural").image
    plain = DirectPipeline(image.shape[:2], SystemConfig(codec="deit_sc", grid_n=2, seed=1))
    hinted = DirectPipeline(
        image.shape[:2], SystemConfig(codec="deit_sc", grid_n=2, seed=1, obstacle_hints=True)
    )
    without, with_hints = plain.run_epoch(image), hinted.run_epoch(image)
    original = estimate_traversability(image, 10) < 0.1
    read = ~CostModel().traversable(with_hints.plan.tau)
    # The hinted plan reads the original's obstacles, the control reads the reconstruction's.
    # Measured: 54 of 1,893 cells differ (2.9 %), where the tiles' 40 px margins give the
    # learned estimator less context than the whole map does (test above).
    assert np.sum(read != original) <= 0.03 * original.sum()
    assert np.sum(~CostModel().traversable(without.plan.tau) != original) > np.sum(read != original)
    hint_bits = sum(8 * len(p.obstacle_hint) for p in with_hints.packets)
    assert hint_bits > 0 and not any(p.obstacle_hint for p in without.packets)
    assert with_hints.assembled.channel_uses > without.assembled.channel_uses
    assert with_hints.assembled.data_bits == without.assembled.data_bits + hint_bits


def test_send_map_reads_each_uavs_hint_on_its_footprint():
    from pathsc.codecs import load_transceiver
    from pathsc.maps import panchromatic
    from pathsc.pipeline import send_map

    image = panchromatic(generate_map(750, 4, "rural").image)
    grid = TileGrid(750, 750, 4)
    reading = HintReading("grey", 0.1, 10, 40)
    uplink = Uplink(ChannelConfig("awgn", 30.0), seed=3)  # no tile lost
    sent = send_map(load_transceiver("deit_sc"), grid, image, np.ones(16), uplink, hints=reading)
    assert sent.hints is not None and sent.hint_drops == 0
    footprints, tiles_alone = np.zeros_like(sent.hints), np.zeros_like(sent.hints)
    alone = replace(reading, margin_px=0)
    for uav in range(grid.count):
        cells = owned_cells(grid, uav, sent.hints.shape)
        footprint = tile_obstacles(image[grid.footprint(uav, 40)], grid, uav, reading)
        footprints[cells] = np.where(footprint, HINT_BLOCKED, HINT_OPEN)
        tile = tile_obstacles(image[grid.bounds(uav)], grid, uav, alone)
        tiles_alone[cells] = np.where(tile, HINT_BLOCKED, HINT_OPEN)
    assert np.array_equal(sent.hints, footprints)
    assert np.sum(sent.hints != tiles_alone) >= 10  # the control: measured 24 cells differ


def test_a_received_map_keeps_the_hints_of_the_tiles_that_decoded_only():
    from pathsc.assembly import EpochAssembler

    grid = TileGrid(100, 100, 2)
    assembler = EpochAssembler(grid, timeout_s=float("inf"))
    tile = np.zeros((50, 50, 3), np.uint8)
    finished = []
    for uav in range(4):
        decoded = None if uav == 3 else tile  # UAV 3's tile arrived and did not decode
        finished += assembler.add(0, uav, decoded, 1.0, 8, 1, 0.0, now=0.0, hint=bytes([uav + 1]))
    (assembled,) = finished
    assert assembled.hints == {0: b"\x01", 1: b"\x02", 2: b"\x03"}


def test_hints_split_by_their_lengths_or_not_at_all():
    assert split_hints(b"abcde", [2, 0, 3]) == {0: b"ab", 2: b"cde"}
    with pytest.raises(HintError, match="hint lengths add up to 4 bytes, 5 received"):
        split_hints(b"abcde", [2, 0, 2])


def test_a_tiles_contrast_regions_cover_the_ground_the_whole_maps_do():
    from pathsc.traversability.estimator import EstimatorParams
    from pathsc.traversability.hints import tile_params

    params = EstimatorParams()
    assert tile_params(params, TileGrid(1500, 1500, 4), (380, 370)).clahe_tiles == 2
    assert tile_params(params, TileGrid(750, 750, 2), (380, 370)).clahe_tiles == 4
    assert tile_params(params, TileGrid(1500, 1500, 16), (100, 90)).clahe_tiles == 1
    assert tile_params(params, TileGrid(1500, 1500, 4), (380, 370)).sigma_ref == params.sigma_ref


@pytest.mark.parametrize("sensor", ["rgb", "grey"])
def test_the_hints_alone_plan_on_the_uavs_obstacles_and_open_ground_elsewhere(sensor):
    from pathsc.codecs import load_transceiver
    from pathsc.maps import panchromatic
    from pathsc.pipeline import send_map

    image = generate_map(750, 4, "rural").image
    image = panchromatic(image) if sensor == "grey" else image
    grid = TileGrid(750, 750, 4)
    reading = HintReading(sensor, 0.1, 10, 40)
    uplink = Uplink(ChannelConfig("awgn", 30.0), seed=3)  # no tile lost
    codec = load_transceiver("hints")
    sent = send_map(codec, grid, image, np.ones(16), uplink, hints=reading)
    # Every packet is its hint alone, over the coded link, and pays for it
    assert all(p.payload == b"" and p.obstacle_hint for p in sent.packets)
    hint_bits = sum(8 * len(p.obstacle_hint) for p in sent.packets)
    assert sent.assembled.data_bits == hint_bits and sent.assembled.channel_uses > 0
    assert sent.assembled.received.all()
    # The UGV's estimator reads the flat tiles as what a flat grey map is, the same land
    # cover everywhere: it plans on the hints alone
    planner = UgvPlanner(grid, PlannerConfig(start=(1, 1), goal=(70, 70), sensor=sensor))
    plan = planner.plan(
        0,
        sent.assembled.image,
        sent.assembled.received,
        sent.assembled.delta,
        LinkState("hints", 30.0, "awgn"),
        sent.hints,
    )
    blocked = ~CostModel().traversable(plan.tau)
    assert np.array_equal(blocked, sent.hints == HINT_BLOCKED)
    # The costs elsewhere are the estimator's reading of a flat map, not of a reconstruction
    flat = estimate_traversability(grey_tile(750, 750), 10, sensor=sensor)
    np.testing.assert_array_equal(plan.tau[~blocked], flat[~blocked])
    assert not np.any(flat < 0.1)
    # A lost packet is a lost tile, and its hint with it
    lost = codec.decode(sent.packets[0].with_channel(erased=True, obstacle_hint=b""))
    assert not lost.ok


def test_the_hints_alone_need_hints_and_carry_no_image():
    from pathsc.codecs import load_transceiver
    from pathsc.config import ConfigError, SystemConfig

    with pytest.raises(ConfigError, match="codec 'hints' sends the UAVs' obstacle hints alone"):
        SystemConfig(codec="hints")
    assert SystemConfig(codec="hints", obstacle_hints=True).codec == "hints"
    codec = load_transceiver("hints")
    forged = codec.encode(np.zeros((375, 375, 3), np.uint8)).with_channel(payload=b"\x01\x02")
    with pytest.raises(ValueError, match="a hints-only packet carries no image, got 2 bytes"):
        codec.check(forged)


SYMBOLS = 1 + TAU_LEVELS  # a traversability hint's: blocked and the levels


@pytest.mark.parametrize("shape", [(1, 1), (3, 7), (38, 38), (37, 38)])
def test_traversability_hints_decode_to_the_symbols_they_encode(shape):
    rng = np.random.default_rng(shape)
    fields = [
        np.zeros(shape, np.int8),
        np.full(shape, SYMBOLS - 1, np.int8),
        rng.integers(0, SYMBOLS, shape).astype(np.int8),  # the worst case: short runs
        np.repeat(rng.integers(0, SYMBOLS, (shape[0], 1)), shape[1], axis=1).astype(np.int8),
    ]
    for symbols in fields:
        data = encode_levels(symbols)
        assert np.array_equal(decode_levels(data, shape, SYMBOLS), symbols)
    # A run costs its 4-bit symbol and its Elias gamma length: a uniform 38 x 38 tile is
    # 4 + 21 bits, 4 bytes
    assert len(encode_levels(np.zeros((38, 38), np.int8))) == 4


def test_a_malformed_traversability_hint_is_refused_with_the_reason():
    symbols = np.zeros((10, 10), np.int8)
    symbols[4, :] = 3
    data = encode_levels(symbols)
    with pytest.raises(HintError, match="empty hint"):
        decode_levels(b"", (10, 10), SYMBOLS)
    with pytest.raises(HintError, match=r"runs over its 64 cells \(50 \+ 50\)"):
        decode_levels(data, (8, 8), SYMBOLS)
    with pytest.raises(HintError, match="ends inside a run length after 0 of 100 cells"):
        decode_levels(data[:1], (10, 10), SYMBOLS)
    with pytest.raises(HintError, match="bits after its 100 cells"):
        decode_levels(data + b"\x00", (10, 10), SYMBOLS)
    with pytest.raises(HintError, match="ends inside a run length after 100 of 144 cells"):
        decode_levels(data, (12, 12), SYMBOLS)  # its padding read as a symbol
    one = encode_levels(np.zeros(1, np.int8))  # 0000 1, then 3 bits of padding
    assert one == b"\x08"
    with pytest.raises(HintError, match="ends inside a symbol after 1 of 2 cells"):
        decode_levels(one, (1, 2), SYMBOLS)
    # 0xF0: symbol 15, which no level is
    with pytest.raises(HintError, match="hint symbol 15 at cell 0, expected below 9"):
        decode_levels(b"\xf0\x80", (1, 1), SYMBOLS)
    with pytest.raises(HintError, match=r"symbols -1\.\.0 outside 0\.\.15"):
        encode_levels(np.array([-1, 0]))
    with pytest.raises(HintError, match="unknown hint kind 'colour'"):
        HintReading("rgb", 0.1, 10, kind="colour")
    with pytest.raises(HintError, match="unknown hint kind 'colour'"):
        hint_map({}, TileGrid(100, 100, 2), (10, 10), "colour")


def test_tau_levels_keep_the_verdict_and_stay_within_half_a_step():
    tau_min = 0.1
    tau = np.array([0.0, 0.0999, 0.1, 0.31, 0.8, 0.9999, 1.0])
    codes = quantise_tau(tau, tau_min)
    assert codes[:2].tolist() == [HINT_BLOCKED, HINT_BLOCKED]
    assert codes[2] == HINT_TAU0 and codes[-1] == codes[-2] == HINT_TAU0 + TAU_LEVELS - 1
    step = (1 - tau_min) / TAU_LEVELS
    open_ = codes >= HINT_TAU0
    assert np.all(np.abs(level_tau(codes[open_], tau_min) - tau[open_]) <= step / 2 + 1e-6)
    # The UGV plans on the level's τ wherever one arrived, the verdicts and unknowns as before
    hints = np.array([[HINT_UNKNOWN, HINT_BLOCKED, HINT_OPEN, HINT_TAU0 + 3]], np.int8)
    read = np.array([[0.5, 0.5, 0.05, 0.9]], np.float32)
    out = apply_hints(read, hints, tau_min, blocked_tau=0.02)
    np.testing.assert_allclose(out, [[0.5, 0.02, 0.1, tau_min + 3.5 * step]], rtol=1e-6)


def test_tau_direct_plans_on_the_uavs_own_reading_of_their_footprints():
    from pathsc.codecs import load_transceiver
    from pathsc.pipeline import send_map

    image = generate_map(750, 4, "rural").image
    grid = TileGrid(750, 750, 4)
    obstacles = HintReading("rgb", 0.1, 10, 40)
    reading = replace(obstacles, kind="traversability")
    uplink = Uplink(ChannelConfig("awgn", 30.0), seed=3)  # no tile lost
    sent = send_map(load_transceiver("hints"), grid, image, np.ones(16), uplink, hints=reading)
    assert sent.assembled.received.all() and sent.hint_drops == 0
    # The oracle: each UAV's own estimate on its footprint, quantised
    cells = grid_shape(image.shape, 10)
    expected = np.full(cells, HINT_UNKNOWN, np.int8)
    for uav_id in range(grid.count):
        footprint = image[grid.footprint(uav_id, 40)]
        tau = tile_traversability(footprint, grid, uav_id, reading)
        expected[owned_cells(grid, uav_id, cells)] = quantise_tau(tau, 0.1)
    assert np.array_equal(sent.hints, expected)
    planner = UgvPlanner(grid, PlannerConfig(start=(1, 1), goal=(70, 70)))
    link = LinkState("hints", 30.0, "awgn")
    assembled = sent.assembled
    plan = planner.plan(0, assembled.image, assembled.received, assembled.delta, link, sent.hints)
    open_ = expected >= HINT_TAU0
    np.testing.assert_allclose(plan.tau[open_], level_tau(expected[open_], 0.1), rtol=1e-6)
    assert np.array_equal(~CostModel().traversable(plan.tau), expected == HINT_BLOCKED)
    # Control: the one-bit hints of the same UAVs leave the open cells' costs to the flat
    # tile, one value for all of them, where τ-direct grades them
    bits = send_map(load_transceiver("hints"), grid, image, np.ones(16), uplink, hints=obstacles)
    assert np.array_equal(bits.hints == HINT_BLOCKED, expected == HINT_BLOCKED)
    assert len(np.unique(plan.tau[open_])) >= 4
    # The levels cost more than the bits, and the packets pay for them
    assert sent.assembled.channel_uses > bits.assembled.channel_uses
