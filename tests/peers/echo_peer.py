"""A separate process that echoes SemanticPacket and DeltaCommand messages back.

Run by tests: ``python echo_peer.py``; it prints ``ready`` once its endpoints exist.
"""

from __future__ import annotations

import sys

import rclpy
from pathsc_msgs.msg import DeltaCommand, SemanticPacket
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("echo_peer")
    packet_out = node.create_publisher(SemanticPacket, "echo/packet_out", 10)
    delta_out = node.create_publisher(DeltaCommand, "echo/delta_out", 10)
    node.create_subscription(SemanticPacket, "echo/packet_in", packet_out.publish, 10)
    node.create_subscription(DeltaCommand, "echo/delta_in", delta_out.publish, 10)
    print("ready", flush=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(0)


if __name__ == "__main__":
    main()
