"""Bags as rosbag2 Jazzy writes them, and the QoS each topic is recorded and replayed with.

rosbags (0.11) writes rosbag2 version-9 bags, with three differences from rosbag2 Jazzy's own
writer (``rosbag2_storage/yaml.hpp``, ``rosbag2_storage_mcap/src/mcap_storage.cpp``) that
:func:`finish` removes after rosbags closes a bag:

* ``metadata.yaml``'s ``ros_distro`` is ``rosbags``: we write ``jazzy``, the distro of the
  system that made the bag;
* MCAP channels carry ``offered_qos_profiles`` but not ``topic_type_hash`` (the RIHS01 type
  hash, which ``metadata.yaml`` holds as ``type_description_hash``): we add it;
* the MCAP ``rosbag2`` metadata record has no ``ROS_DISTRO`` key, which rosbag2's reader
  takes the distro from: we add it beside ``serialized_metadata``.

The MCAP file is rewritten with the ``mcap`` library (Foxglove's reference implementation),
which also writes every CRC the format defines (chunks, data section, summary; rosbags
writes them as 0), so a flipped byte is caught on replay (:mod:`pathsc_ros.mcap_crc`).

Offered QoS: a bag stores, per topic, the profile Path-SC's publishers offer on it
(:func:`offered_qos`); ``replay_bag`` publishes with the stored profile, so a latched topic
(the traversability grid, δ commands) is latched again on replay.
"""

from __future__ import annotations

from io import StringIO
from pathlib import Path

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from ruamel.yaml import YAML

from pathsc_ros.names import (
    DIAGNOSTICS,
    UAV_DELTA,
    UGV_MAP_IMAGE,
    UGV_PATH,
    UGV_PLAN_STATS,
    UGV_RECEIVED_MAP,
    UGV_RX_PACKET,
    UGV_TRAVERSABILITY,
)
from pathsc_ros.qos import DIAGNOSTICS_QOS, FLEET_STREAM, LATCHED, LATEST, MAP, STREAM

ROS_DISTRO = "jazzy"
_BY_TOPIC = {
    UGV_TRAVERSABILITY: MAP,
    UGV_PATH: LATEST,
    UGV_PLAN_STATS: LATEST,
    UGV_MAP_IMAGE: LATEST,
    UGV_RECEIVED_MAP: LATEST,
    UGV_RX_PACKET: FLEET_STREAM,
    DIAGNOSTICS.lstrip("/"): DIAGNOSTICS_QOS,
}


def offered_qos(topic: str) -> QoSProfile:
    """The QoS Path-SC's publishers offer on ``topic``, named as in a bag (``/ugv/path``,
    ``/uav_3/delta``): UAV commands are latched, images and packets streamed."""
    name = topic.lstrip("/")
    if name in _BY_TOPIC:
        return _BY_TOPIC[name]
    return LATCHED if name.rsplit("/", 1)[-1] == UAV_DELTA else STREAM


def to_bag_qos(profile: QoSProfile) -> Qos:
    """rclpy's profile as rosbags stores it (the policies share the rmw enum values)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=profile.depth,
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_bag_time(profile.deadline),
        lifespan=_bag_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_bag_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def from_bag_qos(qos: Qos) -> QoSProfile:
    """A stored profile as rclpy's, to publish a replayed topic with."""
    return QoSProfile(
        history=HistoryPolicy(qos.history.value),
        depth=max(1, qos.depth),
        reliability=ReliabilityPolicy(qos.reliability.value),
        durability=DurabilityPolicy(qos.durability.value),
        deadline=_duration(qos.deadline),
        lifespan=_duration(qos.lifespan),
        liveliness=LivelinessPolicy(qos.liveliness.value),
        liveliness_lease_duration=_duration(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


def _bag_time(duration: Duration) -> QosTime:
    sec, nsec = divmod(duration.nanoseconds, 10**9)
    return QosTime(sec, nsec)


def _duration(time: QosTime) -> Duration:
    return Duration(seconds=time.sec, nanoseconds=time.nsec)


def finish(path: Path, mcap_file: Path | None) -> None:
    """Make the bag rosbags closed at ``path`` what rosbag2 Jazzy writes (see the module's
    docstring): ``ros_distro`` in metadata.yaml, and the MCAP file (if any) rewritten."""
    metadata_path = Path(path) / "metadata.yaml"
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    document = yaml.load(metadata_path.read_text())
    info = document["rosbag2_bagfile_information"]
    info["ros_distro"] = ROS_DISTRO
    text = StringIO()
    yaml.dump(document, text)
    if mcap_file is not None:
        hashes = {
            t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
            for t in info["topics_with_message_count"]
        }
        serialized = StringIO()
        yaml.dump(info, serialized)
        rewrite_mcap(mcap_file, hashes, serialized.getvalue().strip())
    temporary = metadata_path.with_suffix(".yaml.tmp")
    temporary.write_text(text.getvalue())
    temporary.replace(metadata_path)


def rewrite_mcap(file: Path, hashes: dict[str, str], serialized_metadata: str) -> None:
    """Copy every schema, channel and message of ``file`` into a new MCAP file with the
    channels' type hashes, the ``rosbag2`` record rosbag2 reads, and every CRC."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    temporary = file.with_suffix(".mcap.tmp")
    with file.open("rb") as source, temporary.open("wb") as target:
        reader = make_reader(source)
        summary = reader.get_summary()
        if summary is None:
            raise ValueError(f"{file} has no summary: rosbags did not close it")
        writer = Writer(target, compression=CompressionType.NONE, enable_data_crcs=True)
        writer.start(profile="ros2", library="pathsc-ros (rosbags, mcap)")
        schemas = {
            key: writer.register_schema(s.name, s.encoding, s.data)
            for key, s in summary.schemas.items()
        }
        channels = {
            key: writer.register_channel(
                c.topic,
                c.message_encoding,
                schemas[c.schema_id],
                {**c.metadata, "topic_type_hash": hashes.get(c.topic, "")},
            )
            for key, c in summary.channels.items()
        }
        for _, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(
                channels[channel.id],
                message.log_time,
                message.data,
                message.publish_time,
                message.sequence,
            )
        writer.add_metadata(
            "rosbag2", {"ROS_DISTRO": ROS_DISTRO, "serialized_metadata": serialized_metadata}
        )
        writer.finish()
    temporary.replace(file)
