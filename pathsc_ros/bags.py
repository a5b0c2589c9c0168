"""rosbag2 files (MCAP or sqlite3) of tiles and system topics, through the rosbags library.

Messages are stored as the CDR bytes rclpy itself serialises, with their type definitions
embedded (pathsc_msgs included), so bags open in Foxglove (MCAP) and ``ros2 bag`` (sqlite3
layout) and replay byte for byte.

Integrity: MCAP files get their chunk, data-section and summary CRCs when they are closed
(:mod:`pathsc_ros.mcap_crc`), and reading checks every chunk, skipping and counting the
messages of a chunk that fails. sqlite3 has no checksums; there every row is checked against
its declared type instead. A topic that is not a Path-SC topic, or that carries another type
than the system's, refuses the bag before any message is read (:class:`BagError`).
"""

from __future__ import annotations

import functools
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pathsc.tiling import TileGrid

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
from pathsc_ros import mcap_crc
from pathsc_ros.conversions import image_to_msg
from pathsc_ros.frames import optical_frame
from pathsc_ros.names import (
    DIAGNOSTICS,
    UAV_DELTA,
    UAV_IMAGE,
    UAV_PACKET,
    UGV_MAP_IMAGE,
    UGV_PATH,
    UGV_PLAN_STATS,
    UGV_RECEIVED_MAP,
    UGV_RX_PACKET,
    UGV_TRAVERSABILITY,
    system_topic,
    uav_topic,
)

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
IMAGE_TYPE = "sensor_msgs/msg/Image"
# Types of the topics a Path-SC system publishes, named as a bag stores them: relative to
# the system namespace, with a leading slash (pathsc_ros.names).
SYSTEM_TOPICS = {
    f"/{UGV_RX_PACKET}": "pathsc_msgs/msg/SemanticPacket",
    f"/{UGV_PLAN_STATS}": "pathsc_msgs/msg/PlanStats",
    f"/{UGV_PATH}": "nav_msgs/msg/Path",
    f"/{UGV_TRAVERSABILITY}": "nav_msgs/msg/OccupancyGrid",
    f"/{UGV_MAP_IMAGE}": "sensor_msgs/msg/Image",
    f"/{UGV_RECEIVED_MAP}": "pathsc_msgs/msg/ReceivedMap",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}
# Each UAV's topics, /uav_<k>/<name>.
UAV_TOPICS = {
    UAV_IMAGE: IMAGE_TYPE,
    UAV_PACKET: "pathsc_msgs/msg/SemanticPacket",
    UAV_DELTA: "pathsc_msgs/msg/DeltaCommand",
}


MAX_UAVS = 256  # uav_id's range in the configuration


class BagError(RuntimeError):
    """A bag is missing, corrupt or truncated, or not a Path-SC bag."""


@dataclass
class BagReport:
    """What reading a bag skipped: every message is either yielded or counted here."""

    corrupt_chunks: int = 0  # MCAP chunks whose CRC failed
    corrupt_messages: int = 0  # skipped: in a failed chunk, or not a valid message of its type
    checksummed: bool = True  # False: sqlite3, or an MCAP written without CRCs


def expected_type(topic: str) -> str | None:
    """The type a Path-SC system gives ``topic``, or None when it is not one of its topics."""
    if topic in SYSTEM_TOPICS:
        return SYSTEM_TOPICS[topic]
    parts = topic.split("/")
    if (
        len(parts) == 3
        and parts[0] == ""
        and parts[1].startswith("uav_")
        and parts[2] in UAV_TOPICS
    ):
        number = parts[1].removeprefix("uav_")
        if (
            number.isdigit()
            and int(number) < MAX_UAVS
            and topic == uav_bag_topic(int(number), parts[2])
        ):
            return UAV_TOPICS[parts[2]]
    return None


def uav_bag_topic(uav_id: int, name: str) -> str:
    """UAV k's topic as a bag stores it: ``/uav_<k>/<name>``."""
    return f"/{uav_topic(uav_id, name)}"


def check_interfaces(path: Path, connections: Iterable[tuple[str, str]]) -> None:
    """Refuse a bag with a topic a Path-SC system does not have or a type it does not use."""
    for topic, msgtype in connections:
        expected = expected_type(topic)
        if expected is None:
            raise BagError(
                f"bag {path}: topic {topic} is not a Path-SC topic "
                f"(per UAV: /uav_<k>/{{{','.join(UAV_TOPICS)}}}; system topics: "
                f"{', '.join(sorted(SYSTEM_TOPICS))})"
            )
        if msgtype != expected:
            raise BagError(f"bag {path}: topic {topic} carries {msgtype}, not {expected}")


@lru_cache(maxsize=1)
def typestore():
    """Jazzy's types plus pathsc_msgs, read from the .msg files installed with it."""
    import sys

    store = get_typestore(Stores.ROS2_JAZZY)
    share = Path(sys.prefix) / "share" / "pathsc_msgs" / "msg"
    if not share.is_dir():  # not installed into this prefix: the sources beside this package
        share = Path(__file__).resolve().parents[1] / "msgs_spec" / "msg"
    types = {}
    for path in sorted(share.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"pathsc_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def message_class(msgtype: str):
    """The rclpy class of ``pkg/msg/Name``."""
    import importlib

    package, kind, name = msgtype.split("/")
    if kind != "msg":
        raise ValueError(f"not a message type: {msgtype}")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def for_each_uav(grid_n: int) -> list[str]:
    return [uav_bag_topic(k, UAV_IMAGE) for k in range(grid_n * grid_n)]


def write_tile_bag(
    path: Path,
    epochs: Iterable[np.ndarray],
    grid_n: int = 4,
    storage: str = "mcap",
    period_s: float = 1.0,
    progress: Callable[[int], None] | None = None,
    start_ns: int | None = None,
) -> int:
    """One sensor_msgs/Image per UAV per epoch on /uav_<k>/image; returns messages written.

    Epoch t is captured at ``start_ns`` (default: now, wall time) + t · ``period_s``: the
    images' header stamps and the bag's log times are that capture time."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message

    from pathsc_ros.bag_format import finish, offered_qos, to_bag_qos

    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {sorted(STORAGES)}")
    store = typestore()
    count = 0
    start = time.time_ns() if start_ns is None else start_ns
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as writer:
        connections = [
            writer.add_connection(
                topic,
                IMAGE_TYPE,
                typestore=store,
                offered_qos_profiles=[to_bag_qos(offered_qos(topic))],
            )
            for topic in for_each_uav(grid_n)
        ]
        for epoch, image in enumerate(epochs):
            grid = TileGrid(image.shape[0], image.shape[1], grid_n)
            stamp_ns = start + int(epoch * period_s * 1e9)
            stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
            for uav_id, tile in enumerate(grid.split(image)):
                msg = image_to_msg(tile, optical_frame(uav_id), stamp)
                writer.write(connections[uav_id], stamp_ns, serialize_message(msg))
                count += 1
            if progress:
                progress(epoch)
    finish(path, _mcap_file(path) if storage == "mcap" else None)
    return count


def _mcap_file(path: Path) -> Path:
    """The MCAP file of a bag folder rosbags wrote (it names it after the folder)."""
    return Path(path) / f"{Path(path).name}.mcap"


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


def offered_profiles(path: Path) -> dict[str, QoSProfile]:
    """Per topic, the QoS profile its publishers offered when the bag was recorded (the
    first one stored), for publishing it again; topics stored without one are left out."""
    from pathsc_ros.bag_format import from_bag_qos

    if not Path(path).exists():
        raise BagError(f"bag {path} not found")
    try:
        with Reader(Path(path)) as reader:
            return {
                c.topic: from_bag_qos(c.ext.offered_qos_profiles[0])
                for c in reader.connections
                if isinstance(c.ext, ConnectionExtRosbag2) and c.ext.offered_qos_profiles
            }
    except (ReaderError, OSError, ValueError, KeyError) as error:
        raise BagError(f"bag {path} is unreadable or truncated: {error}") from error


def read_bag(
    path: Path, topics: Iterable[str] | None = None, report: BagReport | None = None
) -> Iterator[BagMessage]:
    """The bag's valid messages in time order (within each MCAP chunk, file order), corrupt
    ones skipped and counted in ``report``. A missing, truncated or foreign bag raises
    :class:`BagError`."""
    path = Path(path)
    report = BagReport() if report is None else report
    if not path.exists():
        raise BagError(f"bag {path} not found")
    try:
        with Reader(path) as reader:
            declared = {c.topic: c.msgtype for c in reader.connections}
            check_interfaces(path, declared.items())
            wanted = set(declared) if topics is None else set(topics) & set(declared)
            mcap = sorted(f for f in path.iterdir() if f.suffix == ".mcap")
            if mcap:
                messages = _mcap_messages(path, mcap, declared, wanted, report)
            else:
                report.checksummed = False
                connections = [c for c in reader.connections if c.topic in wanted]
                messages = (
                    BagMessage(c.topic, c.msgtype, t, bytes(d))
                    for c, t, d in reader.messages(connections=connections)
                )
            for message in messages:
                if _valid(message):
                    yield message
                else:
                    report.corrupt_messages += 1
    except BagError:
        raise
    except (
        ReaderError,
        mcap_crc.McapError,
        OSError,
        EOFError,
        ValueError,
        KeyError,
        struct.error,
    ) as error:
        raise BagError(f"bag {path} is unreadable or truncated: {error}") from error


def _mcap_messages(
    path: Path,
    files: list[Path],
    declared: dict[str, str],
    wanted: set[str],
    report: BagReport,
) -> Iterator[BagMessage]:
    for file in files:
        scan = mcap_crc.ScanReport()
        for topic, msgtype, log_time, data in mcap_crc.scan(file, scan):
            if declared.get(topic) != msgtype:
                raise BagError(
                    f"bag {path}: the MCAP file gives {topic} the type "
                    f"{msgtype!r}, metadata.yaml {declared.get(topic)!r}"
                )
            if topic in wanted:
                yield BagMessage(topic, msgtype, log_time, data)
        report.corrupt_chunks += scan.corrupt_chunks
        report.corrupt_messages += scan.corrupt_messages
        report.checksummed &= scan.unchecked_chunks == 0 and scan.data_section_ok is not None


def _valid(message: BagMessage) -> bool:
    """Whether the bytes are a message of the declared type (and, for an Image, one whose
    size, step and data agree): what stands in for a checksum where the storage has none."""
    try:
        msg = typestore().deserialize_cdr(message.data, message.msgtype)
    except (SerdeError, ValueError, KeyError, IndexError, struct.error, UnicodeDecodeError):
        return False
    if message.msgtype == IMAGE_TYPE:
        return msg.step * msg.height == len(msg.data) and msg.step >= msg.width
    return True


class Recorder:
    """Subscribe to topics as raw CDR and write them, definitions embedded, to a bag.

    ``topics`` are named as the bag stores them, relative to the system (``/ugv/path``); the
    recorder subscribes to them in the system ``namespace``."""

    def __init__(
        self,
        node: Node,
        path: Path,
        topics: dict[str, str],
        storage: str = "mcap",
        namespace: str = "",
    ) -> None:
        from pathsc_ros.bag_format import offered_qos, to_bag_qos

        self.path, self.storage = Path(path), storage
        self.writer = Writer(path, version=9, storage_plugin=STORAGES[storage])
        self.writer.open()
        store = typestore()
        self.count = 0
        self.bytes = 0  # of the messages' serialized data written
        self.counts: Counter[str] = Counter()  # messages written per topic
        self._connections = {}
        self._node = node
        self._subscriptions: list = []
        for topic, msgtype in topics.items():
            profile = offered_qos(topic)  # latched topics are latched for the recorder too
            self._connections[topic] = self.writer.add_connection(
                topic, msgtype, typestore=store, offered_qos_profiles=[to_bag_qos(profile)]
            )
            self._subscriptions.append(
                node.create_subscription(
                    message_class(msgtype),
                    system_topic(namespace, topic),  # the bag keeps the system-relative name
                    functools.partial(self._write, topic),
                    profile,
                    raw=True,
                )
            )

    def _write(self, topic: str, data: bytes) -> None:
        self.writer.write(self._connections[topic], time.time_ns(), data)
        self.count += 1
        self.counts[topic] += 1
        self.bytes += len(data)

    def close(self) -> None:
        from pathsc_ros.bag_format import finish

        for subscription in self._subscriptions:  # nothing may arrive for a closed bag
            self._node.destroy_subscription(subscription)
        self.writer.close()
        finish(self.path, _mcap_file(self.path) if self.storage == "mcap" else None)
