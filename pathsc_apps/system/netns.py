"""Two hosts on one machine: network namespaces joined by a veth pair, optionally lossy.

Used by the multi-host test and ``scripts/bench.py multihost``. Needs root and ``ip``/``tc``.
Addresses live only inside the namespaces (10.77.0.1 and 10.77.0.2 by default); nothing is
routed anywhere else. Everything created is removed on exit, also when the body fails.

Loss: this kernel has no ``netem`` and no ``gact`` action, but it has ``cls_bpf``. A classic
BPF program on each end's egress (a ``clsact`` qdisc, direct-action mode) draws the kernel's
per-packet random number (``ld rand``) and returns TC_ACT_SHOT for a share ``loss`` of the
frames, TC_ACT_OK for the rest: independent random loss of that probability, each way.
Delay would need ``netem``; :func:`delay_supported` says whether it is there.
"""

from __future__ import annotations

import shutil
import subprocess
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

SKF_AD_RANDOM = 0xFFFFF000 + 56  # SKF_AD_OFF + SKF_AD_RANDOM, as an unsigned 32-bit k
TC_ACT_OK, TC_ACT_SHOT = 0, 2


class NamespaceError(RuntimeError):
    """Namespaces, veth pairs or filters could not be set up here."""


@dataclass(frozen=True)
class Link:
    """Two namespaces and their addresses on the veth pair between them."""

    a: str
    b: str
    address_a: str
    address_b: str

    def interface(self, namespace: str) -> str:
        """The veth end inside ``namespace`` (``psa<tag>`` or ``psb<tag>``)."""
        side = "a" if namespace == self.a else "b"
        return f"ps{side}{namespace.rsplit('_', 1)[1]}"

    def exec(self, namespace: str, command: list[str]) -> list[str]:
        """``command`` run inside ``namespace``."""
        return ["ip", "netns", "exec", namespace, *command]


def _run(*command: str) -> None:
    result = subprocess.run(command, capture_output=True, text=True, timeout=30)
    if result.returncode != 0:
        raise NamespaceError(f"{' '.join(command)}: {result.stderr.strip() or result.returncode}")


def random_drop_bytecode(loss: float) -> str:
    """cBPF for ``tc filter ... bpf da bytecode``: drop a frame with probability ``loss``."""
    if not 0.0 < loss < 1.0:
        raise ValueError(f"loss must be in (0, 1), not {loss}")
    threshold = round(loss * 2**32)
    program = [
        (0x20, 0, 0, SKF_AD_RANDOM),  # A = random u32
        (0x35, 1, 0, threshold),  # A >= threshold: keep (skip the drop)
        (0x06, 0, 0, TC_ACT_SHOT),
        (0x06, 0, 0, TC_ACT_OK),
    ]
    return ",".join([str(len(program))] + [" ".join(map(str, op)) for op in program])


def available() -> str | None:
    """Why namespaces cannot be made here, or None when they can."""
    if shutil.which("ip") is None or shutil.which("tc") is None:
        return "needs the ip and tc tools"
    try:
        with veth_pair():
            pass
    except NamespaceError as error:
        return f"cannot create network namespaces: {error}"
    return None


def delay_supported() -> bool:
    config = Path("/proc/config.gz")
    if not config.exists():
        return False
    import gzip

    return "CONFIG_NET_SCH_NETEM=y" in gzip.decompress(config.read_bytes()).decode()


@contextmanager
def veth_pair(loss: float = 0.0, subnet: str = "10.77.0") -> Iterator[Link]:
    """Namespaces ``a`` and ``b`` joined by a veth pair, each end dropping ``loss`` of its
    outgoing frames; removed on exit."""
    tag = uuid.uuid4().hex[:6]
    link = Link(f"pathsc_a_{tag}", f"pathsc_b_{tag}", f"{subnet}.1", f"{subnet}.2")
    ends = {namespace: link.interface(namespace) for namespace in (link.a, link.b)}
    created: list[str] = []
    try:
        for namespace in (link.a, link.b):
            _run("ip", "netns", "add", namespace)
            created.append(namespace)
        _run("ip", "link", "add", ends[link.a], "type", "veth", "peer", "name", ends[link.b])
        for namespace, address in ((link.a, link.address_a), (link.b, link.address_b)):
            end = ends[namespace]
            _run("ip", "link", "set", end, "netns", namespace)
            inside = ["ip", "netns", "exec", namespace]
            _run(*inside, "ip", "addr", "add", f"{address}/24", "dev", end)
            _run(*inside, "ip", "link", "set", end, "up", "multicast", "on")
            _run(*inside, "ip", "link", "set", "lo", "up")
            if loss > 0:
                _run(*inside, "tc", "qdisc", "add", "dev", end, "clsact")
                program = random_drop_bytecode(loss)
                _run(*inside, "tc", "filter", "add", "dev", end, "egress", "bpf", "da",
                     "bytecode", program)  # fmt: skip
        yield link
    finally:
        for namespace in created:  # deleting a namespace deletes its veth end, and the pair
            subprocess.run(["ip", "netns", "delete", namespace], capture_output=True, timeout=30)
