"""QoS profiles of the Path-SC topics."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Packets and tiles: every one matters for its epoch; a burst of 16 must not overflow.
STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=32,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# δ commands: latched, so a UAV that (re)starts gets the latest one and rejoins the loop.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# Maps and results: large; only the newest is of interest.
LATEST = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# /diagnostics: rclpy's default profile, as ROS's diagnostic tools publish it.
DIAGNOSTICS_QOS = QoSProfile(depth=10)
# The traversability grid: latched like nav2's /map (RViz's map display and nav2's static
# layer subscribe TRANSIENT_LOCAL and get the last grid when they join).
MAP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
