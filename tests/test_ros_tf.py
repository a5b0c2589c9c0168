"""The TF tree (pathsc_ros.frames): what a late tf2 listener reads from /tf_static and /tf,
checked against the tiles' geometry computed here, and TFMessage's type hash against the
upstream package's."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from ros_util import collect, observer_node, spin_until, start_nodes

pytestmark = pytest.mark.ros

# tf2_msgs/msg/TFMessage's RIHS01 hash as ROS 2 Jazzy's own tf2_msgs reports it (a public
# table of Jazzy type hashes whose std_msgs/String and sensor_msgs/Image entries equal the
# installed wheels'): the same definition gives the same hash, so tf2 and Foxglove match it.
UPSTREAM_TF_MESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def _rotate(quaternion, vector):
    """``vector`` rotated by the unit ``quaternion`` (x, y, z, w): v' = q v q*."""
    x, y, z, w = quaternion
    u = np.array([x, y, z])
    v = np.asarray(vector, float)
    return 2 * np.dot(u, v) * u + (w * w - np.dot(u, u)) * v + 2 * w * np.cross(u, v)


def test_tf_message_has_the_upstream_type_hash():
    share = Path(sys.prefix) / "share" / "tf2_msgs" / "msg" / "TFMessage.json"
    (entry,) = [
        e for e in json.loads(share.read_text())["type_hashes"] if "TFMessage" in e["type_name"]
    ]
    assert (entry["type_name"], entry["hash_string"]) == (
        "tf2_msgs/msg/TFMessage",
        UPSTREAM_TF_MESSAGE_HASH,
    )


def test_a_late_listener_reads_the_tree_placed_on_the_tiles(ros_context, executor):
    from nav_msgs.msg import Path as PathMsg
    from pathsc_msgs.msg import DeltaCommand, PlanStats
    from tf2_msgs.msg import TFMessage

    from pathsc.config import SystemConfig
    from pathsc_ros.qos import LATCHED, LATEST, TF_QOS, TF_STATIC_LISTENER_QOS

    config = SystemConfig(
        codec="deit_sc", grid_n=2, map_size=750, metres_per_pixel=0.5, timeout_s=60.0
    )
    observer = observer_node(ros_context, executor)
    moving = collect(observer, TFMessage, "/tf", TF_QOS)
    paths = collect(observer, PathMsg, "/ugv/path", LATEST)
    stats = collect(observer, PlanStats, "/ugv/plan_stats", LATEST)
    commands = collect(observer, DeltaCommand, "/uav_0/delta", LATCHED)
    start_nodes(executor, ros_context, config)
    assert spin_until(executor, lambda: moving and paths, timeout_s=120)
    # Joined after every UAV published its transforms: latched, they reach it all the same
    static = collect(observer, TFMessage, "/tf_static", TF_STATIC_LISTENER_QOS)
    assert spin_until(executor, lambda: len(static) >= 4, timeout_s=20)
    tree = {t.child_frame_id: t for message in static for t in message.transforms}
    children = {
        f"uav_{k}{part}" for k in range(4) for part in ("", "/camera", "/camera_optical_frame")
    }
    assert set(tree) == children
    tile_m = 375 * 0.5  # 750 px in 2 x 2 tiles, 0.5 m/px
    for k in range(4):
        row, col = divmod(k, 2)
        uav = tree[f"uav_{k}"]
        assert uav.header.frame_id == "map"
        t = uav.transform.translation
        # x east from the west edge, y north from the south edge (REP 103), 120 m up
        assert (t.x, t.y, t.z) == ((col + 0.5) * tile_m, (2 - row - 0.5) * tile_m, 120.0)
        camera = tree[f"uav_{k}/camera"]
        assert camera.header.frame_id == f"uav_{k}"
        optical = tree[f"uav_{k}/camera_optical_frame"]
        assert optical.header.frame_id == f"uav_{k}/camera"
        r = optical.transform.rotation
        q = (r.x, r.y, r.z, r.w)
        # The optical frame looks down (z), its x is east (image columns), y south (rows)
        assert np.allclose(_rotate(q, (0, 0, 1)), (0, 0, -1))
        assert np.allclose(_rotate(q, (1, 0, 0)), (1, 0, 0))
        assert np.allclose(_rotate(q, (0, 1, 0)), (0, -1, 0))
    # What has no place carries no frame: the statistics and the δ commands
    assert stats and all(s.header.frame_id == "" for s in stats)
    assert commands and all(c.header.frame_id == "" for c in commands)
    # The UGV where its route starts, on the ground, in the map frame
    base = [t for m in moving for t in m.transforms if t.child_frame_id == "ugv/base_link"]
    assert base and base[0].header.frame_id == "map"
    first = paths[0].poses[0].pose.position
    position = base[0].transform.translation
    assert (position.x, position.y, position.z) == (first.x, first.y, 0.0)
