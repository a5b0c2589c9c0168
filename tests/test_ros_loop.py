"""The closed loop on real rclpy nodes and Fast DDS on loopback: commands, timeouts, the
grey camera, the channel's batching, a starved node and the capture time's stamps."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from ros_util import HAVE_PATH_SC, collect, observer_node, spin_until, start_nodes

from pathsc.maps import generate_map
from pathsc.tiling import TileGrid

pytestmark = pytest.mark.ros


@pytest.mark.skipif(not HAVE_PATH_SC, reason="no shipped Path-SC checkpoint")
def test_closed_loop_with_16_uavs_commands_apply_to_the_next_epoch(ros_context, executor):
    from pathsc_msgs.msg import PlanStats, SemanticPacket
    from rclpy.qos import QoSProfile

    from pathsc.config import SystemConfig
    from pathsc_ros.conversions import from_msg_array
    from pathsc_ros.qos import LATEST

    observer = observer_node(ros_context, executor)
    stats = collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    # A deep queue: a loaded machine let the epochs' packets pile up past the 32 of STREAM
    # before this observer's callback ran, and epoch 1's were overwritten in its history.
    packets = collect(observer, SemanticPacket, "/ugv/rx_packet", QoSProfile(depth=1000))
    # The assembler's timeout is generous: under the other test worker's load this executor
    # once stalled for over 10 s (every node logged "no input") and epoch 0 timed out at 20 s
    # with 13 of 16 tiles. (A later run found why tiles went missing: the decoder's queue was
    # overwritten while the UAVs sent ahead; see the fleet test below.) A map is published as
    # soon as its 16 tiles are in, so a long timeout costs nothing when the machine keeps up.
    # The UAVs' epoch timeout is as long (the next test covers it): two fresh-clone runs at
    # 98838f8 stalled this executor for about 20 s, UAV 0's 5 s timeout ran out, and it
    # rightly sent epoch 1 at its old δ before the command came; this test is about the command.
    config = SystemConfig(codec="path_sc", timeout_s=60.0, epoch_timeout_s=120.0)
    nodes = start_nodes(executor, ros_context, config)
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

    observer = observer_node(ros_context, executor)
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

    observer = observer_node(ros_context, executor)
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

    observer = observer_node(ros_context, executor)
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


def test_the_channel_sends_an_epochs_packets_together_as_it_would_one_by_one(ros_context, executor):
    """One per UAV in: they cross at once, in one batch; an epoch that stays short crosses
    when its window ends. Either way each packet gets what it would get alone."""
    from pathsc_msgs.msg import SemanticPacket

    from channel_sim_node.node import ChannelSimNode
    from pathsc.codecs.base import Packet
    from pathsc_ros.packets import packet_from_msg, packet_to_msg
    from pathsc_ros.qos import STREAM

    observer = observer_node(ros_context, executor)
    received = collect(observer, SemanticPacket, "/ugv/rx_packet")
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

    observer = observer_node(ros_context, executor)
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


def test_the_capture_time_is_the_stamp_of_everything_planned_on_it(ros_context, executor):
    """Tiles stamped at their capture: the packets, the received map, the grid, the path and
    the statistics of that epoch carry the same stamp (not the time each node ran)."""
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import OccupancyGrid, Path
    from pathsc_msgs.msg import PlanStats, ReceivedMap, SemanticPacket
    from sensor_msgs.msg import Image

    from pathsc.config import SystemConfig
    from pathsc_ros.conversions import image_to_msg
    from pathsc_ros.frames import optical_frame
    from pathsc_ros.qos import LATEST, MAP, STREAM

    observer = observer_node(ros_context, executor)
    outputs = {
        "packet": collect(observer, SemanticPacket, "/ugv/rx_packet"),
        "map": collect(observer, ReceivedMap, "/ugv/received_map", LATEST),
        "grid": collect(observer, OccupancyGrid, "/ugv/traversability", MAP),
        "path": collect(observer, Path, "/ugv/path", LATEST),
        "stats": collect(observer, PlanStats, "/ugv/plan_stats", LATEST),
    }
    config = SystemConfig(
        grid_n=2, map_size=750, codec="jpeg", digital_link="capacity_bound", map_source="topic"
    )
    start_nodes(executor, ros_context, config)
    cameras = [observer.create_publisher(Image, f"/uav_{k}/image", STREAM) for k in range(4)]
    assert spin_until(executor, lambda: all(c.get_subscription_count() for c in cameras), 20)
    captured = Time(sec=1_700_000_000, nanosec=250_000_000)
    for k, tile in enumerate(TileGrid(750, 750, 2).split(generate_map(750, seed=8).image)):
        cameras[k].publish(image_to_msg(tile, optical_frame(k), captured))
    assert spin_until(executor, lambda: all(outputs.values()), timeout_s=60)
    for name, received in outputs.items():
        stamp = received[0].header.stamp
        assert (stamp.sec, stamp.nanosec) == (1_700_000_000, 250_000_000), name
    assert outputs["packet"][0].header.frame_id.endswith("/camera_optical_frame")
