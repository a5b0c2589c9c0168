"""The UAVs' obstacle hints through real nodes: what a UAV sends, what the planner takes."""

from __future__ import annotations

import numpy as np
import pytest
from ros_util import collect, observer_node, spin_until, start_nodes

from pathsc.maps import generate_map
from pathsc.tiling import TileGrid

pytestmark = pytest.mark.ros


def test_a_uav_with_obstacle_hints_sends_what_its_capture_shows_and_pays_for_it(
    ros_context, executor
):
    from pathsc_msgs.msg import SemanticPacket

    from pathsc.codecs import load_transceiver
    from pathsc.config import ConfigError, SystemConfig
    from pathsc.traversability import estimate_traversability
    from pathsc.traversability.hints import decode_hint, owned_cells, tile_obstacles
    from uav_encoder_node.node import UavEncoderNode

    observer = observer_node(ros_context, executor)
    seen: list = []
    observer.create_subscription(SemanticPacket, "/uav_1/packet", seen.append, 10)
    overrides = {"uav_id": 1, "grid_n": 2, "map_size": 750, "pacing": "rate", "rate_hz": 4.0}
    uav = UavEncoderNode(
        overrides={**overrides, "obstacle_hints": True}, namespace="/uav_1", context=ros_context
    )
    executor.add_node(uav)
    assert spin_until(executor, lambda: seen, timeout_s=20)
    image = generate_map(750, seed=0, preset="rural").image
    grid = TileGrid(750, 750, 2)
    packet = seen[0]
    cells = owned_cells(grid, 1, (75, 75))
    shape = (cells[0].stop - cells[0].start, cells[1].stop - cells[1].start)
    hinted = decode_hint(bytes(packet.obstacle_hint), shape)
    # The whole map's own reading of UAV 1's cells, the oracle the hint approximates
    blocked = estimate_traversability(image, 10)[cells] < 0.1
    assert blocked.sum() > 20
    assert np.sum(hinted != blocked) <= 0.05 * blocked.sum()
    # It read them on its footprint, the tile and the default margin around it (on the tile
    # alone 2 of these cells read differently)
    reading = SystemConfig(obstacle_hints=True).hint_reading()
    assert reading is not None and reading.margin_px > 0
    footprint = image[grid.footprint(1, reading.margin_px)]
    assert np.array_equal(hinted, tile_obstacles(footprint, grid, 1, reading))
    tokens_only = load_transceiver("path_sc").encode(grid.split(image)[1], 0.5, (packet.epoch, 1))
    assert packet.payload_bits == tokens_only.payload_bits + 8 * len(packet.obstacle_hint)
    # With coarser cells the hint describes the planner's cells, not the default 10 px ones
    coarse: list = []
    observer.create_subscription(SemanticPacket, "/uav_2/packet", coarse.append, 10)
    executor.add_node(
        UavEncoderNode(
            overrides={**overrides, "uav_id": 2, "obstacle_hints": True, "cell_px": 15},
            namespace="/uav_2",
            context=ros_context,
        )
    )
    assert spin_until(executor, lambda: coarse, timeout_s=20)
    cells = owned_cells(grid, 2, (50, 50))
    shape = (cells[0].stop - cells[0].start, cells[1].stop - cells[1].start)
    decode_hint(bytes(coarse[0].obstacle_hint), shape)  # raises HintError on another grid
    # A topic-fed UAV sees the tiles it is given, nothing around them
    topic = {**overrides, "uav_id": 3, "map_source": "topic", "obstacle_hints": True}
    with pytest.raises(ConfigError, match="a UAV fed tiles on a topic sees its tile alone"):
        UavEncoderNode(overrides=topic, namespace="/uav_3", context=ros_context)
    fed = UavEncoderNode(
        overrides={**topic, "hint_margin_px": 0}, namespace="/uav_3", context=ros_context
    )
    fed.destroy_node()


def test_the_planner_takes_the_hints_that_decode_and_counts_the_ones_that_do_not(
    ros_context, executor
):
    from nav_msgs.msg import OccupancyGrid
    from pathsc_msgs.msg import ReceivedMap

    from pathsc.config import SystemConfig
    from pathsc.traversability.hints import encode_hint
    from pathsc_ros.conversions import image_to_msg, to_msg_array
    from pathsc_ros.qos import LATEST, MAP
    from ugv_planner_node.node import UgvPlannerNode

    config = SystemConfig(grid_n=2, map_size=100, cell_px=10)
    planner = UgvPlannerNode(overrides=config.node_parameters("planner"), context=ros_context)
    observer = observer_node(ros_context, executor)
    executor.add_node(planner)
    maps = observer.create_publisher(ReceivedMap, "/ugv/received_map", LATEST)
    grids = collect(observer, OccupancyGrid, "/ugv/traversability", MAP)
    assert spin_until(executor, lambda: maps.get_subscription_count() > 0, timeout_s=20)
    image = np.full((100, 100, 3), 200, np.uint8)  # flat bright ground: open to the estimator
    wall = np.zeros((5, 5), bool)
    wall[2, :] = True  # UAV 0 (north-west) saw a river across its tile's middle row
    hints = [encode_hint(wall), encode_hint(np.zeros((5, 5), bool)), b"\xff\xff\xff", b""]
    msg = ReceivedMap(epoch=0, image=image_to_msg(image, "map"), codec="deit_sc", snr_db=12.0)
    msg.tile_received = [True] * 4
    msg.delta = to_msg_array(np.ones(4), np.float32)
    msg.obstacle_hints = b"".join(hints)
    msg.obstacle_hint_lengths = [len(h) for h in hints]
    maps.publish(msg)
    assert spin_until(executor, lambda: grids, timeout_s=20)
    values = np.array(grids[0].data, np.int8).reshape(10, 10)[::-1]  # row 0 north again
    lethal = values >= 100
    assert lethal[2, :5].all() and lethal.sum() == 5  # the hinted river, nothing else
    # UAV 2's hint does not decode: dropped, counted, its cells left to the image
    assert planner.drops.counts["bad_obstacle_hint"] == 1
    # A map whose hint lengths do not add up is planned without hints, counted
    bad = ReceivedMap(epoch=1, image=image_to_msg(image, "map"), codec="deit_sc", snr_db=12.0)
    bad.tile_received, bad.delta = msg.tile_received, msg.delta
    bad.obstacle_hints = msg.obstacle_hints
    bad.obstacle_hint_lengths = [1, 1, 1, 1]
    maps.publish(bad)
    assert spin_until(executor, lambda: len(grids) >= 2, timeout_s=20)
    assert planner.drops.counts["bad_obstacle_hints"] == 1
    assert not (np.array(grids[1].data, np.int8) >= 100).any()


def test_hints_cross_the_whole_system_and_decide_the_planners_obstacles(ros_context, executor):
    from nav_msgs.msg import OccupancyGrid
    from pathsc_msgs.msg import ReceivedMap

    from pathsc.codecs import load_transceiver
    from pathsc.config import SystemConfig
    from pathsc.traversability import estimate_traversability
    from pathsc.traversability.hints import HINT_BLOCKED, hint_map, split_hints
    from pathsc_ros.qos import LATEST, MAP

    observer = observer_node(ros_context, executor)
    maps = collect(observer, ReceivedMap, "/ugv/received_map", LATEST)
    grids = collect(observer, OccupancyGrid, "/ugv/traversability", MAP)
    config = SystemConfig(
        codec="deit_sc", grid_n=2, map_size=750, obstacle_hints=True, timeout_s=60.0
    )
    start_nodes(executor, ros_context, config)
    assert spin_until(executor, lambda: maps and grids, timeout_s=120)
    received = maps[0]
    assert len(received.obstacle_hint_lengths) == 4 and min(received.obstacle_hint_lengths) > 0
    # The data volume is the tokens' bits and the hints', exactly
    codec = load_transceiver("deit_sc")
    tiles = TileGrid(750, 750, 2).split(generate_map(750, seed=0).image)
    tokens = sum(codec.encode(tile, 1.0, (0, k)).payload_bits for k, tile in enumerate(tiles))
    hint_bits = 8 * sum(received.obstacle_hint_lengths)
    assert received.data_volume_bits == tokens + hint_bits
    values = np.array(grids[0].data, np.int8).reshape(75, 75)[::-1]  # row 0 north
    lethal = values >= 100
    hints = hint_map(
        split_hints(bytes(received.obstacle_hints), list(received.obstacle_hint_lengths)),
        TileGrid(750, 750, 2),
        (75, 75),
    )[0]
    # The planner's obstacles are the UAVs' hints, whatever the reconstruction shows...
    assert np.array_equal(lethal, hints == HINT_BLOCKED)
    # ...and the hints are the original's obstacles but for the cells near the tiles' edges,
    # where the learned estimator's context reaches beyond the UAVs' margins (tests/test_hints.py)
    original = estimate_traversability(generate_map(750, seed=0).image, 10) < config.tau_min
    assert original.sum() > 100
    assert np.sum(lethal != original) <= 0.03 * original.sum()  # measured: 42 of 1,808


def test_tau_direct_through_real_nodes_a_uav_sends_its_levels_and_the_planner_plans_on_them(
    ros_context, executor
):
    from nav_msgs.msg import OccupancyGrid
    from pathsc_msgs.msg import ReceivedMap, SemanticPacket

    from pathsc.config import SystemConfig
    from pathsc.traversability.hints import (
        HINT_BLOCKED,
        TAU_LEVELS,
        decode_levels,
        encode_levels,
        level_tau,
        owned_cells,
        quantise_tau,
        tile_traversability,
    )
    from pathsc_ros.conversions import image_to_msg, occupancy_values, to_msg_array
    from pathsc_ros.qos import LATEST, MAP
    from uav_encoder_node.node import UavEncoderNode
    from ugv_planner_node.node import UgvPlannerNode

    observer = observer_node(ros_context, executor)
    seen: list = []
    observer.create_subscription(SemanticPacket, "/uav_1/packet", seen.append, 10)
    overrides = {"uav_id": 1, "grid_n": 2, "map_size": 750, "pacing": "rate", "rate_hz": 4.0}
    kind = {"obstacle_hints": True, "hint_kind": "traversability"}
    executor.add_node(
        UavEncoderNode(overrides={**overrides, **kind}, namespace="/uav_1", context=ros_context)
    )
    assert spin_until(executor, lambda: seen, timeout_s=20)
    # The oracle: UAV 1's own reading of its footprint, quantised
    image = generate_map(750, seed=0, preset="rural").image
    grid = TileGrid(750, 750, 2)
    reading = SystemConfig(**kind).hint_reading()
    assert reading is not None and reading.kind == "traversability"
    cells = owned_cells(grid, 1, (75, 75))
    shape = (cells[0].stop - cells[0].start, cells[1].stop - cells[1].start)
    tau = tile_traversability(image[grid.footprint(1, reading.margin_px)], grid, 1, reading)
    expected = quantise_tau(tau, reading.tau_min) - HINT_BLOCKED
    sent = decode_levels(bytes(seen[0].obstacle_hint), shape, 1 + TAU_LEVELS)
    np.testing.assert_array_equal(sent, expected)
    assert len(np.unique(sent)) >= 3  # graded ground, not a verdict

    # The planner with hint_kind traversability plans on the levels it was sent
    config = SystemConfig(grid_n=2, map_size=100, cell_px=10, hint_kind="traversability")
    planner = UgvPlannerNode(overrides=config.node_parameters("planner"), context=ros_context)
    executor.add_node(planner)
    maps = observer.create_publisher(ReceivedMap, "/ugv/received_map", LATEST)
    grids = collect(observer, OccupancyGrid, "/ugv/traversability", MAP)
    assert spin_until(executor, lambda: maps.get_subscription_count() > 0, timeout_s=20)
    levels = np.arange(25, dtype=np.int8).reshape(5, 5) % (1 + TAU_LEVELS)  # 0: blocked
    hints = [encode_levels(levels), b"", b"", b""]
    flat = np.full((100, 100, 3), 200, np.uint8)  # open ground to the estimator
    msg = ReceivedMap(epoch=0, image=image_to_msg(flat, "map"), codec="deit_sc", snr_db=12.0)
    msg.tile_received = [True] * 4
    msg.delta = to_msg_array(np.ones(4), np.float32)
    msg.obstacle_hints = b"".join(hints)
    msg.obstacle_hint_lengths = [len(h) for h in hints]
    maps.publish(msg)
    assert spin_until(executor, lambda: grids, timeout_s=20)
    values = np.array(grids[0].data, np.int8).reshape(10, 10)[::-1]  # row 0 north again
    codes = levels + HINT_BLOCKED
    tau_sent = np.where(codes == HINT_BLOCKED, 0.0, level_tau(codes, config.tau_min))
    want = occupancy_values(tau_sent, np.ones((5, 5), bool), config.tau_min)[::-1]
    np.testing.assert_array_equal(values[:5, :5], want)  # UAV 0's cells: its levels
    assert (values[:5, :5] == 100).sum() == 3  # its three blocked cells (symbol 0)
    assert len(np.unique(values[:5, :5])) == 1 + TAU_LEVELS
    assert "bad_obstacle_hint" not in planner.drops.counts
