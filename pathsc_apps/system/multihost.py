"""The system split across two hosts: ``--role uav`` in one network namespace, ``--role ugv``
in the other, UDP only (the deployment DDS profile), over a veth pair that may lose packets.

:func:`run_split` runs one such loop and measures it: epochs planned and their tiles, the
median epoch, the bytes the UAV host sent (its veth end's counter) and the payload the
packets claimed. With ``images=True`` the UAVs take their tiles from ``/uav_<k>/image``,
replayed from a tile bag on the UGV host, so that 421 KB images cross the lossy link too.
``scripts/bench.py multihost`` and ``tests/test_multihost.py`` use it.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

from pathsc_apps.system.netns import Link, delay_supported, veth_pair
from pathsc_ros.environment import DDS_PROFILES

ROOT = Path(__file__).resolve().parents[2]
DOMAIN_ID = 77  # inside the namespaces only: no other participant can hear it
PROGRESS = re.compile(r"\] epoch (\d+): (\d+) tiles, ([\d.]+) kb")


@dataclass(frozen=True)
class SplitRun:
    epochs: list[int]
    tiles: list[int]
    epoch_ms: float  # median interval between planned epochs, after the first two
    intervals_ms: list[float]  # every such interval, to pool repeated runs
    incomplete_share: float
    bytes_per_epoch: float  # what the UAV host's veth end sent, per planned epoch
    payload_bytes_per_epoch: float  # what the packets claim (data volume), per epoch
    fragment_sends_per_fragment: float | None = None  # with ``capture``: 1.0 = each sent once


# How the hosts find each other: SUBNET discovery (multicast), SUBNET with the other host in
# ROS_STATIC_PEERS too, or the LOCALHOST default with the static peer (what the issue tried).
DISCOVERY = {
    "subnet": ("SUBNET", False),
    "subnet_static_peers": ("SUBNET", True),
    "localhost_static_peers": ("LOCALHOST", True),
}


def _environment(profile: str, discovery: str = "subnet", peer: str = "") -> dict[str, str]:
    discovery_range, with_peer = DISCOVERY[discovery]
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("ROS_DOMAIN_ID", "ROS_STATIC_PEERS", "ROS_AUTOMATIC_DISCOVERY_RANGE")
    }
    env.update(
        ROS_AUTOMATIC_DISCOVERY_RANGE=discovery_range,
        ROS_DOMAIN_ID=str(DOMAIN_ID),
        FASTRTPS_DEFAULT_PROFILES_FILE=str(DDS_PROFILES[profile]),
    )
    if with_peer:
        env["ROS_STATIC_PEERS"] = peer
    return env


def _tx_bytes(link: Link, namespace: str) -> int:
    out = subprocess.run(
        link.exec(namespace, ["cat", "/proc/net/dev"]), capture_output=True, text=True, timeout=10
    ).stdout
    return sum(
        int(line.split(":")[1].split()[8])
        for line in out.splitlines()
        if ":" in line and line.split(":")[0].strip().startswith("ps")
    )


def run_split(
    loss: float = 0.0,
    epochs: int = 22,
    profile: str = "deployment",
    images: bool = False,
    timeout_s: float = 200.0,
    discovery: str = "subnet",
    capture: bool = False,
) -> SplitRun:
    """One closed loop split over two namespaces; raises ``RuntimeError`` if it never closes.
    ``discovery``: a key of :data:`DISCOVERY` (each host's static peer is the other);
    ``capture``: count the UAV host's RTPS fragment sends
    (:mod:`pathsc_apps.system.rtps_capture`)."""
    common = [
        "--codec", "jpeg", "--digital-link", "capacity_bound", "--single-process",
        "--domain-id", str(DOMAIN_ID), "--dds-profile", profile, "--timeout-s", "5",
    ]  # fmt: skip
    if images:
        common += ["--map-source", "topic"]
    script = str(ROOT / "scripts" / "run_system")
    with tempfile.TemporaryDirectory() as scratch, veth_pair(loss=loss) as link:
        env_a = _environment(profile, discovery, link.address_b)
        env = _environment(profile, discovery, link.address_a)  # the UGV host's
        capturing = None
        if capture:
            capturing = subprocess.Popen(
                link.exec(link.a, [sys.executable, "-m", "pathsc_apps.system.rtps_capture",
                                   link.interface(link.a), str(Path(scratch) / "capture.json")]),
                cwd=ROOT,
            )  # fmt: skip
        bag = Path(scratch) / "tiles"
        if images:
            subprocess.run(
                # Two spare epochs: tiles sent before the UGV host subscribed are lost.
                [str(ROOT / "scripts" / "make_tile_bag"), str(bag), "--epochs", str(epochs + 2)],
                check=True,
                capture_output=True,
                timeout=300,
            )
        ugv = subprocess.Popen(
            link.exec(link.b, [script, "--role", "ugv", "--epochs", str(epochs),
                               "--max-seconds", str(timeout_s), *common]),
            env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        uav = subprocess.Popen(
            link.exec(link.a, [script, "--role", "uav", "--max-seconds", str(timeout_s + 30),
                               *common]),
            env=env_a, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        replay = None
        if images:
            replay = subprocess.Popen(
                link.exec(link.b, [str(ROOT / "scripts" / "replay_bag"), str(bag),
                                   "--as-fast-as-consumed", "--consume-timeout-s", "10",
                                   "--discovery-timeout-s", "60"]),
                env=env, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL, text=True,
            )  # fmt: skip
        sent_before = _tx_bytes(link, link.a)
        rows: list[tuple[float, int, int, float]] = []
        try:
            assert ugv.stderr is not None
            for line in ugv.stderr:
                if match := PROGRESS.search(line):
                    epoch, tiles, kb = match.groups()
                    rows.append((time.monotonic(), int(epoch), int(tiles), float(kb)))
                    print(f"[multihost] loss {loss:.0%}: {line.strip()}", file=sys.stderr)
            ugv.wait(timeout=60)
            sent = _tx_bytes(link, link.a) - sent_before
        finally:
            for process in (replay, uav, ugv, capturing):
                if process is not None and process.poll() is None:
                    process.terminate()
                    try:
                        process.wait(timeout=30)
                    except subprocess.TimeoutExpired:
                        process.kill()
        captured = json.loads((Path(scratch) / "capture.json").read_text()) if capturing else None
    if len(rows) < 4:
        raise RuntimeError(f"the split loop planned {len(rows)} epochs (loss {loss})")
    stamps = [r[0] for r in rows]
    intervals = [(b - a) * 1e3 for a, b in pairwise(stamps[2:])]
    tiles = [r[2] for r in rows]
    return SplitRun(
        epochs=[r[1] for r in rows],
        tiles=tiles,
        epoch_ms=statistics.median(intervals),
        intervals_ms=intervals,
        fragment_sends_per_fragment=(
            captured["fragment_sends"] / captured["fragments"] if captured else None
        ),
        incomplete_share=sum(t < 16 for t in tiles) / len(tiles),
        bytes_per_epoch=sent / len(rows),
        payload_bytes_per_epoch=statistics.mean(r[3] for r in rows) * 1e3 / 8,
    )


@dataclass(frozen=True)
class Pooled:
    """Repeated runs of one link, pooled: the median of every epoch interval of all runs."""

    runs: list[SplitRun]

    @property
    def epoch_ms(self) -> float:
        return statistics.median(i for run in self.runs for i in run.intervals_ms)

    @property
    def incomplete_share(self) -> float:
        tiles = [t for run in self.runs for t in run.tiles]
        return sum(t < 16 for t in tiles) / len(tiles)


def _clean_and_lossy(loss: float, epochs: int, repeats: int, images: bool) -> tuple[Pooled, Pooled]:
    """Clean and lossy runs taken in turns, so that both see the same machine conditions: one
    pair of runs varied by ±15 % in clean epoch time alone on this 2-core machine."""
    clean: list[SplitRun] = []
    lossy: list[SplitRun] = []
    for _ in range(repeats):
        clean.append(run_split(0.0, epochs, images=images))
        lossy.append(run_split(loss, epochs, images=images))
    return Pooled(clean), Pooled(lossy)


def multihost(loss: float = 0.02, epochs: int = 40, repeats: int = 3) -> dict:
    """``scripts/bench.py multihost``: clean and lossy links, semantic packets and images."""
    clean, lossy = _clean_and_lossy(loss, epochs, repeats, images=False)
    image_clean, image_lossy = _clean_and_lossy(loss, epochs, repeats, images=True)
    shipped = run_split(loss, epochs, profile="network")
    # Bytes on the wire by discovery mode, each fragment's sends counted on the UAV host.
    wire = {mode: run_split(0.0, epochs, discovery=mode, capture=True) for mode in DISCOVERY}

    def ratios(a: Pooled, b: Pooled) -> list[float]:
        return [y.epoch_ms / x.epoch_ms for x, y in zip(a.runs, b.runs, strict=True)]

    return {
        "setup": "two network namespaces, veth pair, --role uav | --role ugv --single-process, "
        "JPEG over the capacity-bound code, UDP only; loss by a cls_bpf random drop each way; "
        "clean and lossy runs in turns, epoch intervals of all repeats pooled",
        "loss_each_way": loss,
        "epochs_per_run": epochs,
        "repeats": repeats,
        "clean_epoch_ms": clean.epoch_ms,
        "loss_epoch_ms": lossy.epoch_ms,
        "loss_over_clean": lossy.epoch_ms / clean.epoch_ms,
        "loss_over_clean_per_repeat": ratios(clean, lossy),
        "loss_incomplete_share": lossy.incomplete_share,
        "shipped_network_profile_loss_epoch_ms": shipped.epoch_ms,
        "shipped_network_profile_loss_incomplete_share": shipped.incomplete_share,
        "image_clean_epoch_ms": image_clean.epoch_ms,
        "image_loss_epoch_ms": image_lossy.epoch_ms,
        "image_loss_over_clean": image_lossy.epoch_ms / image_clean.epoch_ms,
        "image_loss_over_clean_per_repeat": ratios(image_clean, image_lossy),
        "image_loss_incomplete_share": image_lossy.incomplete_share,
        "delay_epoch_ms": None,
        "delay_skipped": None if delay_supported() else "this kernel has no netem qdisc",
        "bytes_per_epoch": statistics.mean(r.bytes_per_epoch for r in clean.runs),
        "payload_bytes_per_epoch": statistics.mean(r.payload_bytes_per_epoch for r in clean.runs),
        "bytes_over_payload": statistics.mean(
            r.bytes_per_epoch / r.payload_bytes_per_epoch for r in clean.runs
        ),
        "loss_bytes_per_epoch": statistics.mean(r.bytes_per_epoch for r in lossy.runs),
        "captured_runs": "clean link, one run per discovery mode, RTPS DATA_FRAG sends counted",
        **{f"{mode}_bytes_per_epoch": run.bytes_per_epoch for mode, run in wire.items()},
        **{
            f"{mode}_fragment_sends_per_fragment": run.fragment_sends_per_fragment
            for mode, run in wire.items()
        },
        "localhost_static_peers_bytes_over_subnet": wire["localhost_static_peers"].bytes_per_epoch
        / wire["subnet"].bytes_per_epoch,
        "goal_incomplete_share": 0.01,
        "goal_loss_over_clean": 1.25,
    }
