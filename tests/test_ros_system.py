"""Integration tests of the ROS 2 system: real rclpy nodes and Fast DDS on loopback."""

from __future__ import annotations

import contextlib
import itertools
import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ros_util import spin_until

from pathsc.codecs.base import CHECKPOINT_DIR
from pathsc.maps import generate_map
from pathsc.tiling import TileGrid

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]
HAVE_PATH_SC = (CHECKPOINT_DIR / "path_sc.pt").exists()


@pytest.fixture
def executor(ros_context):
    import torch
    from rclpy.executors import SingleThreadedExecutor

    torch.set_num_threads(1)
    executor = SingleThreadedExecutor(context=ros_context)
    yield executor
    for node in list(executor.get_nodes()):
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()


def _observer(ros_context, executor):
    import rclpy

    node = rclpy.create_node("test_observer", context=ros_context)
    executor.add_node(node)
    return node


def _start(executor, ros_context, params, specs=None):
    """The system's nodes on ``executor`` (only those of ``specs`` when given)."""
    from pathsc_apps.system.composition import node_factories

    nodes = [factory() for factory in node_factories(params, ros_context, specs)]
    for node in nodes:
        executor.add_node(node)
    return nodes


def _collect(node, msg_type, topic, qos=None):
    from pathsc_ros.qos import STREAM

    received = []
    node.create_subscription(msg_type, topic, received.append, qos or STREAM)
    return received


@pytest.mark.skipif(not HAVE_PATH_SC, reason="no shipped Path-SC checkpoint")
def test_closed_loop_with_16_uavs_commands_apply_to_the_next_epoch(ros_context, executor):
    from pathsc_msgs.msg import PlanStats, SemanticPacket
    from rclpy.qos import QoSProfile

    from pathsc.config import SystemConfig
    from pathsc_ros.conversions import from_msg_array
    from pathsc_ros.qos import LATEST

    observer = _observer(ros_context, executor)
    stats = _collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    # A deep queue: a loaded machine let the epochs' packets pile up past the 32 of STREAM
    # before this observer's callback ran, and epoch 1's were overwritten in its history.
    packets = _collect(observer, SemanticPacket, "/ugv/rx_packet", QoSProfile(depth=1000))
    # The assembler's timeout is generous: under the other test worker's load this executor
    # once stalled for over 10 s (every node logged "no input") and epoch 0 timed out at 20 s
    # with 13 of 16 tiles. (A later run found why tiles went missing: the decoder's queue was
    # overwritten while the UAVs sent ahead; see the fleet test below.) A map is published as
    # soon as its 16 tiles are in, so a long timeout costs nothing when the machine keeps up.
    # The UAVs' epoch timeout is as long (the next test covers it): two fresh-clone runs at
    # 98838f8 stalled this executor for about 20 s, UAV 0's 5 s timeout ran out, and it
    # rightly sent epoch 1 at its old δ before the command came; this test is about the command.
    config = SystemConfig(codec="path_sc", timeout_s=60.0, epoch_timeout_s=120.0)
    nodes = _start(executor, ros_context, config)
    assert len(nodes) == 19
    assert spin_until(executor, lambda: len(stats) >= 2, timeout_s=180)
    first = stats[0]
    assert first.epoch == 0 and first.tiles_received == 16 and first.tiles_missing == 0
    assert first.allocation_ms > 0 and first.ugv_ms > 0
    delta = from_msg_array(first.delta, np.float32)
    assert delta.shape == (16,) and np.all((delta >= 0.1 - 1e-6) & (delta <= 1.0 + 1e-6))
    assert spin_until(
        executor, lambda: len({p.uav_id for p in packets if p.epoch == 1}) == 16, timeout_s=30
    )
    epoch_one = {p.uav_id: p for p in packets if p.epoch == 1}
    for uav_id, packet in epoch_one.items():
        assert len(packet.kept_indices) == round(float(delta[uav_id]) * 225), uav_id
    assert len({p.uav_id for p in packets if p.epoch == 0}) == 16
    assert {len(p.kept_indices) for p in packets if p.epoch == 0} == {round(0.5 * 225)}
    # What the channel charged each packet reaches the planner's statistics: 112 tokens x
    # 16 uses each, plus the coded side information, on all 16 packets of epoch 0.
    epoch_zero = [p for p in packets if p.epoch == 0]
    assert all(p.channel_uses > 112 * 16 and p.mcs < 255 for p in epoch_zero)
    assert first.channel_uses == sum(p.channel_uses for p in epoch_zero)
    assert all(p.airtime_s == pytest.approx(p.channel_uses / 10e6) for p in epoch_zero)


@pytest.mark.skipif(not HAVE_PATH_SC, reason="no shipped Path-SC checkpoint")
def test_a_uav_without_a_ugv_sends_its_next_epoch_after_the_epoch_timeout(ros_context, executor):
    from pathsc_msgs.msg import SemanticPacket

    from uav_encoder_node.node import UavEncoderNode

    observer = _observer(ros_context, executor)
    seen: list = []
    observer.create_subscription(SemanticPacket, "/uav_1/packet", seen.append, 10)
    overrides = {"uav_id": 1, "grid_n": 2, "map_size": 750, "epoch_timeout_s": 1.0}
    uav = UavEncoderNode(overrides=overrides, namespace="/uav_1", context=ros_context)
    executor.add_node(uav)
    assert spin_until(executor, lambda: len(seen) >= 3, timeout_s=30)
    # Event pacing with nobody commanding: one epoch per timeout, never sooner (the stamps
    # are the capture times), at the δ it started with.
    assert [p.epoch for p in seen[:3]] == [0, 1, 2]
    stamps = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in seen[:3]]
    assert min(later - earlier for earlier, later in itertools.pairwise(stamps)) >= 0.95
    assert {len(p.kept_indices) for p in seen[:3]} == {round(0.5 * 225)}


@pytest.mark.skipif(not HAVE_PATH_SC, reason="no shipped Path-SC checkpoint")
def test_a_delta_command_reaches_exactly_its_uav(ros_context, executor):
    from pathsc_msgs.msg import DeltaCommand, SemanticPacket

    from pathsc_ros.qos import LATCHED
    from uav_encoder_node.node import UavEncoderNode

    observer = _observer(ros_context, executor)
    seen: dict[int, list] = {2: [], 3: []}
    for k in seen:
        observer.create_subscription(SemanticPacket, f"/uav_{k}/packet", seen[k].append, 10)
    uavs = {
        k: UavEncoderNode(
            overrides={
                "uav_id": k,
                "grid_n": 2,
                "map_size": 750,
                "pacing": "rate",
                "rate_hz": 4.0,
                "delta": 0.5,
            },
            namespace=f"/uav_{k}",
            context=ros_context,
        )
        for k in seen
    }
    for node in uavs.values():
        executor.add_node(node)
    command = observer.create_publisher(DeltaCommand, "/uav_3/delta", LATCHED)
    wrong = observer.create_publisher(DeltaCommand, "/uav_2/delta", LATCHED)
    assert spin_until(
        executor,
        lambda: (
            command.get_subscription_count() > 0 and wrong.get_subscription_count() > 0 and seen[3]
        ),
        timeout_s=20,
    )
    command.publish(DeltaCommand(uav_id=3, epoch=0, delta=0.2))
    wrong.publish(DeltaCommand(uav_id=3, epoch=0, delta=0.9))  # on UAV 2's topic: dropped
    mark = {k: len(v) for k, v in seen.items()}
    commanded = round(0.2 * 225)
    # The command applies from the capture after it arrives (a loaded machine may have sent a
    # packet or two meanwhile), and from then on every packet of UAV 3 keeps it.
    assert spin_until(
        executor,
        lambda: any(len(p.kept_indices) == commanded for p in seen[3][mark[3] :]),
        timeout_s=20,
    )
    first = next(i for i, p in enumerate(seen[3]) if len(p.kept_indices) == commanded)
    assert spin_until(executor, lambda: len(seen[3]) >= first + 3, timeout_s=20)
    assert {len(p.kept_indices) for p in seen[3][first:]} == {commanded}
    assert {len(p.kept_indices) for p in seen[2]} == {round(0.5 * 225)}
    assert uavs[2].drops.counts["delta_for_another_uav"] == 1
    # Impossible values are rejected and the UAV keeps its δ; an empty command carries δ = 0.
    # Commands carry the UAV's running epoch: one for a fixed early epoch falls outside the
    # UAV's epoch window once a slow run has let it capture 10 epochs more.
    for bad in (DeltaCommand(uav_id=3, epoch=seen[3][-1].epoch, delta=1.7), DeltaCommand(uav_id=3)):
        command.publish(bad)
        mark3 = len(seen[3])
        assert spin_until(executor, lambda m=mark3: len(seen[3]) >= m + 3, timeout_s=20)
        assert len(seen[3][-1].kept_indices) == round(0.2 * 225)
    assert uavs[3].drops.counts["delta_out_of_range"] == 2
    # A δ below the fleet's δ_min (0.1) is clamped to it, and counted.
    command.publish(DeltaCommand(uav_id=3, epoch=seen[3][-1].epoch, delta=0.05))
    mark3 = len(seen[3])
    assert spin_until(executor, lambda: len(seen[3]) >= mark3 + 3, timeout_s=20)
    assert uavs[3].drops.counts["delta_clamped"] == 1
    assert len(seen[3][-1].kept_indices) == round(0.1 * 225)


def test_a_grey_camera_uav_sends_its_tile_in_one_band(ros_context, executor):
    from pathsc_msgs.msg import SemanticPacket

    from pathsc.codecs import load_transceiver
    from pathsc.maps import panchromatic
    from uav_encoder_node.node import UavEncoderNode

    observer = _observer(ros_context, executor)
    seen: list = []
    observer.create_subscription(SemanticPacket, "/uav_1/packet", seen.append, 10)
    overrides = {"uav_id": 1, "grid_n": 2, "map_size": 750, "pacing": "rate", "rate_hz": 4.0}
    uav = UavEncoderNode(
        overrides={**overrides, "sensor": "grey"}, namespace="/uav_1", context=ros_context
    )
    executor.add_node(uav)
    assert spin_until(executor, lambda: seen, timeout_s=20)
    tile = TileGrid(750, 750, 2).split(generate_map(750, seed=0, preset="rural").image)[1]
    codec = load_transceiver("path_sc")
    packet = seen[0]
    grey = codec.encode(panchromatic(tile), 0.5, (packet.epoch, 1)).kept_indices
    colour = codec.encode(tile, 0.5, (packet.epoch, 1)).kept_indices
    assert list(packet.kept_indices) == list(grey) != list(colour)


def test_a_uav_with_obstacle_hints_sends_what_its_capture_shows_and_pays_for_it(
    ros_context, executor
):
    from pathsc_msgs.msg import SemanticPacket

    from pathsc.codecs import load_transceiver
    from pathsc.config import ConfigError, SystemConfig
    from pathsc.traversability import estimate_traversability
    from pathsc.traversability.hints import decode_hint, owned_cells, tile_obstacles
    from uav_encoder_node.node import UavEncoderNode

    observer = _observer(ros_context, executor)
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
    observer = _observer(ros_context, executor)
    executor.add_node(planner)
    maps = observer.create_publisher(ReceivedMap, "/ugv/received_map", LATEST)
    grids = _collect(observer, OccupancyGrid, "/ugv/traversability", MAP)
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

    observer = _observer(ros_context, executor)
    maps = _collect(observer, ReceivedMap, "/ugv/received_map", LATEST)
    grids = _collect(observer, OccupancyGrid, "/ugv/traversability", MAP)
    config = SystemConfig(
        codec="deit_sc", grid_n=2, map_size=750, obstacle_hints=True, timeout_s=60.0
    )
    _start(executor, ros_context, config)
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
    # ...and the hints are the original's obstacles but for a cell or two
    original = estimate_traversability(generate_map(750, seed=0).image, 10) < config.tau_min
    assert original.sum() > 100
    assert np.sum(lethal != original) <= 0.02 * original.sum()  # measured: 1 of 117 (5 alone)


def test_bad_input_is_dropped_counted_and_the_nodes_keep_working(ros_context, executor):
    import array

    from builtin_interfaces.msg import Time
    from pathsc_msgs.msg import ReceivedMap, SemanticPacket
    from sensor_msgs.msg import Image

    from channel_sim_node.node import ChannelSimNode
    from pathsc.codecs.image import ImageTransceiver
    from pathsc_ros.conversions import image_to_msg
    from pathsc_ros.names import camera_frame
    from pathsc_ros.packets import packet_to_msg
    from pathsc_ros.qos import LATEST, STREAM
    from uav_encoder_node.node import UavEncoderNode
    from ugv_decoder_node.node import UgvDecoderNode

    observer = _observer(ros_context, executor)
    maps = _collect(observer, ReceivedMap, "/ugv/received_map", LATEST)
    channel = ChannelSimNode(overrides={"grid_n": 2}, context=ros_context)
    decoder = UgvDecoderNode(
        overrides={"grid_n": 2, "map_size": 750, "timeout_s": 60.0}, context=ros_context
    )
    uav = UavEncoderNode(
        overrides={
            "uav_id": 1,
            "grid_n": 2,
            "map_size": 750,
            "map_source": "topic",
            "codec": "jpeg",
        },
        namespace="/uav_1",
        context=ros_context,
    )
    for node in (channel, decoder, uav):
        executor.add_node(node)
    uplink = observer.create_publisher(SemanticPacket, "/uav_0/packet", STREAM)
    downlink = observer.create_publisher(SemanticPacket, "/ugv/rx_packet", STREAM)
    images = observer.create_publisher(Image, "/uav_1/image", STREAM)
    assert spin_until(
        executor,
        lambda: (
            min(
                uplink.get_subscription_count(),
                downlink.get_subscription_count(),
                images.get_subscription_count(),
            )
            > 0
        ),
        timeout_s=20,
    )
    tiles = TileGrid(750, 750, 2).split(generate_map(750, seed=2).image)
    good = ImageTransceiver().encode(tiles[0]).with_channel(uav_id=0, epoch=5)

    def msg(**fields):
        return packet_to_msg(good.with_channel(**fields))

    nan_packet = packet_to_msg(
        good.with_channel(
            codec="path_sc",
            token_rows=15,
            token_cols=15,
            symbol_dim=2,
            kept_indices=np.arange(2, dtype=np.uint16),
            symbols=np.array([np.nan, 1, 1, 1], np.float32),
        )
    )
    short = packet_to_msg(
        good.with_channel(
            codec="path_sc",
            token_rows=15,
            token_cols=15,
            symbol_dim=2,
            kept_indices=np.arange(3, dtype=np.uint16),
            symbols=np.ones(4, np.float32),
        )
    )
    uplink.publish(nan_packet)
    uplink.publish(short)
    uplink.publish(msg(uav_id=2))  # not UAV 0's packet
    bad_delta = msg(delta=1.5)
    uplink.publish(bad_delta)
    downlink.publish(msg(uav_id=99))  # unknown UAV
    # Received packets whose channel fields are not a channel's: NaN SNR, infinite airtime,
    # an unknown model, and a JPEG larger than the raw tile it claims to compress.
    link = {"epoch": 9, "channel_model": "awgn", "snr_db": 12.0}
    nan_snr, endless, bogus = msg(**link), msg(**link), msg(**link)
    nan_snr.snr_db, endless.airtime_s, bogus.channel_model = float("nan"), float("inf"), "bogus"
    oversized = msg(**link, payload=bytes(good.payload) + bytes(430_000))
    for packet in (nan_snr, endless, bogus, oversized):
        downlink.publish(packet)

    def tile_msg(tile, second=1):
        return image_to_msg(tile, camera_frame(1), Time(sec=second))

    wrong_encoding = tile_msg(tiles[1])
    wrong_encoding.encoding = "16UC1"
    images.publish(wrong_encoding)
    images.publish(tile_msg(tiles[1][:100]))  # wrong size
    truncated = tile_msg(tiles[1])
    truncated.data = array.array("B", bytes(truncated.data[:1000]))
    images.publish(truncated)
    assert spin_until(
        executor,
        lambda: channel.drops.total >= 4 and uav.drops.total >= 3 and decoder.drops.total >= 5,
        timeout_s=20,
    )
    assert decoder.drops.counts["undecodable_packet"] == 4 and not maps
    assert channel.drops.counts["malformed_packet"] == 3
    assert channel.drops.counts["uav_id_mismatch"] == 1
    assert decoder.drops.counts["unknown_uav"] == 1
    assert uav.drops.counts["bad_image"] == 2 and uav.drops.counts["wrong_tile_size"] == 1
    # The pipeline still works: a good tile for UAV 1, then the rest of epoch 0 directly.
    images.publish(tile_msg(tiles[1]))
    for k in (0, 2, 3):
        downlink.publish(
            packet_to_msg(
                ImageTransceiver()
                .encode(tiles[k])
                .with_channel(uav_id=k, epoch=0, channel_model="awgn")
            )
        )
    # 1.6 s on an idle machine (UAV 1's tile crosses the LDPC link in about 1 s of one core);
    # a fresh-clone run with the other worker loaded took over 20 s
    assert spin_until(executor, lambda: len(maps) == 1, timeout_s=60)
    assert maps[0].epoch == 0 and all(maps[0].tile_received)
    # Late and duplicate packets of a published epoch are stale: dropped and counted.
    downlink.publish(packet_to_msg(good.with_channel(uav_id=3, epoch=0, channel_model="awgn")))
    images.publish(tile_msg(tiles[1]))  # the capture of second 1 again
    assert spin_until(
        executor,
        lambda: (
            decoder.drops.counts["stale_epoch"] >= 1 and uav.drops.counts["duplicate_tile"] >= 1
        ),
        timeout_s=20,
    )
    # A frame id is a frame, never an epoch: the next capture is epoch 1, whatever it says.
    sent = _collect(observer, SemanticPacket, "/uav_1/packet")
    forged_frame = tile_msg(tiles[1], second=2)
    forged_frame.header.frame_id = "pathsc_epoch_99999999999"
    images.publish(forged_frame)
    assert spin_until(executor, lambda: sent, timeout_s=20)
    assert [p.epoch for p in sent] == [1]


def test_a_killed_uav_leaves_its_tile_unknown_and_rejoins(ros_context, executor):
    from pathsc_msgs.msg import PlanStats

    from pathsc.config import SystemConfig
    from pathsc_ros.qos import LATEST
    from uav_encoder_node.node import UavEncoderNode
    from ugv_decoder_node.node import UgvDecoderNode

    observer = _observer(ros_context, executor)
    stats = _collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    params = SystemConfig(
        codec="jpeg", timeout_s=6.0, digital_link="capacity_bound", epoch_timeout_s=9.0
    )
    nodes = _start(executor, ros_context, params)
    # The control: the whole fleet plans before the kill. Not necessarily from epoch 0: under
    # load a fresh-clone CI run saw UAVs 8-15's epoch-0 packets reach the decoder only after its 6 s
    # timeout, dropped then as a stale epoch.
    assert spin_until(
        executor, lambda: bool(stats) and stats[-1].tiles_received == 16, timeout_s=60
    ), [s.tiles_received for s in stats]
    victim = next(n for n in nodes if n.get_namespace() == "/uav_5")
    decoder = next(n for n in nodes if isinstance(n, UgvDecoderNode))
    timeouts_before = decoder.diagnostics_values()["maps_timed_out"]
    executor.remove_node(victim)
    victim.destroy_node()
    assert spin_until(executor, lambda: stats[-1].tiles_missing == 1, timeout_s=30)
    first_without = len(stats) - 1
    # The dead UAV costs one decoder timeout (6 s), not one per epoch, as the decoder counts
    # them: a bound of 4 s on the time between maps failed on a loaded machine (5.4, 3.8 and
    # 4.0 s), where epochs are slow with or without a timeout.
    assert spin_until(executor, lambda: len(stats) >= first_without + 4, timeout_s=40)
    later = stats[first_without : first_without + 4]
    assert all(s.tiles_missing == 1 for s in later)
    diagnostics = decoder.diagnostics_values()  # what /diagnostics says
    assert diagnostics["maps_timed_out"] - timeouts_before == 1
    assert diagnostics["absent_uavs"] == [5]
    planned_without = stats[-1].epoch
    assert stats[-1].tiles_received == 15 and stats[-1].path_length > 0
    revived = UavEncoderNode(
        overrides=params.node_parameters("uav", uav_id=5), namespace="/uav_5", context=ros_context
    )
    executor.add_node(revived)
    assert spin_until(
        executor,
        lambda: stats[-1].tiles_received == 16 and stats[-1].epoch > planned_without,
        timeout_s=30,
    )
    assert revived.epoch > planned_without  # it rejoined the running epoch count


def test_forged_epochs_are_dropped_counted_and_planning_goes_on(ros_context, executor):
    """Each message that used to stall planning for good (issue 16): a packet, a command and a
    map of epoch 2³² − 1, and of one million ahead, injected into a running system."""
    from pathsc_msgs.msg import DeltaCommand, PlanStats, ReceivedMap, SemanticPacket

    from pathsc.codecs.image import ImageTransceiver
    from pathsc.config import SystemConfig
    from pathsc_ros.packets import packet_to_msg
    from pathsc_ros.qos import LATCHED, LATEST, STREAM
    from uav_encoder_node.node import UavEncoderNode
    from ugv_decoder_node.node import UgvDecoderNode
    from ugv_planner_node.node import UgvPlannerNode

    observer = _observer(ros_context, executor)
    stats = _collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    maps = _collect(observer, ReceivedMap, "/ugv/received_map", LATEST)
    params = SystemConfig(
        grid_n=2, map_size=750, codec="jpeg", digital_link="capacity_bound", timeout_s=20.0
    )
    nodes = _start(executor, ros_context, params)
    decoder = next(n for n in nodes if isinstance(n, UgvDecoderNode))
    planner = next(n for n in nodes if isinstance(n, UgvPlannerNode))
    uav0 = next(n for n in nodes if isinstance(n, UavEncoderNode) and n.uav_id == 0)
    uplink = observer.create_publisher(SemanticPacket, "/uav_1/packet", STREAM)
    downlink = observer.create_publisher(SemanticPacket, "/ugv/rx_packet", STREAM)
    command = observer.create_publisher(DeltaCommand, "/uav_0/delta", LATCHED)
    fake_maps = observer.create_publisher(ReceivedMap, "/ugv/received_map", LATEST)
    assert spin_until(executor, lambda: len(stats) >= 2 and maps, timeout_s=60)
    tile = TileGrid(750, 750, 2).split(generate_map(750, seed=3).image)[1]
    packet = ImageTransceiver().encode(tile).with_channel(uav_id=1, channel_model="awgn")
    before = stats[-1].epoch
    for epoch, cause in (
        (2**32 - 1, "epoch_out_of_range"),
        (before + 10**6, "epoch_outside_window"),
    ):
        uplink.publish(packet_to_msg(packet.with_channel(epoch=epoch)))
        downlink.publish(packet_to_msg(packet.with_channel(epoch=epoch)))
        command.publish(DeltaCommand(uav_id=0, epoch=epoch, delta=0.3))
        forged = maps[-1]
        forged.epoch = epoch
        fake_maps.publish(forged)
        # The latched topics keep one sample: let it arrive before the next replaces it.
        assert spin_until(
            executor, lambda c=cause: uav0.drops.counts[c] and planner.drops.counts[c], 10
        )
    assert spin_until(executor, lambda: len(stats) >= 2 and stats[-1].epoch >= before + 4, 30)
    after = [s for s in stats if s.epoch > before]
    # Planning went on epoch by epoch, every map complete: not one epoch was lost.
    assert [s.epoch for s in after[:4]] == list(range(before + 1, before + 5))
    assert all(s.tiles_missing == 0 for s in after)
    assert decoder.drops.counts["epoch_out_of_range"] == 1  # the channel stopped the other
    assert decoder.drops.counts["epoch_outside_window"] == 2  # in range: the channel passes it
    assert planner.drops.counts["epoch_out_of_range"] == 1
    assert planner.drops.counts["epoch_outside_window"] == 1
    assert uav0.drops.counts["epoch_out_of_range"] == 1
    assert uav0.drops.counts["epoch_outside_window"] == 1
    channel = next(n for n in nodes if n.get_name() == "channel_sim")
    assert channel.drops.counts["epoch_out_of_range"] == 1


def test_the_decoder_keeps_every_packet_of_a_fleet_that_ran_ahead(ros_context, executor):
    """Four epochs of 16 UAVs queued at once, as when a loaded machine stalls the executor and
    the UAVs' epoch timeouts send the next epochs meanwhile (the 16-UAV loop test once saw
    epoch 0 arrive with 6 tiles this way). The channel forwards one packet per UAV per wait of
    the executor and the decoder takes one, so its queue must hold the fleet's backlog: at the
    32 of STREAM, epoch 0's packets were overwritten before the decoder read them."""
    from pathsc_msgs.msg import ReceivedMap, SemanticPacket
    from rclpy.qos import QoSProfile

    from pathsc.codecs.image import ImageTransceiver
    from pathsc.config import SystemConfig
    from pathsc_apps.system.roles import system_nodes
    from pathsc_ros.packets import packet_to_msg
    from pathsc_ros.qos import STREAM

    observer = _observer(ros_context, executor)
    maps = _collect(observer, ReceivedMap, "/ugv/received_map", QoSProfile(depth=100))
    params = SystemConfig(map_size=600, codec="jpeg", digital_link="capacity_bound", timeout_s=60.0)
    specs = [
        s for s in system_nodes(params) if s.module in ("channel_sim_node", "ugv_decoder_node")
    ]
    nodes = _start(executor, ros_context, params, specs)
    channel = next(n for n in nodes if n.get_name() == "channel_sim")
    uplinks = [
        observer.create_publisher(SemanticPacket, f"/uav_{k}/packet", STREAM) for k in range(16)
    ]
    assert spin_until(executor, lambda: all(u.get_subscription_count() for u in uplinks), 30)
    tiles = TileGrid(600, 600, 4).split(generate_map(600, seed=5).image)
    packets = [
        ImageTransceiver().encode(tile).with_channel(uav_id=k, channel_model="awgn")
        for k, tile in enumerate(tiles)
    ]
    for epoch in range(4):
        for k, packet in enumerate(packets):
            uplinks[k].publish(packet_to_msg(packet.with_channel(epoch=epoch)))
    assert spin_until(executor, lambda: len(maps) >= 4, timeout_s=60), [m.epoch for m in maps]
    assert channel.forwarded == 64
    assert [(m.epoch, sum(m.tile_received)) for m in maps] == [(e, 16) for e in range(4)]


def _run_system(*flags: str, max_seconds: float = 150) -> list[str]:
    """run_system with JPEG over an ideal code, which never fails on AWGN: every tile of
    every epoch must arrive unless a node is missing."""
    common = ["--codec", "jpeg", "--digital-link", "capacity_bound"]
    return [
        str(ROOT / "scripts" / "run_system"),
        *common,
        "--max-seconds",
        str(max_seconds),
        *flags,
    ]


# What the launcher's signal and restart handling is tested on: 4 UAVs (of the usual 375 px
# tiles) and the UGV's 3 nodes, 7 processes. Starting 19 node processes was most of these
# tests' time and CPU; the whole 19-process system has a test of its own.
SMALL_FLEET = ("--grid-n", "2", "--map-size", "750")
SMALL_FLEET_NODES = 4 + 3


def _launcher_env() -> dict[str, str]:
    """The launcher claims a free domain of its own."""
    return {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}


def _no_leftovers(before: set[str]) -> None:
    leftovers = subprocess.run(
        ["pgrep", "-f", "uav_encoder_node --ros-args"], capture_output=True, text=True
    )
    assert leftovers.stdout.strip() == ""
    # Files other tests' live participants hold are theirs; nothing of ours may be left over.
    from pathsc_apps.system.launcher import shm_files_in_use

    in_use = shm_files_in_use()
    leftover = [
        p
        for p in Path("/dev/shm").glob("fastrtps_*")
        if p.name not in before and str(p) not in in_use and "port" not in p.name
    ]
    assert leftover == []


def test_run_system_single_process_runs_its_epochs_and_cleans_up(exclusive_launcher):
    before = {p.name for p in Path("/dev/shm").glob("*fastrtps*")}
    result = subprocess.run(
        _run_system("--single-process", "--epochs", "5"),
        capture_output=True,
        text=True,
        timeout=200,
        env=_launcher_env(),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "single process" in result.stderr
    # Every node is built before the executor spins; a loaded machine may still time out
    # epoch 0 on a UAV whose first encode ran late.
    planned = _epochs(result.stderr.splitlines())
    assert sorted(planned) == [0, 1, 2, 3, 4], planned
    first = min((e for e, tiles in planned.items() if tiles == 16), default=99)
    assert first <= 2 and all(planned[e] == 16 for e in range(first, 5)), planned
    assert "exited with code" not in result.stderr
    _no_leftovers(before)


def test_run_system_one_process_per_node_closes_the_loop_and_cleans_up(exclusive_launcher):
    """19 processes, each loading torch: UAVs that are still loading join at the running
    epoch (on a loaded machine they trickled in over many epochs), so the test waits for the
    first epoch with all 16 tiles; every later epoch has all of them, and no node exits."""
    before = {p.name for p in Path("/dev/shm").glob("*fastrtps*")}
    running = _Launcher()

    def complete_and_two_more() -> bool:
        planned = _epochs(running.lines)
        complete = [e for e, tiles in planned.items() if tiles == 16]
        return bool(complete) and max(planned) >= min(complete) + 2

    try:
        assert running.wait_for(complete_and_two_more, 150), "".join(running.lines[-20:])
    finally:
        running.stop(signal.SIGINT)
    assert running.process.returncode == 0, "".join(running.lines[-20:])
    assert any("one process per node" in line for line in running.lines)
    planned = _epochs(running.lines)
    first = min(e for e, tiles in planned.items() if tiles == 16)
    assert all(tiles == 16 for e, tiles in planned.items() if e >= first), planned
    assert not any("exited with code" in line for line in running.lines)
    _no_leftovers(before)


class _Launcher:
    """``scripts/run_system`` in the background, its stderr collected line by line."""

    def __init__(self, *flags: str, max_seconds: float = 150) -> None:
        self.process = subprocess.Popen(
            _run_system(*flags, max_seconds=max_seconds),
            stderr=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            text=True,
            env=_launcher_env(),
        )
        self.lines: list[str] = []
        self.reader = threading.Thread(
            target=lambda: self.lines.extend(self.process.stderr), daemon=True
        )
        self.reader.start()

    def wait_for(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.process.poll() is None:
            if predicate():
                return True
            time.sleep(0.1)
        return predicate()

    def wait_for_a_plan(self) -> None:
        assert self.wait_for(lambda: bool(_epochs(self.lines)), 150), "".join(self.lines[-20:])

    def stop(self, stop_signal: int) -> None:
        if self.process.poll() is None:
            self.process.send_signal(stop_signal)
        try:
            self.process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=30)
            self.reader.join(timeout=5)
            raise AssertionError(
                "the launcher did not stop within 60 s; its last lines:\n"
                + "".join(self.lines[-30:])
            ) from None
        self.reader.join(timeout=5)


def _node_processes() -> list[str]:
    """PIDs of node processes any launcher started (python -m <package>_node --ros-args)."""
    found = subprocess.run(["pgrep", "-f", "_node --ros-args"], capture_output=True, text=True)
    return found.stdout.split()


@pytest.mark.parametrize("stop_signal", [signal.SIGHUP, signal.SIGTERM], ids=["hup", "term"])
def test_a_signal_to_the_launcher_stops_every_node_and_cleans_up(exclusive_launcher, stop_signal):
    """SIGHUP is what closing the terminal sends; SIGTERM what a process manager sends."""
    running = _Launcher(*SMALL_FLEET)
    try:
        running.wait_for_a_plan()
        assert len(_node_processes()) == SMALL_FLEET_NODES  # the control: they are running
    finally:
        running.stop(stop_signal)
    assert running.process.returncode == 0, "".join(running.lines[-20:])
    assert any("[run_system] stopped in" in line and "removed" in line for line in running.lines)
    assert _node_processes() == []


def test_sigkill_of_the_launcher_leaves_no_node_running_within_2_s(exclusive_launcher):
    running = _Launcher(*SMALL_FLEET)
    try:
        running.wait_for_a_plan()
        assert len(_node_processes()) == SMALL_FLEET_NODES
        running.process.kill()  # no handler runs: only the kernel's parent-death signal
        deadline = time.monotonic() + 2.0
        while _node_processes() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _node_processes() == []
    finally:
        running.stop(signal.SIGKILL)
        for pid in _node_processes():  # never leave a stray node to later tests
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(pid), signal.SIGKILL)


def _inode(path: Path) -> int | None:
    try:
        return path.stat().st_ino
    except FileNotFoundError:
        return None


def test_the_next_run_reclaims_the_segments_of_a_killed_single_process_run(exclusive_launcher):
    from pathsc_apps.system.launcher import shm_files_in_use, shm_files_of

    running = _Launcher("--single-process")
    running.wait_for_a_plan()
    # The killed run's own files, by what its one process held. Not "new since the start":
    # the other worker's participants come and go meanwhile, and a file of theirs idle at the
    # kill can be in use again, and rightly kept, when the next run looks (the likely cause
    # of a fresh-clone CI failure).
    held = {Path(p) for p in shm_files_of(running.process.pid) if "fastrtps" in p}
    running.stop(signal.SIGKILL)  # no clean-up at all
    in_use = shm_files_in_use()
    # By inode: the next run, likely on the same domain, makes its port files under the
    # names it reclaimed.
    inodes = {p: _inode(p) for p in held if str(p) not in in_use}
    left = {p: inode for p, inode in inodes.items() if inode is not None}
    assert left, "the killed run left no segment behind: nothing to reclaim"
    for path in left:  # as if the crash were a minute old
        os.utime(path, (time.time() - 60, time.time() - 60))
    result = subprocess.run(
        _run_system("--single-process", "--epochs", "1"),
        capture_output=True,
        text=True,
        timeout=200,
        env=_launcher_env(),
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "reclaimed" in result.stderr
    kept = [p for p, inode in left.items() if _inode(p) == inode]
    assert kept == [], f"{len(kept)} of the killed run's {len(left)} files were kept"


def _epochs(lines: list[str]) -> dict[int, int]:
    """{epoch: tiles received} from run_system's progress lines."""
    found = (re.search(r"\] epoch (\d+): (\d+) tiles", line) for line in lines)
    return {int(m.group(1)): int(m.group(2)) for m in found if m}


def test_run_system_restarts_a_killed_uav_and_it_rejoins_the_loop(exclusive_launcher):
    """kill -9 of one UAV process under --restart: the launcher says so, starts it again, and
    a later epoch has all 4 tiles again (the new process rejoined the running epochs)."""
    running = _Launcher(*SMALL_FLEET, "--restart", "--timeout-s", "1.0", max_seconds=240)
    lines, wait_for = running.lines, running.wait_for
    try:
        # Epoch 0 may miss a UAV still loading torch: wait for the first complete map.
        assert wait_for(lambda: 4 in _epochs(lines).values(), 150), "".join(lines[-20:])
        victim = subprocess.run(
            ["pgrep", "-f", "uav_encoder_node --ros-args -r __ns:=/uav_2 "],
            capture_output=True,
            text=True,
        ).stdout.split()
        assert len(victim) == 1, victim
        os.kill(int(victim[0]), signal.SIGKILL)
        assert wait_for(lambda: any("restarting uav_2 (restart 1)" in ln for ln in lines), 30)
        restarted_at = next(i for i, ln in enumerate(lines) if "restarting uav_2" in ln)
        planned_before = max(_epochs(lines[:restarted_at]))
        # An epoch two past the last one reported before the restart cannot have been sent
        # by the killed process: all 4 tiles in it mean the new uav_2 rejoined.
        assert wait_for(
            lambda: any(
                epoch >= planned_before + 2 and tiles == 4
                for epoch, tiles in _epochs(lines[restarted_at + 1 :]).items()
            ),
            60,
        ), "".join(lines[-20:])
        assert 3 in _epochs(lines).values()  # the kill did cost its tile for a while
        assert any("node uav_2 exited with code -9" in line for line in lines)
    finally:
        running.stop(signal.SIGINT)
    assert running.process.returncode == 0, "".join(lines[-30:])


def _topic_fed_system(ros_context, executor) -> tuple[list, list]:
    """A whole system whose UAVs take their tiles from uav_<k>/image (JPEG over an ideal code,
    so every tile arrives); returns the PlanStats it publishes, as they come, and the UAV
    nodes in the order of their index."""
    from pathsc_msgs.msg import PlanStats

    from pathsc.config import SystemConfig
    from pathsc_ros.qos import LATEST

    observer = _observer(ros_context, executor)
    stats = _collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    nodes = _start(
        executor,
        ros_context,
        SystemConfig(
            codec="jpeg", map_source="topic", timeout_s=30.0, digital_link="capacity_bound"
        ),
    )
    uavs = sorted((n for n in nodes if hasattr(n, "change_watch")), key=lambda n: n.uav_id)
    assert [n.uav_id for n in uavs] == list(range(16))
    return stats, uavs


def _replay(bag: Path, *flags: str) -> subprocess.Popen:
    return subprocess.Popen(
        [str(ROOT / "scripts" / "replay_bag"), str(bag), *flags],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ),
    )


def test_bag_replay_drives_the_system_end_to_end(ros_context, executor, tmp_path):
    from pathsc.maps.changes import changing_scenes
    from pathsc_ros.bags import BagError, read_bag, write_tile_bag

    base = generate_map(1500, seed=4).image
    bag = tmp_path / "tiles"
    scenes = changing_scenes(base, 2, 4)
    assert write_tile_bag(bag, scenes, storage="mcap") == 32
    stats, uavs = _topic_fed_system(ros_context, executor)
    replay = _replay(bag, "--as-fast-as-consumed")
    try:
        assert spin_until(executor, lambda: len(stats) >= 2, timeout_s=120)
    finally:
        out, err = replay.communicate(timeout=60)
    assert replay.returncode == 0, err
    assert "published 32 messages" in out and "32 to a matched subscriber, all acknowledged" in out
    assert [s.epoch for s in stats[:2]] == [0, 1] and stats[1].tiles_received == 16
    # Each UAV whose tile changed between the two scenes refreshed it, and no other did.
    grid = TileGrid(1500, 1500)
    moved = [not np.array_equal(a, b) for a, b in zip(*map(grid.split, scenes), strict=True)]
    assert any(moved) and [u.change_watch.refreshes for u in uavs] == [int(m) for m in moved]

    # The same bag again: its tiles are the next captures, epochs 2 and 3, not stale ones.
    again = _replay(bag, "--as-fast-as-consumed")
    try:
        assert spin_until(executor, lambda: len(stats) >= 4, timeout_s=120)
    finally:
        out, err = again.communicate(timeout=60)
    assert again.returncode == 0, err
    assert [(s.epoch, s.tiles_received) for s in stats[2:4]] == [(2, 16), (3, 16)]
    assert "consumed: the planner reported 2 epochs (2-3) while the replay ran" in out

    # One flipped byte in the first chunk: its tiles are skipped and counted, and a lost tile
    # is a failed replay.
    (bag_file,) = bag.glob("*.mcap")
    raw = bytearray(bag_file.read_bytes())
    raw[raw.index(b"\x06", 8) + 5000] ^= 0x01
    flipped = tmp_path / "flipped"
    flipped.mkdir()
    (flipped / "metadata.yaml").write_text((bag / "metadata.yaml").read_text())
    (flipped / bag_file.name).write_bytes(raw)
    damaged = _replay(flipped, "--rate", "20")
    out, err = damaged.communicate(timeout=120)
    assert damaged.returncode == 1, err
    skipped = int(re.search(r"skipped (\d+) corrupt ones \(1 bad chunks\)", out).group(1))
    assert 0 < skipped < 32 and f"messages lost: {skipped} corrupt in the bag" in err

    # A truncated bag is a clear error, not a crash.
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text((bag / "metadata.yaml").read_text())
    (broken / bag_file.name).write_bytes(bag_file.read_bytes()[: bag_file.stat().st_size // 3])
    bad = subprocess.run(
        [str(ROOT / "scripts" / "replay_bag"), str(broken)],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ),
    )
    assert bad.returncode == 2 and "unreadable or truncated" in bad.stderr
    with pytest.raises(BagError, match=rf"bag {broken} is unreadable or truncated: "):
        list(read_bag(broken))
    with pytest.raises(BagError, match=rf"bag {tmp_path / 'absent'} not found"):
        list(read_bag(tmp_path / "absent"))


def test_a_looped_replay_feeds_epoch_after_epoch_and_says_what_was_consumed(
    ros_context, executor, tmp_path
):
    """--loop replays a one-epoch bag again and again: each pass is the UAVs' next capture,
    so the planner plans one complete epoch per pass; SIGINT stops it with its summary."""
    from pathsc_ros.bags import write_tile_bag

    bag = tmp_path / "one_epoch"
    write_tile_bag(bag, [generate_map(1500, seed=5).image])
    stats, uavs = _topic_fed_system(ros_context, executor)
    replay = _replay(bag, "--loop", "--as-fast-as-consumed")
    try:
        assert spin_until(executor, lambda: len(stats) >= 4, timeout_s=120)
    finally:
        replay.send_signal(signal.SIGINT)
        out, err = replay.communicate(timeout=60)
    assert "Traceback" not in err
    assert [(s.epoch, s.tiles_received) for s in stats[:4]] == [(e, 16) for e in range(4)]
    assert not any(u.change_watch.refreshes for u in uavs)  # the same scene every pass
    # Each pass after the first waits for the planner's report on the pass before it, so the
    # replay has seen every epoch's report but, at most, the last one's: SIGINT can land while
    # that one is in flight (the test saw it first).
    passes = int(re.search(r"published (\d+) messages", out).group(1)) // 16
    consumed = re.search(r"the planner reported (\d+) epochs \((\d+)-", out)
    assert passes >= 4 and consumed and consumed.group(2) == "0", out
    assert passes - 1 <= int(consumed.group(1)) <= passes, out


def test_tile_bags_in_both_storages_and_recorded_custom_messages(ros_context, executor, tmp_path):
    from pathsc_msgs.msg import PlanStats
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    from pathsc_ros.bags import Recorder, read_bag, write_tile_bag
    from pathsc_ros.qos import LATEST

    image = generate_map(600, seed=1).image
    for storage in ("mcap", "sqlite3"):
        path = tmp_path / storage
        write_tile_bag(path, [image], grid_n=2, storage=storage)
        messages = list(read_bag(path))
        assert len(messages) == 4 and {m.topic for m in messages} == {
            f"/uav_{k}/image" for k in range(4)
        }
    observer = _observer(ros_context, executor)
    recorder = Recorder(
        observer, tmp_path / "recorded", {"/ugv/plan_stats": "pathsc_msgs/msg/PlanStats"}
    )
    publisher = observer.create_publisher(PlanStats, "/ugv/plan_stats", LATEST)
    assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, timeout_s=20)
    publisher.publish(PlanStats(epoch=7, path_weight=3.5))
    assert spin_until(executor, lambda: recorder.count == 1, timeout_s=20)
    recorder.close()
    with Reader(tmp_path / "recorded") as reader:
        (connection,) = reader.connections
        assert "float64 path_weight" in connection.msgdef.data  # definition embedded
    (message,) = list(read_bag(tmp_path / "recorded"))
    assert deserialize_message(message.data, PlanStats).epoch == 7


def test_a_recording_keeps_type_hashes_and_qos_and_a_replay_latches_again(
    ros_context, executor, tmp_path
):
    """The bag stores the type hashes and offered QoS the live publishers have (rclpy's own
    graph is the oracle), and replay_bag offers the recorded QoS: TRANSIENT_LOCAL subscribers,
    which a VOLATILE replay publisher would not match, get the grid and the command."""
    from nav_msgs.msg import OccupancyGrid
    from pathsc_msgs.msg import DeltaCommand, PlanStats
    from rclpy.qos import DurabilityPolicy

    from pathsc_ros.bags import SYSTEM_TOPICS, UAV_TOPICS, Recorder, offered_profiles
    from pathsc_ros.qos import LATCHED, LATEST, MAP

    observer = _observer(ros_context, executor)
    sent = {
        "/ugv/traversability": (OccupancyGrid, MAP, OccupancyGrid()),
        "/ugv/plan_stats": (PlanStats, LATEST, PlanStats(epoch=4)),
        "/uav_2/delta": (DeltaCommand, LATCHED, DeltaCommand(uav_id=2, epoch=4, delta=0.3)),
    }
    types = {**SYSTEM_TOPICS, "/uav_2/delta": UAV_TOPICS["delta"]}
    bag = tmp_path / "recorded"
    recorder = Recorder(observer, bag, {topic: types[topic] for topic in sent})
    publishers = {t: observer.create_publisher(cls, t, qos) for t, (cls, qos, _) in sent.items()}
    assert spin_until(
        executor, lambda: all(p.get_subscription_count() for p in publishers.values()), 20
    )
    live = {t: observer.get_publishers_info_by_topic(t)[0] for t in sent}
    for topic, (_, _, msg) in sent.items():
        publishers[topic].publish(msg)
    assert spin_until(executor, lambda: recorder.count == 3, timeout_s=20)
    recorder.close()
    for publisher in publishers.values():
        observer.destroy_publisher(publisher)

    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    hashes = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
        for t in info["topics_with_message_count"]
    }
    assert hashes == {t: str(live[t].topic_type_hash) for t in sent}
    stored = offered_profiles(bag)
    for topic in sent:  # discovery carries no history depth: the policies it does carry
        assert (stored[topic].durability, stored[topic].reliability) == (
            live[topic].qos_profile.durability,
            live[topic].qos_profile.reliability,
        ), topic
    assert stored["/ugv/traversability"].durability == DurabilityPolicy.TRANSIENT_LOCAL

    received = {t: _collect(observer, cls, t, qos) for t, (cls, qos, _) in sent.items()}
    replay = _replay(bag)
    try:
        assert spin_until(executor, lambda: all(received.values()), timeout_s=60)
    finally:
        out, err = replay.communicate(timeout=60)
    assert replay.returncode == 0, err
    assert received["/uav_2/delta"][0].delta == pytest.approx(0.3)
    assert "3 to a matched subscriber, all acknowledged" in out


def test_the_demo_runs_and_writes_its_picture_and_bag(tmp_path):
    if not HAVE_PATH_SC:
        pytest.skip("no shipped Path-SC checkpoint")
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    result = subprocess.run(
        # A long decoder timeout: on a loaded machine (the other test worker running a
        # system of its own) a 2 s one published maps with 2 of 16 tiles; every tile of the
        # demo's analog link arrives, so the layers can be compared on the whole map.
        [
            str(ROOT / "scripts" / "demo"),
            *("--epochs", "2", "--timeout-s", "30", "--out", str(tmp_path)),
        ],
        capture_output=True,
        text=True,
        timeout=200,
        env=env,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    assert "δ_k per UAV" in result.stdout
    # The bag holds every planned epoch's PlanStats (the last used to be missing), and the
    # diagnostics, with checksums that hold.
    from pathsc_msgs.msg import PlanStats
    from rclpy.serialization import deserialize_message

    from pathsc_ros.bags import BagReport, read_bag

    report = BagReport()
    messages = list(read_bag(tmp_path / "demo_bag", report=report))
    epochs = [
        deserialize_message(m.data, PlanStats).epoch
        for m in messages
        if m.topic == "/ugv/plan_stats"
    ]
    assert epochs == [0, 1] and report.checksummed and report.corrupt_messages == 0
    assert any(m.topic == "/diagnostics" for m in messages)
    _check_the_bag_layers_line_up(tmp_path / "demo_bag")
    picture = tmp_path / "layers.png"
    drawn = subprocess.run(
        [str(ROOT / "scripts" / "render_bag"), str(tmp_path / "demo_bag"), str(picture)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert drawn.returncode == 0, drawn.stderr
    assert picture.stat().st_size > 10_000


def _check_the_bag_layers_line_up(bag: Path) -> None:
    """Read with Foxglove's MCAP reader and ROS 2 decoder: the grid of an epoch is the
    traversability of that epoch's received map under REP 103 (grid row 0 = the photo's
    bottom row), not under the photo's own row order, and the path runs through free cells
    of the grid, one neighbouring cell at a time."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from pathsc.traversability import estimate_traversability

    layers: dict[str, dict[int, object]] = {"/ugv/map": {}, "/ugv/traversability": {}}
    paths: dict[int, object] = {}
    (file,) = bag.glob("*.mcap")
    with file.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(
            topics=["/ugv/map", "/ugv/traversability", "/ugv/path"]
        ):
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            (paths if channel.topic == "/ugv/path" else layers[channel.topic])[stamp] = msg
    common = sorted(set(layers["/ugv/map"]) & set(layers["/ugv/traversability"]) & set(paths))
    assert len(common) == 2  # both epochs of the demo, each with its map, grid and path
    for stamp in common:
        image_msg, grid, path = (
            layers["/ugv/map"][stamp],
            layers["/ugv/traversability"][stamp],
            paths[stamp],
        )
        image = np.frombuffer(bytes(image_msg.data), np.uint8).reshape(
            image_msg.height, image_msg.width, 3
        )
        values = np.asarray(grid.data, dtype=np.int16).reshape(grid.info.height, grid.info.width)
        assert grid.header.frame_id == path.header.frame_id == image_msg.header.frame_id == "map"
        assert grid.info.resolution == pytest.approx(10 * 0.25)  # cell_px x metres_per_pixel
        tau = estimate_traversability(image, 10)  # row 0 = the photo's top (north)
        expected = np.where(tau < 0.1, 100, np.round(99 * (1 - np.clip(tau, 0, 1)) / 0.9))
        north_up = values[::-1]  # REP 103: grid row 0 is the south edge
        assert (north_up >= 0).all()  # every tile arrived: no unknown (−1) cell
        agree = np.mean(north_up == expected)
        mirrored = np.mean(values == expected)  # read in the photo's row order
        assert agree == 1.0 and mirrored < 0.5, (agree, mirrored)
        cells = [
            (
                int((p.pose.position.y - grid.info.origin.position.y) // grid.info.resolution),
                int((p.pose.position.x - grid.info.origin.position.x) // grid.info.resolution),
            )
            for p in path.poses
        ]  # (row from the south, column)
        assert len(cells) > 10 and all(values[r, c] < 100 for r, c in cells)
        steps = np.abs(np.diff(np.array(cells), axis=0))
        assert steps.max() == 1


def test_the_channel_sends_an_epochs_packets_together_as_it_would_one_by_one(ros_context, executor):
    """One per UAV in: they cross at once, in one batch; an epoch that stays short crosses
    when its window ends. Either way each packet gets what it would get alone."""
    from pathsc_msgs.msg import SemanticPacket

    from channel_sim_node.node import ChannelSimNode
    from pathsc.codecs.base import Packet
    from pathsc_ros.packets import packet_from_msg, packet_to_msg
    from pathsc_ros.qos import STREAM

    observer = _observer(ros_context, executor)
    received = _collect(observer, SemanticPacket, "/ugv/rx_packet")
    # A long window, so that a loaded machine's slow delivery cannot split the batch.
    channel = ChannelSimNode(overrides={"grid_n": 2, "batch_window_s": 2.0}, context=ros_context)
    executor.add_node(channel)
    uplinks = [
        observer.create_publisher(SemanticPacket, f"/uav_{k}/packet", STREAM) for k in range(4)
    ]
    assert spin_until(executor, lambda: all(u.get_subscription_count() for u in uplinks), 20)
    rng = np.random.default_rng(4)

    def packet(uav: int, epoch: int) -> Packet:
        kept = 40 + 10 * uav
        return Packet(
            codec="path_sc",
            delta=kept / 225,
            tile_height=375,
            tile_width=375,
            token_rows=15,
            token_cols=15,
            kept_indices=np.sort(rng.choice(225, kept, replace=False)).astype(np.uint16),
            symbol_dim=32,
            symbols=rng.standard_normal(kept * 32).astype(np.float32),
            uav_id=uav,
            epoch=epoch,
        )

    sent = [packet(k, 0) for k in range(4)] + [packet(k, 1) for k in range(3)]
    for p in sent[:4]:
        uplinks[p.uav_id].publish(packet_to_msg(p))
    assert spin_until(executor, lambda: len(received) == 4, timeout_s=30)
    assert channel.batches == 1  # all four in: one batch, at once
    started = time.monotonic()
    for p in sent[4:]:
        uplinks[p.uav_id].publish(packet_to_msg(p))
    assert spin_until(executor, lambda: len(received) == 7, timeout_s=30)
    assert channel.batches == 2 and time.monotonic() - started >= 1.9  # the window ran out
    alone = {(p.epoch, p.uav_id): channel.uplink.send(p) for p in sent}
    for msg in received:
        got = packet_from_msg(msg)
        expected = alone[(got.epoch, got.uav_id)]
        assert (got.erased, got.channel_uses, got.mcs) == (
            expected.erased,
            expected.channel_uses,
            expected.mcs,
        )
        assert np.array_equal(got.symbols, expected.symbols)
    assert sorted((m.epoch, m.uav_id) for m in received) == sorted(alone)


def test_a_starved_node_reports_error_and_recovers_when_input_arrives(ros_context, executor):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from pathsc_msgs.msg import SemanticPacket

    from channel_sim_node.node import ChannelSimNode
    from pathsc.codecs.image import ImageTransceiver
    from pathsc_ros.packets import packet_to_msg
    from pathsc_ros.qos import STREAM

    observer = _observer(ros_context, executor)
    levels: list[bytes] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        levels.extend(s.level for s in msg.status if s.name == "/channel_sim")

    observer.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    # Over the ideal code: the LDPC link's first packet (Sionna warming up) took seconds on a
    # loaded machine, with no heartbeat meanwhile, and this test is about the heartbeat.
    channel = ChannelSimNode(
        overrides={"grid_n": 2, "starvation_s": 1.5, "digital_link": "capacity_bound"},
        context=ros_context,
    )
    executor.add_node(channel)
    uplink = observer.create_publisher(SemanticPacket, "/uav_0/packet", STREAM)
    assert spin_until(executor, lambda: DiagnosticStatus.ERROR in levels, timeout_s=10)
    assert levels[0] != DiagnosticStatus.ERROR  # the control: not starved at the start
    tile = np.zeros((375, 375, 3), np.uint8)
    packet = ImageTransceiver().encode(tile).with_channel(uav_id=0, epoch=0)
    seen = len(levels)
    assert spin_until(
        executor,
        lambda: (uplink.publish(packet_to_msg(packet)), channel.forwarded > 0)[1],
        timeout_s=10,
    )
    # Starved until then, so an OK heartbeat now is the recovery (it starves anew 1.5 s on).
    assert spin_until(executor, lambda: DiagnosticStatus.OK in levels[seen:], timeout_s=5)


def _mapped_shm_modes() -> dict[str, int]:
    maps = Path("/proc/self/maps").read_text().splitlines()
    names = {line.split()[-1] for line in maps if "/dev/shm/fastrtps" in line}
    return {name: Path(name).stat().st_mode & 0o777 for name in names if Path(name).exists()}


def test_shared_memory_is_readable_by_its_own_user_only(ros_context, executor):
    from channel_sim_node.node import ChannelSimNode

    _observer(ros_context, executor)  # a plain rclpy node: the participant and its files
    assert 0o644 in _mapped_shm_modes().values()  # what Fast DDS itself creates
    node = ChannelSimNode(overrides={"grid_n": 1}, context=ros_context)
    executor.add_node(node)
    assert spin_until(executor, lambda: set(_mapped_shm_modes().values()) == {0o600}, 5)


def test_the_traversability_grid_reads_as_nav2_and_rviz_would(ros_context, executor):
    """Values read back as nav2's static layer does (trinary, lethal threshold 100, −1
    unknown), indexed the way RViz draws them (cell (i, j) at origin + (j, i) · resolution,
    x east, y north), from a TRANSIENT_LOCAL subscriber that joins after the grid went out."""
    from nav_msgs.msg import OccupancyGrid, Path
    from pathsc_msgs.msg import ReceivedMap
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from pathsc.config import SystemConfig
    from pathsc.traversability import estimate_traversability
    from pathsc_ros.conversions import image_to_msg, to_msg_array
    from pathsc_ros.qos import LATEST
    from ugv_planner_node.node import UgvPlannerNode

    config = SystemConfig(grid_n=2, map_size=750)
    planner = UgvPlannerNode(overrides=config.node_parameters("planner"), context=ros_context)
    observer = _observer(ros_context, executor)
    executor.add_node(planner)
    image = generate_map(750, seed=6).image
    maps = observer.create_publisher(ReceivedMap, "/ugv/received_map", LATEST)
    paths = _collect(observer, Path, "/ugv/path", LATEST)
    assert spin_until(executor, lambda: maps.get_subscription_count() > 0, timeout_s=20)
    msg = ReceivedMap(epoch=0, image=image_to_msg(image, "map"), codec="jpeg", snr_db=12.0)
    msg.tile_received = [True, True, True, False]  # the south-east tile did not arrive
    msg.delta = to_msg_array(np.ones(4), np.float32)
    maps.publish(msg)
    assert spin_until(executor, lambda: paths, timeout_s=20)
    nav2_map_qos = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    grids = _collect(observer, OccupancyGrid, "/ugv/traversability", nav2_map_qos)
    assert spin_until(executor, lambda: grids, timeout_s=20)  # latched: it joins late
    grid = grids[0]
    rows, cols = grid.info.height, grid.info.width
    values = np.array(grid.data, dtype=np.int8).reshape(rows, cols)
    assert grid.header.frame_id == "map" and grid.info.resolution == pytest.approx(
        config.cell_px * config.metres_per_pixel
    )
    lethal, unknown = values >= 100, values == -1
    tau = estimate_traversability(image, config.cell_px)  # row 0 = the image's top (north)
    north_up = lethal[::-1]  # grid row 0 is the southern edge (y = 0)
    expected = tau < config.tau_min
    known = ~unknown[::-1]
    assert expected.any() and np.array_equal(north_up[known], expected[known])
    # The control: read without the REP 103 flip, as the grid used to be written, it differs.
    assert not np.array_equal(lethal[~unknown], expected[~unknown])
    # The unknown tile is the south-east one: low y (grid rows near 0), high x.
    # (75 x 75 cells: the row and column that straddle the tiles' border go either way.)
    south, east = slice(0, rows // 2), slice(cols // 2 + 1, cols)
    assert unknown[south, east].all()
    assert not unknown[rows // 2 + 1 :, :].any() and not unknown[:, : cols // 2].any()
    assert set(np.unique(values[~unknown & ~lethal])) <= set(range(100))
    # Every pose of the path lies on a cell that is free in the grid it was planned on.
    resolution = grid.info.resolution
    for pose in paths[0].poses:
        i, j = int(pose.pose.position.y // resolution), int(pose.pose.position.x // resolution)
        assert values[i, j] < 100


def test_the_capture_time_is_the_stamp_of_everything_planned_on_it(ros_context, executor):
    """Tiles stamped at their capture: the packets, the received map, the grid, the path and
    the statistics of that epoch carry the same stamp (not the time each node ran)."""
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import OccupancyGrid, Path
    from pathsc_msgs.msg import PlanStats, ReceivedMap, SemanticPacket
    from sensor_msgs.msg import Image

    from pathsc.config import SystemConfig
    from pathsc_ros.conversions import image_to_msg
    from pathsc_ros.names import camera_frame
    from pathsc_ros.qos import LATEST, MAP, STREAM

    observer = _observer(ros_context, executor)
    outputs = {
        "packet": _collect(observer, SemanticPacket, "/ugv/rx_packet"),
        "map": _collect(observer, ReceivedMap, "/ugv/received_map", LATEST),
        "grid": _collect(observer, OccupancyGrid, "/ugv/traversability", MAP),
        "path": _collect(observer, Path, "/ugv/path", LATEST),
        "stats": _collect(observer, PlanStats, "/ugv/plan_stats", LATEST),
    }
    config = SystemConfig(
        grid_n=2, map_size=750, codec="jpeg", digital_link="capacity_bound", map_source="topic"
    )
    _start(executor, ros_context, config)
    cameras = [observer.create_publisher(Image, f"/uav_{k}/image", STREAM) for k in range(4)]
    assert spin_until(executor, lambda: all(c.get_subscription_count() for c in cameras), 20)
    captured = Time(sec=1_700_000_000, nanosec=250_000_000)
    for k, tile in enumerate(TileGrid(750, 750, 2).split(generate_map(750, seed=8).image)):
        cameras[k].publish(image_to_msg(tile, camera_frame(k), captured))
    assert spin_until(executor, lambda: all(outputs.values()), timeout_s=60)
    for name, received in outputs.items():
        stamp = received[0].header.stamp
        assert (stamp.sec, stamp.nanosec) == (1_700_000_000, 250_000_000), name
    assert outputs["packet"][0].header.frame_id.endswith("/camera")


def test_two_systems_in_namespaces_share_a_domain_without_cross_talk(ros_context, executor):
    """fleet_a and fleet_b on one domain: each plans on its own four tiles only, nothing of
    either lives at the root, and every node (UAVs included) serves its parameters, ranges
    declared."""
    from pathsc_msgs.msg import PlanStats
    from rcl_interfaces.srv import DescribeParameters

    from pathsc.config import SystemConfig
    from pathsc_ros.qos import LATEST

    observer = _observer(ros_context, executor)
    fleets = {"fleet_a": 1, "fleet_b": 2}
    stats = {
        name: _collect(observer, PlanStats, f"/{name}/ugv/plan_stats", LATEST) for name in fleets
    }
    nodes = []
    for name, seed in fleets.items():
        config = SystemConfig(
            namespace=name,
            grid_n=2,
            map_size=750,
            codec="jpeg",
            digital_link="capacity_bound",
            seed=seed,
            map_seed=seed,
            timeout_s=20.0,
        )
        nodes += _start(executor, ros_context, config)
    assert spin_until(executor, lambda: all(len(s) >= 3 for s in stats.values()), timeout_s=120)
    for name, planned in stats.items():
        assert [s.epoch for s in planned[:3]] == [0, 1, 2], name
        # Cross-talk would bring the other fleet's packets: 8 tiles, or drops for duplicates.
        assert all(s.tiles_received == 4 and s.tiles_missing == 0 for s in planned[:3]), name
    assert stats["fleet_a"][0].path_weight != stats["fleet_b"][0].path_weight  # two maps
    assert {n.get_fully_qualified_name(): n.drops.total for n in nodes if n.drops.total} == {}

    topics = {name for name, _ in observer.get_topic_names_and_types()}
    at_root = sorted(t for t in topics if t.startswith(("/ugv", "/uav_")))
    assert at_root == []
    for name in fleets:
        assert f"/{name}/uav_3/packet" in topics and f"/{name}/ugv/traversability" in topics
        # One UAV and one channel per fleet on each UAV's packet topic.
        assert observer.count_publishers(f"/{name}/uav_3/packet") == 1
        assert observer.count_subscribers(f"/{name}/uav_3/packet") == 1

    client = observer.create_client(
        DescribeParameters, "/fleet_b/uav_3/uav_encoder/describe_parameters"
    )
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(DescribeParameters.Request(names=["delta", "map_seed"]))
    assert spin_until(executor, future.done, timeout_s=10.0)
    delta, map_seed = future.result().descriptors
    assert (delta.floating_point_range[0].from_value, delta.floating_point_range[0].to_value) == (
        0.0,
        1.0,
    )
    assert map_seed.integer_range[0].to_value == 2**31 - 1 and map_seed.read_only


def test_a_uav_outside_its_namespace_is_refused_with_the_namespace_it_needs(ros_context):
    from pathsc.config import ConfigError
    from uav_encoder_node.node import UavEncoderNode

    with pytest.raises(ConfigError, match=r"runs in namespace <system>/uav_3, not '/fleet_a'"):
        UavEncoderNode(overrides={"uav_id": 3}, namespace="/fleet_a", context=ros_context)
