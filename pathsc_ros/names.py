"""Topic names and frame ids every node and tool agrees on (light: no rclpy)."""

from __future__ import annotations

import re

_EPOCH_FRAME = re.compile(r"pathsc_epoch_(\d+)$")


def epoch_frame_id(epoch: int) -> str:
    """Tiles carry their epoch in ``header.frame_id`` so that every UAV agrees on it."""
    return f"pathsc_epoch_{epoch}"


def parse_epoch(frame_id: str) -> int | None:
    match = _EPOCH_FRAME.search(frame_id)
    return int(match.group(1)) if match else None


def uav_topic(uav_id: int, name: str) -> str:
    return f"/uav_{uav_id}/{name}"
