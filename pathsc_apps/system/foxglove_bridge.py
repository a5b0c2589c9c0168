"""A live view of a running system in Foxglove (``scripts/foxglove_bridge``).

A ROS node that follows the system's topics and serves them on a Foxglove WebSocket
(foxglove-sdk), on loopback unless ``--host`` says otherwise. Each channel carries the ROS
message as CDR with its ``ros2msg`` schema, as Foxglove reads a ROS 2 bag:

- ``/ugv/traversability``, ``/ugv/path``, ``/ugv/plan_stats``, ``/tf`` and ``/tf_static``, as
  the topics carry them;
- ``/ugv/map/image/compressed``: the received map as JPEG (``sensor_msgs/CompressedImage``),
  downscaled to ``--image-side`` px: the full map is 6.75 MB a frame;
- ``/ugv/delta_map``: δ per tile as an OccupancyGrid in ``map`` (one cell per tile, 100 δ),
  from each epoch's PlanStats, so the 3D panel shows where the UAVs send most.

The latched topics (the grid, ``/tf_static``) are sent again every ``RESEND_S``: a WebSocket
client that connects later gets them too, as a late ROS subscriber would.
``docs/foxglove_layout.json`` opens them in a 3D panel, an image panel, a plot of δ per tile
and one of the route's weight per epoch: the path weight, and with ``scripts/demo
--foxglove`` the weight errors (the paper's metric and the truth) on ``/demo/route_quality``,
which only the demo can compute (it holds the original map and its labels).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import deque
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import rclpy
from nav_msgs.msg import OccupancyGrid, Path
from pathsc_msgs.msg import PlanStats
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage, Image
from tf2_msgs.msg import TFMessage

from pathsc.config import namespace_problem
from pathsc_apps.cli import make_parser
from pathsc_ros.bags import typestore
from pathsc_ros.conversions import image_from_msg, to_msg_array
from pathsc_ros.environment import DomainError, apply_ros_environment, describe_domain
from pathsc_ros.frames import MAP_FRAME
from pathsc_ros.names import (
    TF,
    TF_STATIC,
    UGV_MAP_IMAGE,
    UGV_PATH,
    UGV_PLAN_STATS,
    UGV_TRAVERSABILITY,
    resolve,
    system_namespace,
)
from pathsc_ros.qos import LATEST, MAP, TF_QOS, TF_STATIC_LISTENER_QOS

DEFAULT_PORT = 8765  # Foxglove's own default
IMAGE_SIDE = 500
JPEG_QUALITY = 80
RESEND_S = 2.0
COMPRESSED_MAP = "ugv/map/image/compressed"
DELTA_MAP = "ugv/delta_map"
# Each UAV's static transforms are kept to send again; more than a 4x4 grid's, to spare
MAX_UAVS = 64


def _schema(msgtype: str) -> Any:
    import foxglove

    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return foxglove.Schema(name=msgtype, encoding="ros2msg", data=text.encode())


class FoxgloveBridge(Node):
    """The bridge node: its subscriptions and the Foxglove server's channels."""

    def __init__(
        self,
        namespace: str = "",
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        image_side: int = IMAGE_SIDE,
        **kwargs: Any,
    ) -> None:
        import foxglove

        super().__init__("foxglove_bridge", namespace=system_namespace(namespace), **kwargs)
        self.image_side = image_side
        self.foxglove = foxglove.Context()  # its own: two bridges in one process stay apart
        self.server = foxglove.start_server(
            name="Path-SC ROS", host=host, port=port, context=self.foxglove
        )
        self.channels: dict[str, Any] = {}
        # What is sent again for late clients: the last grid, each UAV's static transforms
        self.latched: dict[str, deque[bytes]] = {}
        self.grid_info: Any = None  # the traversability grid's geometry, for the δ map
        # topic, type, QoS, what else to do with a message, how many to send again
        passthrough: list[tuple[str, type, QoSProfile, Callable[[Any], None] | None, int]] = [
            (UGV_TRAVERSABILITY, OccupancyGrid, MAP, self._on_grid, 1),
            (UGV_PATH, Path, LATEST, None, 0),
            (UGV_PLAN_STATS, PlanStats, LATEST, self._on_stats, 0),
            (TF, TFMessage, TF_QOS, None, 0),
            (TF_STATIC, TFMessage, TF_STATIC_LISTENER_QOS, None, MAX_UAVS),
        ]
        for topic, kind, qos, then, resent in passthrough:
            full = resolve(namespace, topic)
            self._channel(full, kind)
            if resent:
                self.latched[full] = deque(maxlen=resent)
            self.create_subscription(kind, topic, self._relay(full, then), qos)
        self.compressed_topic = resolve(namespace, COMPRESSED_MAP)
        self.delta_topic = resolve(namespace, DELTA_MAP)
        self._channel(self.compressed_topic, CompressedImage)
        self._channel(self.delta_topic, OccupancyGrid)
        self.create_subscription(Image, UGV_MAP_IMAGE, self._on_map, LATEST)
        self.create_timer(RESEND_S, self._resend)

    @property
    def port(self) -> int:
        return int(self.server.port)

    def log_json(self, topic: str, message: dict[str, Any]) -> None:
        """``message`` on a JSON channel ``topic`` of its own (made on first use): what a
        program beside the system knows and the topics do not, such as the demo's weight
        errors against the original map and the ground."""
        import foxglove

        if topic not in self.channels:
            self.channels[topic] = foxglove.Channel(
                topic, message_encoding="json", context=self.foxglove
            )
        self.channels[topic].log(message)

    def _channel(self, topic: str, kind: type) -> None:
        import foxglove

        msgtype = kind.__module__.split(".")[0] + "/msg/" + kind.__name__
        self.channels[topic] = foxglove.Channel(
            topic, schema=_schema(msgtype), message_encoding="cdr", context=self.foxglove
        )

    def _log(self, topic: str, msg: Any) -> None:
        data = serialize_message(msg)
        self.channels[topic].log(data)
        if topic in self.latched:
            self.latched[topic].append(data)

    def _relay(self, topic: str, then: Callable[[Any], None] | None) -> Callable[[Any], None]:
        def relay(msg: Any) -> None:
            self._log(topic, msg)
            if then is not None:
                then(msg)

        return relay

    def _resend(self) -> None:
        for topic, messages in self.latched.items():
            for data in messages:
                self.channels[topic].log(data)

    def _on_grid(self, msg: OccupancyGrid) -> None:
        self.grid_info = msg.info

    def _on_map(self, msg: Image) -> None:
        try:
            image = image_from_msg(msg)
        except ValueError as error:  # not an image the system makes: said once, counted
            self.get_logger().warning(f"{UGV_MAP_IMAGE}: not shown ({error})", once=True)
            return
        scale = min(1.0, self.image_side / max(image.shape[:2]))
        if scale < 1.0:
            size = (round(image.shape[1] * scale), round(image.shape[0] * scale))
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
        ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            return
        compressed = CompressedImage(header=msg.header, format="jpeg")
        compressed.data = jpeg.tobytes()
        self._log(self.compressed_topic, compressed)

    def _on_stats(self, msg: PlanStats) -> None:
        delta = np.asarray(msg.delta, np.float32)
        n = math.isqrt(len(delta))
        if self.grid_info is None or n * n != len(delta) or n == 0:
            return  # no grid yet to place the tiles on
        grid = OccupancyGrid()
        grid.header.stamp, grid.header.frame_id = msg.header.stamp, MAP_FRAME
        grid.info.resolution = float(self.grid_info.width * self.grid_info.resolution / n)
        grid.info.width = grid.info.height = n
        grid.info.origin.orientation.w = 1.0
        # Row 0 of the grid is the south edge (REP 103); tile 0 is the north-west one
        values = np.clip(np.round(100 * delta.reshape(n, n)[::-1]), 0, 100).astype(np.int8)
        grid.data = to_msg_array(values.ravel(), np.int8)
        self._log(self.delta_topic, grid)

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def build_parser() -> argparse.ArgumentParser:
    parser = make_parser("scripts/foxglove_bridge", __doc__)
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="WebSocket port")
    parser.add_argument("--namespace", default="", help="the system's namespace")
    parser.add_argument(
        "--image-side", type=int, default=IMAGE_SIDE, help="longest side of the map image, px"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if (problem := namespace_problem(args.namespace)) is not None:
        parser.error(f"--namespace {args.namespace!r}: {problem}")
    try:
        domain = describe_domain()
    except DomainError as error:
        parser.error(str(error))
    apply_ros_environment()
    rclpy.init()
    executor = SingleThreadedExecutor()
    try:
        bridge = FoxgloveBridge(args.namespace, args.host, args.port, args.image_side)
    except RuntimeError as error:  # the port is taken
        print(f"foxglove_bridge: cannot serve on {args.host}:{args.port}: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor.add_node(bridge)
    print(
        f"foxglove_bridge: {domain}; open ws://{args.host}:{bridge.port} in Foxglove "
        "(Open connection, Foxglove WebSocket) with the layout docs/foxglove_layout.json",
        file=sys.stderr,
        flush=True,
    )
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        bridge.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
