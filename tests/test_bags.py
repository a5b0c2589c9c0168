"""Bag integrity: CRCs an independent reader verifies, corrupt messages skipped and counted,
foreign topics and types refused (real rosbags files; no ROS graph needed)."""

from __future__ import annotations

import random
import shutil
import sqlite3
from pathlib import Path

import pytest

from pathsc.maps import generate_map
from pathsc_ros import bag_format, mcap_crc
from pathsc_ros.bags import BagError, BagReport, expected_type, read_bag, write_tile_bag

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def tile_bag(tmp_path_factory) -> Path:
    image = generate_map(600, seed=1).image
    path = tmp_path_factory.mktemp("bags") / "tiles"
    assert write_tile_bag(path, [image, image[::-1].copy(), image[:, ::-1].copy()], grid_n=2) == 12
    return path


def _copy(bag: Path, to: Path, edit=None) -> Path:
    shutil.copytree(bag, to)
    if edit is not None:
        (mcap,) = to.glob("*.mcap")
        mcap.write_bytes(edit(bytearray(mcap.read_bytes())))
    return to


def test_chunk_crcs_are_written_and_an_independent_reader_checks_them(tile_bag, tmp_path):
    from rosbags.rosbag2 import Reader, ReaderError

    with Reader(tile_bag) as reader:  # rosbags verifies a chunk's CRC whenever it is not 0
        assert sum(1 for _ in reader.messages()) == 12
    report = mcap_crc.ScanReport()
    (mcap,) = tile_bag.glob("*.mcap")
    assert len(list(mcap_crc.scan(mcap, report))) == 12
    assert report.chunks >= 2 and report.unchecked_chunks == 0 and report.data_section_ok

    def flip_in_first_chunk(raw: bytearray) -> bytearray:
        raw[raw.index(b"\x06", 8) + 200] ^= 0x01  # inside the first chunk's records
        return raw

    flipped = _copy(tile_bag, tmp_path / "flipped", flip_in_first_chunk)
    with Reader(flipped) as reader, pytest.raises(ReaderError, match="Chunk checksum mismatch"):
        list(reader.messages())


# What rosbag2 Jazzy's writer puts in a bag: the keys of convert<BagMetadata>::encode and
# convert<TopicMetadata>::encode (rosbag2_storage/include/rosbag2_storage/yaml.hpp), the
# channel metadata and the "rosbag2" record of rosbag2_storage_mcap/src/mcap_storage.cpp.
ROSBAG2_BAG_KEYS = {
    "version",
    "storage_identifier",
    "duration",
    "starting_time",
    "message_count",
    "topics_with_message_count",
    "compression_format",
    "compression_mode",
    "relative_file_paths",
    "files",
    "custom_data",
    "ros_distro",
}
ROSBAG2_TOPIC_KEYS = {
    "name",
    "type",
    "serialization_format",
    "offered_qos_profiles",
    "type_description_hash",
}
ROSBAG2_CHANNEL_KEYS = {"offered_qos_profiles", "topic_type_hash"}


def test_a_tile_bag_is_what_rosbag2_jazzy_writes_and_foxglove_s_reader_decodes_it(tile_bag):
    """Checked with Foxglove's own MCAP reader and ROS 2 decoder, not with rosbags."""
    import yaml
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    info = yaml.safe_load((tile_bag / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert set(info) == ROSBAG2_BAG_KEYS
    assert (info["version"], info["ros_distro"], info["storage_identifier"]) == (9, "jazzy", "mcap")
    hashes = {}
    for topic in info["topics_with_message_count"]:
        metadata = topic["topic_metadata"]
        assert set(metadata) == ROSBAG2_TOPIC_KEYS
        hashes[metadata["name"]] = metadata["type_description_hash"]
        (qos,) = metadata["offered_qos_profiles"]
        assert (qos["reliability"], qos["durability"], qos["depth"]) == ("reliable", "volatile", 32)
    # sensor_msgs/msg/Image's RIHS01 hash as rclpy reports it on Jazzy (an Image publisher's
    # get_publishers_info_by_topic); the ROS test compares every recorded type with the graph.
    assert set(hashes.values()) == {
        "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"
    }
    with next(tile_bag.glob("*.mcap")).open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        for channel in summary.channels.values():
            assert set(channel.metadata) == ROSBAG2_CHANNEL_KEYS
            assert channel.metadata["topic_type_hash"] == hashes[channel.topic]
            assert channel.message_encoding == "cdr"
            assert summary.schemas[channel.schema_id].encoding == "ros2msg"
        (record,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert record.metadata["ROS_DISTRO"] == "jazzy"
        decoded = [m.decoded_message for m in reader.iter_decoded_messages()]
    assert len(decoded) == 12
    assert {(m.height, m.width, m.encoding, m.header.frame_id) for m in decoded[:4]} == {
        (300, 300, "rgb8", f"uav_{k}/camera_optical_frame") for k in range(4)
    }


@pytest.mark.parametrize("flips", [1, 200])
def test_flipped_bytes_skip_and_count_whole_chunks_and_no_altered_tile_gets_through(
    tile_bag, tmp_path, flips
):
    original = {(m.topic, m.timestamp_ns): m.data for m in read_bag(tile_bag)}
    rng = random.Random(flips)

    def flip(raw: bytearray) -> bytearray:
        data_end = raw.rindex(b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00")  # DataEnd, length 4
        for _ in range(flips):
            raw[rng.randrange(8, data_end)] ^= 0xFF
        return raw

    report = BagReport()
    kept = list(read_bag(_copy(tile_bag, tmp_path / "damaged", flip), report=report))
    assert report.corrupt_chunks >= 1
    assert len(kept) + report.corrupt_messages == len(original)  # nothing vanishes uncounted
    assert all(original[(m.topic, m.timestamp_ns)] == m.data for m in kept)


def test_an_intact_bag_reports_nothing_skipped(tile_bag):
    report = BagReport()
    assert len(list(read_bag(tile_bag, report=report))) == 12
    assert report == BagReport(corrupt_chunks=0, corrupt_messages=0, checksummed=True)


def test_sqlite3_rows_are_checked_against_their_type(tmp_path):
    path = tmp_path / "tiles"
    write_tile_bag(path, [generate_map(600, seed=1).image], grid_n=2, storage="sqlite3")
    (database,) = path.glob("*.db3")
    with sqlite3.connect(database) as db:
        db.execute("UPDATE messages SET data = substr(data, 1, 5000) WHERE id = 2")
    report = BagReport()
    assert len(list(read_bag(path, report=report))) == 3
    assert report.corrupt_messages == 1 and not report.checksummed


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (b"/uav_1/image", b"/uav_1/imagf", "topic /uav_1/imagf is not a Path-SC topic"),
        (
            b"sensor_msgs/msg/Image",
            b"sensor_msgs/msg/Imagf",
            "topic /uav_0/image carries sensor_msgs/msg/Imagf, not sensor_msgs/msg/Image",
        ),
    ],
)
def test_a_foreign_topic_or_type_refuses_the_bag_before_any_message(
    tile_bag, tmp_path, old, new, message
):
    bag = _copy(tile_bag, tmp_path / "renamed")
    metadata = bag / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace(old.decode(), new.decode()))
    with pytest.raises(BagError, match=message):
        next(read_bag(bag))


def test_a_type_changed_inside_the_mcap_alone_is_refused(tile_bag, tmp_path):
    def retype(raw: bytearray) -> bytearray:
        return bytearray(raw.replace(b"sensor_msgs/msg/Image", b"sensor_msgs/msg/Imagf"))

    bag = _copy(tile_bag, tmp_path / "retyped", retype)
    # Rewritten with checksums that hold: only the type is wrong.
    bag_format.rewrite_mcap(next(bag.glob("*.mcap")), {}, "")
    with pytest.raises(BagError, match="the MCAP file gives /uav_0/image the type"):
        list(read_bag(bag))


@pytest.mark.parametrize(
    ("topic", "expected"),
    [
        ("/uav_3/image", "sensor_msgs/msg/Image"),
        ("/uav_3/delta", "pathsc_msgs/msg/DeltaCommand"),
        ("/uav_3/packet", "pathsc_msgs/msg/SemanticPacket"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
        ("/uav_255/image", "sensor_msgs/msg/Image"),
        ("/ugv/plan_stats", "pathsc_msgs/msg/PlanStats"),
        ("/uav_256/image", None),
        ("/uav_03/image", None),
        ("/uav_0/imagf", None),
        ("/uav_/image", None),
        ("/uav_3/image/raw", None),
        ("uav_3/image", None),
    ],
)
def test_path_sc_topics_and_their_types(topic, expected):
    assert expected_type(topic) == expected


def test_a_file_that_is_not_mcap_is_a_clear_error(tmp_path):
    path = tmp_path / "x.mcap"
    path.write_bytes(b"not an mcap file at all")
    with pytest.raises(mcap_crc.McapError, match="not an MCAP file"):
        list(mcap_crc.scan(path, mcap_crc.ScanReport()))


def test_tile_bags_are_stamped_with_the_capture_time_in_wall_time(tmp_path):
    import time

    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image

    before = time.time_ns()
    write_tile_bag(tmp_path / "tiles", [generate_map(600, seed=1).image] * 2, grid_n=2)
    messages = list(read_bag(tmp_path / "tiles"))
    stamps = {m.timestamp_ns for m in messages}
    assert len(stamps) == 2 and before <= min(stamps) <= time.time_ns()  # not 1970
    assert max(stamps) - min(stamps) == 10**9  # one period apart
    for message in messages:
        header = deserialize_message(message.data, Image).header
        assert header.stamp.sec * 10**9 + header.stamp.nanosec == message.timestamp_ns
        assert (
            header.frame_id
            == f"uav_{message.topic.split('_')[1].split('/')[0]}/camera_optical_frame"
        )


def test_loop_passes_are_stamped_one_bag_span_apart():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image

    from pathsc_apps.system.bag_tools import LoopSpan, restamped
    from pathsc_ros.bags import BagMessage

    three = LoopSpan()
    for stamp in (5 * 10**9, 5 * 10**9, 6 * 10**9, 7 * 10**9):  # 3 epochs, 1 s apart
        three.add(stamp)
    assert three.pass_ns == 3 * 10**9  # the span (2 s) and one period
    one = LoopSpan()
    one.add(5 * 10**9)
    assert one.pass_ns == 10**9  # a one-epoch bag: a second apart

    from rclpy.serialization import serialize_message

    image = Image(height=1, width=1, encoding="rgb8", step=3, data=b"abc")
    image.header.stamp.sec, image.header.stamp.nanosec = 10, 999_999_999
    message = BagMessage("/uav_0/image", "sensor_msgs/msg/Image", 0, serialize_message(image))
    shifted = deserialize_message(restamped(message, 2), Image)
    assert (shifted.header.stamp.sec, shifted.header.stamp.nanosec) == (11, 1)
    assert bytes(shifted.data) == b"abc"
