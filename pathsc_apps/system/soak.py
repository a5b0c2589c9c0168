"""``scripts/bench.py soak --seconds 600``: the single-process ROS system left running.

The whole system (16 UAVs, Path-SC, 12 dB AWGN, event pacing, side information over the
ideal capacity-bound code) spins on one executor in this process; every minute the soak
records the epochs planned, the tiles missing from planned maps, every node's dropped inputs
(by cause) and this process's resident memory. A tile the channel itself destroyed
(``tile_lost_on_channel``) is physics, not a fault of the system; the goal counts the others.
Memory growth is the slope of a least-squares line through the minutes after warm-up (the
first three, in which allocators and caches fill), in MB per minute.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from pathsc.config import SystemConfig
from pathsc_ros.environment import APP_DOMAINS, apply_ros_environment, claim_domain_id
from pathsc_ros.names import UGV_PLAN_STATS

WARMUP_MINUTES = 3
GOAL_RSS_MB_PER_MIN = 0.5


def rss_mb() -> float:
    """This process's resident set (VmRSS), MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def growth_mb_per_min(samples: list[tuple[float, float]]) -> float | None:
    """Least-squares slope of (minute, MB) samples after warm-up; None with too few."""
    after = [(m, mb) for m, mb in samples if m >= WARMUP_MINUTES]
    if len(after) < 2:
        return None
    minutes, mb = np.array(after).T
    return float(np.polyfit(minutes, mb, 1)[0])


def _drops(nodes: list) -> Counter[str]:
    """Every node's dropped inputs, by cause."""
    drops = Counter[str]()
    for node in nodes:
        drops.update(node.drops.counts)
    return drops


def soak(seconds: float = 600.0) -> dict:
    from pathsc_msgs.msg import PlanStats

    from pathsc_apps.system.composition import InProcessSystem

    apply_ros_environment(domain_id=claim_domain_id(*APP_DOMAINS))
    config = SystemConfig(timeout_s=10.0, digital_link="capacity_bound")
    minutes: list[dict] = []
    with InProcessSystem(config, "soak_observer") as system:
        # (epoch, tiles missing) only: keeping the messages would grow this process itself.
        stats = system.collect(
            PlanStats, UGV_PLAN_STATS, transform=lambda m: (m.epoch, m.tiles_missing)
        )
        start = time.monotonic()
        next_sample = start
        while (now := time.monotonic()) < start + seconds:
            if now >= next_sample:
                drops = _drops(system.nodes)
                minutes.append(
                    {
                        "minute": round((now - start) / 60, 2),
                        "epochs": len(stats),
                        "tiles_missing": sum(missing for _, missing in stats),
                        "drops": sum(drops.values()),
                        "rss_mb": round(rss_mb(), 1),
                    }
                )
                print(f"[soak] {minutes[-1]}", file=sys.stderr, flush=True)
                next_sample += 60.0
            system.executor.spin_once(timeout_sec=0.02)
        drops = _drops(system.nodes)
        epochs = [epoch for epoch, _ in stats]
        missing = sum(m for _, m in stats)
        final_rss = rss_mb()
    on_channel = drops.pop("tile_lost_on_channel", 0)
    samples = [(m["minute"], m["rss_mb"]) for m in minutes] + [(seconds / 60, final_rss)]
    growth = growth_mb_per_min(samples)
    return {
        "system": "single process, 16 UAVs, Path-SC, awgn 12 dB, event pacing, capacity_bound",
        "seconds": seconds,
        "epochs_planned": len(epochs),
        "epochs_skipped": (max(epochs) - min(epochs) + 1 - len(set(epochs))) if epochs else 0,
        "tiles_missing": missing,
        "tiles_lost_on_channel": on_channel,
        "tiles_lost_in_system": missing - on_channel,
        "drops": dict(drops),
        "per_minute": minutes,
        "rss_mb_final": round(final_rss, 1),
        "warmup_minutes": WARMUP_MINUTES,
        "rss_growth_mb_per_min_after_warmup": growth,
        "goal_rss_growth_mb_per_min": GOAL_RSS_MB_PER_MIN,
        "goal_met": bool(
            epochs
            and missing == on_channel
            and not drops
            and growth is not None
            and growth < GOAL_RSS_MB_PER_MIN
        ),
    }
