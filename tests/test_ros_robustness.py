"""Robustness of the running system: bad and forged input dropped and counted, a killed UAV,
a fleet that ran ahead, shared memory kept to its own user."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ros_util import collect, observer_node, spin_until, start_nodes

from pathsc.maps import generate_map
from pathsc.tiling import TileGrid

pytestmark = pytest.mark.ros


def test_bad_input_is_dropped_counted_and_the_nodes_keep_working(ros_context, executor):
    import array

    from builtin_interfaces.msg import Time
    from pathsc_msgs.msg import ReceivedMap, SemanticPacket
    from sensor_msgs.msg import Image

    from channel_sim_node.node import ChannelSimNode
    from pathsc.codecs.image import ImageTransceiver
    from pathsc_ros.conversions import image_to_msg
    from pathsc_ros.frames import optical_frame
    from pathsc_ros.packets import packet_to_msg
    from pathsc_ros.qos import LATEST, STREAM
    from uav_encoder_node.node import UavEncoderNode
    from ugv_decoder_node.node import UgvDecoderNode

    observer = observer_node(ros_context, executor)
    maps = collect(observer, ReceivedMap, "/ugv/received_map", LATEST)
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
        return image_to_msg(tile, optical_frame(1), Time(sec=second))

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
    sent = collect(observer, SemanticPacket, "/uav_1/packet")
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

    observer = observer_node(ros_context, executor)
    stats = collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    params = SystemConfig(
        codec="jpeg", timeout_s=6.0, digital_link="capacity_bound", epoch_timeout_s=9.0
    )
    nodes = start_nodes(executor, ros_context, params)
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

    observer = observer_node(ros_context, executor)
    stats = collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    maps = collect(observer, ReceivedMap, "/ugv/received_map", LATEST)
    params = SystemConfig(
        grid_n=2, map_size=750, codec="jpeg", digital_link="capacity_bound", timeout_s=20.0
    )
    nodes = start_nodes(executor, ros_context, params)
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

    observer = observer_node(ros_context, executor)
    maps = collect(observer, ReceivedMap, "/ugv/received_map", QoSProfile(depth=100))
    params = SystemConfig(map_size=600, codec="jpeg", digital_link="capacity_bound", timeout_s=60.0)
    specs = [
        s for s in system_nodes(params) if s.module in ("channel_sim_node", "ugv_decoder_node")
    ]
    nodes = start_nodes(executor, ros_context, params, specs)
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


def _mapped_shm_modes() -> dict[str, int]:
    maps = Path("/proc/self/maps").read_text().splitlines()
    names = {line.split()[-1] for line in maps if "/dev/shm/fastrtps" in line}
    return {name: Path(name).stat().st_mode & 0o777 for name in names if Path(name).exists()}


def test_shared_memory_is_readable_by_its_own_user_only(ros_context, executor):
    from channel_sim_node.node import ChannelSimNode

    observer_node(ros_context, executor)  # a plain rclpy node: the participant and its files
    assert 0o644 in _mapped_shm_modes().values()  # what Fast DDS itself creates
    node = ChannelSimNode(overrides={"grid_n": 1}, context=ros_context)
    executor.add_node(node)
    assert spin_until(executor, lambda: set(_mapped_shm_modes().values()) == {0o600}, 5)
