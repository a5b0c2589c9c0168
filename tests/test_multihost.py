"""UAVs and UGV on separate hosts: two network namespaces joined by a veth pair, UDP only.

Loss is emulated on each veth end's egress by a classic-BPF random drop (cls_bpf in
direct-action mode): this kernel has neither netem nor gact (pathsc_apps/system/netns.py).
The tests skip, saying why, where namespaces cannot be created. Namespaces and processes are
removed even when a test fails (``veth_pair`` and ``run_split`` clean up in ``finally``).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from pathsc_apps.system import netns

pytestmark = pytest.mark.ros
WHY_NOT = netns.available()
needs_namespaces = pytest.mark.skipif(WHY_NOT is not None, reason=WHY_NOT or "")

# The receiver echoes probes and counts the data datagrams, until 1.5 s pass without one after
# the first (the first may wait up to 30 s on a loaded machine). Probes are not counted.
UDP_COUNT = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
# A buffer for every datagram (root may exceed rmem_max): on a loaded machine a slow reader
# would otherwise lose some to a full queue, which is not the link's loss.
s.setsockopt(socket.SOL_SOCKET, 33, 16 * 2**20)  # SO_RCVBUFFORCE (Linux), not in socket
s.bind((sys.argv[1], 9999)); s.settimeout(30.0); n = 0
try:
    while True:
        data, sender = s.recvfrom(2000)
        if data == b"probe":
            s.sendto(b"probe", sender)
        else:
            n += 1; s.settimeout(1.5)
except socket.timeout:
    print(n)
"""
# The sender first probes until one comes back, bounded at 300 tries (30 s): the exchange
# resolves both ends' neighbour (ARP) entries and shows the receiver is listening. Without it,
# one run in about 25 measured lost the first ARP request to the 2 % drop, and the kernel held
# or dropped the whole burst until its retry a second later, so the count said nothing of the
# link's loss on data frames.
UDP_SEND = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.settimeout(0.1)
for _ in range(300):
    s.sendto(b"probe", (sys.argv[1], 9999))
    try:
        if s.recv(100) == b"probe":
            break
    except socket.timeout:
        pass
else:
    sys.exit("no probe came back in 30 s")
for i in range(5000):
    s.sendto(b"x" * 100, (sys.argv[1], 9999))
    if i % 50 == 0:
        time.sleep(0.001)
"""


def _delivered(loss: float) -> int:
    with netns.veth_pair(loss=loss) as link:
        receiver = subprocess.Popen(
            link.exec(link.b, [sys.executable, "-c", UDP_COUNT, link.address_b]),
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            subprocess.run(
                link.exec(link.a, [sys.executable, "-c", UDP_SEND, link.address_b]),
                check=True,
                timeout=60,
            )
            return int(receiver.communicate(timeout=40)[0])
        finally:
            receiver.kill()
            receiver.wait(timeout=10)


@needs_namespaces
def test_the_emulated_loss_drops_its_share_and_nothing_without_it():
    assert _delivered(0.0) == 5000
    lost = 1 - _delivered(0.02) / 5000
    assert 0.012 < lost < 0.03, lost  # 2 % ± 4 binomial standard deviations


def test_the_drop_program_refuses_a_loss_that_is_not_a_probability():
    with pytest.raises(ValueError, match=r"loss must be in \(0, 1\), not 1\.5"):
        netns.random_drop_bytecode(1.5)
    assert netns.random_drop_bytecode(0.5).split(",")[2] == f"53 1 0 {2**31}"


def _rtps_frame(*submessages: bytes, port: int = 26661) -> bytes:
    """An Ethernet/IPv4/UDP frame to 10.77.0.2 carrying one RTPS message."""
    import socket
    import struct

    rtps = b"RTPS\x02\x04\x01\x0f" + bytes(12) + b"".join(submessages)
    udp = struct.pack("!HHHH", 40000, port, 8 + len(rtps), 0) + rtps
    ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 64, 17, 0,
                     socket.inet_aton("10.77.0.1"), socket.inet_aton("10.77.0.2"))  # fmt: skip
    return bytes(12) + b"\x08\x00" + ip + udp


def _data_frag(writer: bytes, sequence: int, first: int) -> bytes:
    import struct

    body = struct.pack("<HH4s4siIIHHI", 0, 28, bytes(4), writer, 0, sequence, first, 1, 1400, 9000)
    return struct.pack("<BBH", 0x16, 0x01, len(body) + 4) + body + bytes(4)


def test_the_capture_reads_each_data_frag_of_a_frame_and_nothing_else():
    from pathsc_apps.system.rtps_capture import fragments_of

    heartbeat = b"\x07\x01\x1c\x00" + bytes(28)
    frame = _rtps_frame(heartbeat, _data_frag(b"\x00\x00\x01\x03", 7, 3),
                        _data_frag(b"\x00\x00\x01\x03", 7, 4))  # fmt: skip
    assert fragments_of(frame) == [
        ("10.77.0.2", 26661, "00000103", 7, 3),
        ("10.77.0.2", 26661, "00000103", 7, 4),
    ]
    assert fragments_of(_rtps_frame(heartbeat)) == []  # no DATA_FRAG
    not_rtps = _rtps_frame(heartbeat).replace(b"RTPS", b"XXXX")
    assert fragments_of(not_rtps) == []


@needs_namespaces
@pytest.mark.parametrize(
    ("loss", "images"),
    [(0.0, False), (0.02, False), (0.02, True)],
    ids=["clean", "two_percent_loss", "image_tiles_over_two_percent_loss"],
)
def test_the_loop_closes_across_two_hosts(exclusive_launcher, loss, images):
    """Semantic packets cross the link; with ``images`` the 421 KB tiles do too (replayed
    from a bag on the UGV host to the UAVs on the other)."""
    from pathsc_apps.system.multihost import run_split

    run = run_split(loss, epochs=20, images=images)
    assert len(run.epochs) >= 20 and run.epochs == list(range(run.epochs[0], run.epochs[-1] + 1))
    assert run.incomplete_share == 0, run.tiles
    assert run.bytes_per_epoch > run.payload_bytes_per_epoch  # counted what crossed the link
    left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert "pathsc_" not in left
