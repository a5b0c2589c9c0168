"""pathsc_msgs round trips between two processes over rclpy, and the numpy conversions."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_util import spin_until

from pathsc_ros.conversions import from_msg_array, image_from_msg, image_to_msg, to_msg_array

ECHO_PEER = Path(__file__).parent / "peers" / "echo_peer.py"


def _sample_packet(rng: np.random.Generator):
    from pathsc_msgs.msg import SemanticPacket

    kept = np.sort(rng.choice(576, size=288, replace=False)).astype(np.uint16)
    msg = SemanticPacket()
    msg.header.frame_id = "uav_3"
    msg.uav_id, msg.epoch, msg.codec, msg.delta = 3, 41, "path_sc", 0.5
    msg.tile_row, msg.tile_col, msg.tile_height, msg.tile_width = 0, 3, 375, 375
    msg.token_rows = msg.token_cols = 24
    msg.kept_indices = to_msg_array(kept, np.uint16)
    msg.symbol_dim = 16
    msg.symbols = to_msg_array(rng.standard_normal(kept.size * 16), np.float32)
    msg.payload = to_msg_array(rng.integers(0, 256, 1000), np.uint8)
    msg.payload_bits = 288 * 16 * 8 + 576
    msg.snr_db, msg.channel_model, msg.fading_gain, msg.airtime_s = 12.0, "awgn", 1.0, 1e-3
    return msg


@pytest.mark.ros
def test_packet_and_delta_command_round_trip_between_processes(ros_context):
    import rclpy
    from pathsc_msgs.msg import DeltaCommand, SemanticPacket
    from rclpy.executors import SingleThreadedExecutor

    peer = subprocess.Popen(
        [sys.executable, str(ECHO_PEER)], stdout=subprocess.PIPE, env=dict(os.environ)
    )
    node = rclpy.create_node("round_trip_tester", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        assert peer.stdout.readline().strip() == b"ready"
        received: dict[str, object] = {}
        packet_in = node.create_publisher(SemanticPacket, "echo/packet_in", 10)
        delta_in = node.create_publisher(DeltaCommand, "echo/delta_in", 10)
        packet_out = node.create_subscription(
            SemanticPacket, "echo/packet_out", lambda m: received.setdefault("packet", m), 10
        )
        delta_out = node.create_subscription(
            DeltaCommand, "echo/delta_out", lambda m: received.setdefault("delta", m), 10
        )
        matched = spin_until(
            executor,
            lambda: (
                min(
                    packet_in.get_subscription_count(),
                    delta_in.get_subscription_count(),
                    packet_out.get_publisher_count(),
                    delta_out.get_publisher_count(),
                )
                > 0
            ),
            timeout_s=20,
        )
        assert matched, "the echo peer was not discovered"

        sent_packet = _sample_packet(np.random.default_rng(0))
        sent_delta = DeltaCommand(uav_id=7, epoch=41, delta=0.73, psi=12.5)
        # Both sides match their endpoints independently: a graph count above zero here does
        # not mean the peer's writers have matched our readers yet, and volatile messages
        # sent before that are lost. Resend until both echoes are back.
        last_sent = [0.0]

        def echoed() -> bool:
            if len(received) == 2:
                return True
            if time.monotonic() - last_sent[0] > 0.5:
                packet_in.publish(sent_packet)
                delta_in.publish(sent_delta)
                last_sent[0] = time.monotonic()
            return False

        assert spin_until(executor, echoed, timeout_s=20)

        got = received["packet"]
        for field in ("symbols", "kept_indices", "payload"):
            dtype = {"symbols": np.float32, "kept_indices": np.uint16, "payload": np.uint8}[field]
            np.testing.assert_array_equal(
                from_msg_array(getattr(got, field), dtype),
                from_msg_array(getattr(sent_packet, field), dtype),
            )
        for field in ("uav_id", "epoch", "codec", "tile_col", "token_rows", "payload_bits"):
            assert getattr(got, field) == getattr(sent_packet, field)
        assert got.delta == pytest.approx(0.5) and got.channel_model == "awgn"
        assert got.header.frame_id == "uav_3"
        for field in ("snr_db", "fading_gain", "airtime_s"):  # float32 on the wire
            assert getattr(got, field) == pytest.approx(getattr(sent_packet, field), rel=1e-6)

        got_delta = received["delta"]
        assert (got_delta.uav_id, got_delta.epoch) == (7, 41)
        assert got_delta.delta == pytest.approx(0.73) and got_delta.psi == pytest.approx(12.5)
    finally:
        node.destroy_node()
        executor.shutdown()
        peer.terminate()
        try:
            peer.wait(timeout=10)
        except subprocess.TimeoutExpired:  # a loaded machine once kept DDS's teardown longer
            peer.kill()
            peer.wait(timeout=10)


@pytest.mark.parametrize(
    "dtype", [np.float32, np.float64, np.uint8, np.uint16, np.uint32, np.int32]
)
def test_array_conversion_round_trips_exactly(dtype):
    values = (np.random.default_rng(1).random(1000) * 200).astype(dtype)
    field = to_msg_array(values, dtype)
    np.testing.assert_array_equal(from_msg_array(field, dtype), values)


def test_array_conversion_fills_message_fields():
    from pathsc_msgs.msg import SemanticPacket

    values = np.linspace(-1, 1, 10_000, dtype=np.float32)
    msg = SemanticPacket()
    msg.symbols = to_msg_array(values, np.float32)
    msg.kept_indices = to_msg_array(np.arange(500), np.uint16)
    np.testing.assert_array_equal(from_msg_array(msg.symbols, np.float32), values)
    assert from_msg_array(msg.kept_indices, np.uint16)[-1] == 499


@pytest.mark.parametrize("shape", [(37, 53, 3), (20, 31)])
def test_image_conversion_round_trips(shape):
    image = np.random.default_rng(2).integers(0, 256, shape, dtype=np.uint8)
    np.testing.assert_array_equal(image_from_msg(image_to_msg(image, frame_id="map")), image)


def test_image_conversion_handles_bgr_and_padded_rows_and_rejects_bad_sizes():
    image = np.random.default_rng(3).integers(0, 256, (4, 5, 3), dtype=np.uint8)
    msg = image_to_msg(image)
    msg.encoding = "bgr8"
    np.testing.assert_array_equal(image_from_msg(msg), image[:, :, ::-1])

    padded = np.zeros((4, 16), dtype=np.uint8)
    padded[:, :15] = image.reshape(4, 15)
    msg = image_to_msg(image)
    msg.step, msg.data = 16, padded.tobytes()
    np.testing.assert_array_equal(image_from_msg(msg), image)

    msg = image_to_msg(image)
    msg.data = msg.data[:-1]
    with pytest.raises(ValueError, match="size mismatch"):
        image_from_msg(msg)
    msg = image_to_msg(image)
    msg.encoding = "32FC1"
    with pytest.raises(ValueError, match="encoding"):
        image_from_msg(msg)
