"""rosbag2 files (MCAP or sqlite3) of tiles and system topics, through the rosbags library.

Messages are stored as the CDR bytes rclpy itself serialises, with their type definitions
embedded (pathsc_msgs included), so bags open in Foxglove (MCAP) and ``ros2 bag`` (sqlite3
layout) and replay byte for byte.
"""

from __future__ import annotations

import functools
import struct
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pathsc.tiling import TileGrid

if TYPE_CHECKING:
    from rclpy.node import Node
from pathsc_ros.conversions import image_to_msg
from pathsc_ros.names import epoch_frame_id, uav_topic

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
# Types of the topics a Path-SC system publishes, for recording.
SYSTEM_TOPICS = {
    "/ugv/rx_packet": "pathsc_msgs/msg/SemanticPacket",
    "/ugv/plan_stats": "pathsc_msgs/msg/PlanStats",
    "/ugv/path": "nav_msgs/msg/Path",
    "/ugv/traversability": "nav_msgs/msg/OccupancyGrid",
    "/ugv/map": "sensor_msgs/msg/Image",
    "/ugv/received_map": "pathsc_msgs/msg/ReceivedMap",
}


class BagError(RuntimeError):
    """A bag is missing, corrupt or truncated."""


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
    return [uav_topic(k, "image") for k in range(grid_n * grid_n)]


def write_tile_bag(
    path: Path,
    epochs: Iterable[np.ndarray],
    grid_n: int = 4,
    storage: str = "mcap",
    period_s: float = 1.0,
    progress: Callable[[int], None] | None = None,
) -> int:
    """One sensor_msgs/Image per UAV per epoch on /uav_<k>/image; returns messages written."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message

    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {sorted(STORAGES)}")
    store = typestore()
    count = 0
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as writer:
        connections = [
            writer.add_connection(topic, "sensor_msgs/msg/Image", typestore=store)
            for topic in for_each_uav(grid_n)
        ]
        for epoch, image in enumerate(epochs):
            grid = TileGrid(image.shape[0], image.shape[1], grid_n)
            stamp_ns = int(epoch * period_s * 1e9)
            stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
            for uav_id, tile in enumerate(grid.split(image)):
                msg = image_to_msg(tile, epoch_frame_id(epoch), stamp)
                writer.write(connections[uav_id], stamp_ns, serialize_message(msg))
                count += 1
            if progress:
                progress(epoch)
    return count


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


def read_bag(path: Path, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """The bag's messages in time order; a corrupt or truncated bag raises ``BagError``."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path} not found")
    try:
        with Reader(path) as reader:
            wanted = set(topics) if topics is not None else None
            connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
            for connection, timestamp, data in reader.messages(connections=connections):
                yield BagMessage(connection.topic, connection.msgtype, timestamp, bytes(data))
    except BagError:
        raise
    except (ReaderError, OSError, EOFError, ValueError, KeyError, struct.error) as error:
        raise BagError(f"bag {path} is unreadable or truncated: {error}") from error


class Recorder:
    """Subscribe to topics as raw CDR and write them, definitions embedded, to a bag."""

    def __init__(
        self, node: Node, path: Path, topics: dict[str, str], storage: str = "mcap"
    ) -> None:
        from pathsc_ros.qos import STREAM

        self.writer = Writer(path, version=9, storage_plugin=STORAGES[storage])
        self.writer.open()
        store = typestore()
        self.count = 0
        self._connections = {}
        for topic, msgtype in topics.items():
            self._connections[topic] = self.writer.add_connection(topic, msgtype, typestore=store)
            node.create_subscription(
                message_class(msgtype),
                topic,
                functools.partial(self._write, topic),
                STREAM,
                raw=True,
            )

    def _write(self, topic: str, data: bytes) -> None:
        self.writer.write(self._connections[topic], time.time_ns(), data)
        self.count += 1

    def close(self) -> None:
        self.writer.close()
