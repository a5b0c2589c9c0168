"""Start one rclpy participant and report, as JSON, what it opened on this machine.

Used by tests to show that the DDS environment is in force, not just set: the UDP ports the
process bound and the Fast DDS shared-memory segments it created.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import rclpy


def _socket_inodes() -> set[int]:
    inodes = set()
    for fd in Path("/proc/self/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    return inodes


def _bound_udp_ports(inodes: set[int]) -> list[int]:
    ports = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        lines = Path(table).read_text().splitlines()[1:] if Path(table).exists() else []
        for line in lines:
            fields = line.split()
            if int(fields[9]) in inodes:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return sorted(ports)


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("dds_probe")
    # Only the segments this process maps: other DDS processes may create theirs meanwhile.
    mapped = {
        line.split()[-1]
        for line in Path("/proc/self/maps").read_text().splitlines()
        if "/dev/shm/fastrtps_" in line
    }
    segments = [
        Path(p).stat().st_size for p in mapped if Path(p).exists() and "port" not in Path(p).name
    ]
    report = {
        "udp_ports": _bound_udp_ports(_socket_inodes()),
        "shm_segment_bytes": sorted(segments),
        "domain_id": int(os.environ.get("ROS_DOMAIN_ID", "0")),
        "discovery_range": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"),
    }
    node.destroy_node()
    rclpy.shutdown()
    print(json.dumps(report), flush=True)


if __name__ == "__main__":
    main()
