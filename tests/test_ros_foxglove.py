"""The Foxglove bridge with a real WebSocket client on loopback: every channel advertised with
its ros2msg schema, subscribed, decoded with Foxglove's own ROS 2 decoder (mcap_ros2) and
compared with what the ROS topic carried."""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time

import numpy as np
import pytest
from ros_util import collect, observer_node, spin_until, start_nodes

pytestmark = pytest.mark.ros

CHANNELS = {
    "/ugv/traversability",
    "/ugv/path",
    "/ugv/plan_stats",
    "/tf",
    "/tf_static",
    "/ugv/map/image/compressed",
    "/ugv/delta_map",
}


class WebSocketClient(threading.Thread):
    """Foxglove's WebSocket protocol from the client's side: read the advertisements,
    subscribe to every channel, keep each message's payload by topic."""

    def __init__(self, port: int, seconds: float, wanted: set[str] = CHANNELS) -> None:
        super().__init__(daemon=True)
        self.port, self.seconds, self.wanted = port, seconds, wanted
        self.channels: dict[int, dict] = {}
        self.messages: dict[str, list[bytes]] = {}
        self.subprotocol: str | None = None

    def run(self) -> None:
        asyncio.run(self._client())

    async def _client(self) -> None:
        import websockets

        uri = f"ws://127.0.0.1:{self.port}"
        async with websockets.connect(uri, subprotocols=["foxglove.sdk.v1"]) as ws:
            self.subprotocol = ws.subprotocol
            deadline = time.monotonic() + self.seconds
            subscribed: dict[int, str] = {}
            while time.monotonic() < deadline and not self.done():
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout=0.5)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message["op"] == "advertise":
                        new = [c for c in message["channels"] if c["id"] not in self.channels]
                        for channel in new:
                            self.channels[channel["id"]] = channel
                            subscribed[channel["id"]] = channel["topic"]
                        subscriptions = [{"id": c["id"], "channelId": c["id"]} for c in new]
                        await ws.send(
                            json.dumps({"op": "subscribe", "subscriptions": subscriptions})
                        )
                    continue
                opcode, subscription, _ = struct.unpack_from("<BIQ", frame)
                if opcode == 1:  # message data: opcode, subscription id, log time, payload
                    topic = subscribed[subscription]
                    self.messages.setdefault(topic, []).append(bytes(frame[13:]))

    def done(self) -> bool:
        if self.wanted != CHANNELS:
            return set(self.messages) >= self.wanted
        return set(self.messages) >= CHANNELS and len(self.messages["/ugv/plan_stats"]) >= 2


def _decoder(channel: dict):
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    schema = Schema(
        id=channel["id"],
        name=channel["schemaName"],
        encoding=channel["schemaEncoding"],
        data=channel["schema"].encode(),
    )
    return DecoderFactory().decoder_for(channel["encoding"], schema)


def test_the_bridge_serves_the_systems_topics_as_the_topics_carried_them(ros_context, executor):
    import cv2
    from nav_msgs.msg import OccupancyGrid, Path
    from pathsc_msgs.msg import PlanStats

    from pathsc.config import SystemConfig
    from pathsc_apps.system.foxglove_bridge import FoxgloveBridge
    from pathsc_ros.qos import LATEST, MAP

    observer = observer_node(ros_context, executor)
    grids = collect(observer, OccupancyGrid, "/ugv/traversability", MAP)
    paths = collect(observer, Path, "/ugv/path", LATEST)
    stats = collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    bridge = FoxgloveBridge(port=0, context=ros_context)
    executor.add_node(bridge)
    client = WebSocketClient(bridge.port, seconds=150)
    client.start()
    config = SystemConfig(codec="deit_sc", grid_n=2, map_size=750, timeout_s=60.0)
    start_nodes(executor, ros_context, config)
    assert spin_until(executor, lambda: not client.is_alive(), timeout_s=160)
    assert client.subprotocol == "foxglove.sdk.v1"
    advertised = {c["topic"]: c for c in client.channels.values()}
    assert set(advertised) == CHANNELS, sorted(advertised)
    assert all(
        c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg" for c in advertised.values()
    )
    assert set(client.messages) >= CHANNELS, sorted(client.messages)
    decoded = {
        topic: [_decoder(advertised[topic])(data) for data in client.messages[topic]]
        for topic in CHANNELS
    }
    # The passthrough channels: what the topics carried, field by field
    by_epoch = {s.epoch: s for s in stats}  # a latest-only reader may skip an epoch
    both = [sent for sent in decoded["/ugv/plan_stats"] if sent.epoch in by_epoch]
    assert both
    for sent in both:
        assert sent.path_weight == by_epoch[sent.epoch].path_weight
        assert list(sent.delta) == list(by_epoch[sent.epoch].delta)

    # Each passthrough message against the topic's message of the same stamp (both readers
    # keep the latest only, so either may have skipped one)
    def pairs(sent: list, carried: list) -> list[tuple]:
        by_stamp = {_stamp(m): m for m in carried}
        matched = [(m, by_stamp[_stamp(m)]) for m in sent if _stamp(m) in by_stamp]
        assert matched, "no message in common"
        return matched

    for path, same in pairs(decoded["/ugv/path"], paths):
        assert [(q.pose.position.x, q.pose.position.y) for q in path.poses] == [
            (q.pose.position.x, q.pose.position.y) for q in same.poses
        ]
    for grid, same in pairs(decoded["/ugv/traversability"], grids):
        assert list(grid.data) == list(same.data) and grid.info.width == same.info.width
    frames = {t.child_frame_id for m in decoded["/tf_static"] for t in m.transforms}
    assert {f"uav_{k}/camera_optical_frame" for k in range(4)} <= frames
    assert any(t.child_frame_id == "ugv/base_link" for m in decoded["/tf"] for t in m.transforms)
    # δ per tile on the map: 2 x 2 cells of a tile's side, 100 δ, the north-west tile last row
    delta, epoch_stats = pairs(decoded["/ugv/delta_map"], stats)[-1]
    expected = np.clip(np.round(100 * np.asarray(epoch_stats.delta).reshape(2, 2)[::-1]), 0, 100)
    assert list(delta.data) == expected.astype(int).ravel().tolist()
    assert (delta.info.width, delta.info.height, delta.header.frame_id) == (2, 2, "map")
    assert delta.info.resolution == pytest.approx(
        grids[0].info.width * grids[0].info.resolution / 2
    )
    # The map as a JPEG of at most 500 px a side (750 px sent)
    image = decoded["/ugv/map/image/compressed"][0]
    assert image.format == "jpeg"
    pixels = cv2.imdecode(np.frombuffer(bytes(image.data), np.uint8), cv2.IMREAD_COLOR)
    assert pixels.shape == (500, 500, 3)


def test_the_shipped_layout_opens_only_what_the_bridge_serves():
    import re
    from pathlib import Path

    from pathsc_apps.system.demo import ROUTE_QUALITY

    layout = json.loads((Path(__file__).parents[1] / "docs" / "foxglove_layout.json").read_text())
    panels = layout["configById"]
    assert {name.split("!")[0] for name in panels} == {"3D", "Image", "Plot"}
    named = set(panels["3D!pathsc"]["topics"]) | {panels["Image!pathsc"]["imageMode"]["imageTopic"]}
    plotted = [p["value"] for name in ("Plot!delta", "Plot!route") for p in panels[name]["paths"]]
    named |= {re.match(r"(/[a-z_/]+?)\.", value).group(1) for value in plotted}
    assert named <= CHANNELS | {ROUTE_QUALITY}, named - CHANNELS
    # δ of every tile of the 4x4 grid; the path weight and the demo's two weight errors
    assert sorted(plotted) == sorted(
        [
            *(f"/ugv/plan_stats.delta[{k}]" for k in range(16)),
            "/ugv/plan_stats.path_weight",
            f"{ROUTE_QUALITY}.weight_error_paper",
            f"{ROUTE_QUALITY}.weight_error_truth",
        ]
    )


def test_a_json_channel_carries_what_the_topics_do_not(ros_context):
    from pathsc_apps.system.foxglove_bridge import FoxgloveBridge

    bridge = FoxgloveBridge(port=0, context=ros_context)
    try:
        client = WebSocketClient(bridge.port, seconds=10, wanted={"/demo/route_quality"})
        client.start()
        deadline = time.monotonic() + 10
        sent = {"epoch": 3, "weight_error_paper": 12.5, "weight_error_truth": 480.0}
        while client.is_alive() and time.monotonic() < deadline:
            bridge.log_json("/demo/route_quality", sent)
            time.sleep(0.1)
        client.join(timeout=5)
    finally:
        bridge.destroy_node()
    (channel,) = [c for c in client.channels.values() if c["topic"] == "/demo/route_quality"]
    assert channel["encoding"] == "json"
    assert json.loads(client.messages["/demo/route_quality"][0]) == sent


def _stamp(msg) -> tuple[int, int]:
    return msg.header.stamp.sec, msg.header.stamp.nanosec
