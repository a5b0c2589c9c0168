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


def _bound_udp_sockets(inodes: set[int]) -> list[tuple[str, int]]:
    """(address, port) of every UDP socket this process holds (IPv6 ones as hex)."""
    sockets = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        lines = Path(table).read_text().splitlines()[1:] if Path(table).exists() else []
        for line in lines:
            fields = line.split()
            if int(fields[9]) in inodes:
                address, port = fields[1].rsplit(":", 1)
                if len(address) == 8:  # IPv4, little-endian hex
                    address = ".".join(str(int(address[i : i + 2], 16)) for i in (6, 4, 2, 0))
                sockets.add((address, int(port, 16)))
    return sorted(sockets)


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
    sockets = _bound_udp_sockets(_socket_inodes())
    report = {
        "udp_ports": sorted({port for _, port in sockets}),
        "udp_sockets": sockets,
        "shm_segment_bytes": sorted(segments),
        "domain_id": int(os.environ.get("ROS_DOMAIN_ID", "0")),
        "discovery_range": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"),
    }
    node.destroy_node()
    rclpy.shutdown()
    print(json.dumps(report), flush=True)


if __name__ == "__main__":
    main()
