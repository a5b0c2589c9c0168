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
# Every UAV's packets on one topic (/ugv/rx_packet), written by the channel and read by the
# decoder. A single-threaded executor serves each reader one message per wait while the
# channel forwards one per UAV, so when a stalled loop let the UAVs' epoch timeouts send
# ahead, the fleet's backlog (UAVs x epochs) queues here: at STREAM's 32, epoch 0's packets
# were overwritten before the decoder read them (a map of 2 tiles of 16, whole maps after it).
# 1,024 holds 64 epochs of 16 UAVs; the history only fills while the reader lags.
FLEET_STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1024,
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
# The TF tree, as tf2 publishes it: static transforms latched (a late listener gets each
# broadcaster's last message: tf2's static broadcaster profile is this latched one), moving
# ones a reliable stream.
TF_STATIC_QOS = LATCHED
# A static listener's, as tf2's: its history holds every broadcaster's message (a keyless
# topic is one instance, so a depth of 1 would keep one UAV's transforms of 16)
TF_STATIC_LISTENER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
TF_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
