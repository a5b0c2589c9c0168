"""What crosses one network interface, RTPS fragment by fragment (``python -m`` this module,
run inside a network namespace as root; :mod:`pathsc_apps.system.multihost` starts it).

An ``AF_PACKET`` socket sees every frame the interface sends. For each RTPS ``DATA_FRAG``
submessage it records the writer, the sample's sequence number, the first fragment and the
destination address and port; the same key seen twice is the same fragment sent twice. This
is how we found why ``ROS_STATIC_PEERS`` with LOCALHOST discovery costs about twice the
bytes of SUBNET discovery: every fragment leaves twice, to the same reader at the same
address (``docs/bench/multihost.json``, ``*_fragment_sends_per_fragment``).

Writes ``{"bytes_out", "fragment_sends", "fragments"}`` as JSON to the given file on SIGTERM.
"""

from __future__ import annotations

import json
import signal
import socket
import struct
import sys
from collections import Counter
from pathlib import Path

DATA_FRAG = 0x16
PACKET_OUTGOING = 4
RTPS_HEADER = 20  # "RTPS", version, vendor, GUID prefix


def fragments_of(frame: bytes) -> list[tuple[str, int, str, int, int]]:
    """(destination, port, writer, sequence number, first fragment) of each DATA_FRAG in an
    Ethernet frame carrying IPv4/UDP/RTPS; [] for any other frame."""
    if len(frame) < 42 or frame[12:14] != b"\x08\x00" or frame[23] != 17:
        return []
    udp = 14 + (frame[14] & 0x0F) * 4
    destination = socket.inet_ntoa(frame[30:34])
    (port,) = struct.unpack("!H", frame[udp + 2 : udp + 4])
    payload = frame[udp + 8 :]
    if payload[:4] != b"RTPS":
        return []
    found = []
    offset = RTPS_HEADER
    while offset + 4 <= len(payload):
        kind, flags = payload[offset], payload[offset + 1]
        order = "<" if flags & 1 else ">"
        (length,) = struct.unpack(order + "H", payload[offset + 2 : offset + 4])
        if kind == DATA_FRAG and offset + 28 <= len(payload):
            writer = payload[offset + 12 : offset + 16].hex()
            high, low, first = struct.unpack(order + "iII", payload[offset + 16 : offset + 28])
            found.append((destination, port, writer, (high << 32) | low, first))
        offset += len(payload) - offset if length == 0 else 4 + length
    return found


def main(argv: list[str] | None = None) -> int:
    interface, out = (argv or sys.argv[1:])[:2]
    stopped = False

    def stop(*_: object) -> None:
        nonlocal stopped
        stopped = True

    signal.signal(signal.SIGTERM, stop)
    sends: Counter[tuple[str, int, str, int, int]] = Counter()
    bytes_out = 0
    with socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(0x0003)) as sock:
        sock.bind((interface, 0))
        sock.settimeout(0.2)
        while not stopped:
            try:
                frame, address = sock.recvfrom(65535)
            except (TimeoutError, InterruptedError):
                continue
            if address[2] == PACKET_OUTGOING:
                bytes_out += len(frame)
                sends.update(fragments_of(frame))
    result = {
        "bytes_out": bytes_out,
        "fragment_sends": sum(sends.values()),
        "fragments": len(sends),
    }
    Path(out).write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
