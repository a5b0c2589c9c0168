"""Topic names and frame ids every node and tool agrees on (light: no rclpy)."""

from __future__ import annotations


def camera_frame(uav_id: int) -> str:
    """The frame of UAV k's tiles. A frame names a place, never an epoch: epochs live in the
    packets' own fields and the UAV's count of captures (see :mod:`uav_encoder_node.node`)."""
    return f"uav_{uav_id}/camera"


def uav_topic(uav_id: int, name: str) -> str:
    return f"/uav_{uav_id}/{name}"
