"""``scripts/bench.py system``: closed-loop epoch latency over ROS and without it.

One epoch = the interval between consecutive PlanStats in the event-paced closed loop (16
UAVs, Path-SC, 12 dB AWGN), median over epochs after warm-up; the direct figure is
:meth:`pathsc.pipeline.DirectPipeline.run_epoch` on the same map in this process.

The single-process system and the direct pipeline take turns in one process: a block of ROS
epochs, then a block of direct ones while the executor is not spun (which pauses the whole
system), and so on. On a shared machine whose speed drifts by ±10 % within minutes, that
makes their ratio a comparison under the same conditions. Only intervals inside a block
count, so a pause never lands in a ROS epoch.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from itertools import pairwise
from pathlib import Path

from pathsc.config import SystemConfig
from pathsc.maps import generate_map
from pathsc.pipeline import DirectPipeline
from pathsc_apps.experiments.timing import limit_to_one_core
from pathsc_ros.environment import APP_DOMAINS, apply_ros_environment, claim_domain_id
from pathsc_ros.names import UGV_PLAN_STATS

ROOT = Path(__file__).resolve().parents[2]
SINGLE_PROCESS_EXECUTOR = "events"


def _intervals_ms(stamps: list[float]) -> list[float]:
    return [(b - a) * 1e3 for a, b in pairwise(stamps)]


def single_process_and_direct(rounds: int, epochs: int, warmup: int) -> tuple[float, float]:
    """Median epoch (ms) of the one-executor ROS system and of the direct pipeline."""
    from pathsc_msgs.msg import PlanStats

    from pathsc_apps.system.composition import InProcessSystem

    image = generate_map(1500, seed=0).image
    pipeline = DirectPipeline(image.shape[:2], SystemConfig())

    def direct_epoch() -> float:
        start = time.perf_counter()
        pipeline.run_epoch(image)
        return (time.perf_counter() - start) * 1e3

    for _ in range(warmup):
        direct_epoch()
    ros, direct = [], []
    with InProcessSystem(
        SystemConfig(timeout_s=60.0), "bench_observer", SINGLE_PROCESS_EXECUTOR
    ) as system:
        stamps = system.collect(PlanStats, UGV_PLAN_STATS, transform=lambda _: time.perf_counter())
        system.spin_until(lambda: len(stamps) >= warmup, timeout_s=300, period_s=0.01)
        for _ in range(rounds):
            first = len(stamps)
            system.spin_until(
                lambda first=first: len(stamps) >= first + epochs + 1,
                timeout_s=300,
                period_s=0.01,
            )
            ros += _intervals_ms(stamps[first:])
            direct += [direct_epoch() for _ in range(epochs)]
    return statistics.median(ros), statistics.median(direct)


def multi_process(epochs: int, warmup: int) -> float:
    """Through scripts/run_system, one process per node; epochs timed from its log lines."""
    command = [
        str(ROOT / "scripts" / "run_system"),
        "--epochs",
        str(warmup + epochs + 1),
        "--max-seconds",
        "400",
    ]
    process = subprocess.Popen(
        command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True
    )
    stamps = []
    for line in process.stderr:
        if line.startswith("[run_system] epoch "):
            stamps.append(time.perf_counter())
    process.wait(timeout=60)
    gaps = _intervals_ms(stamps[warmup:])
    return statistics.median(gaps) if gaps else float("nan")


def system(rounds: int = 4, epochs: int = 4, warmup: int = 2) -> dict:
    apply_ros_environment(domain_id=claim_domain_id(*APP_DOMAINS))
    limit_to_one_core()
    result = {
        "uavs": 16,
        "codec": "path_sc",
        "channel": "awgn 12 dB",
        "rounds": rounds,
        "epochs_per_round": epochs,
        "warmup": warmup,
        "single_process_executor": SINGLE_PROCESS_EXECUTOR,
        "python": sys.version.split()[0],
    }
    ros_single, direct = single_process_and_direct(rounds, epochs, warmup)
    result["epoch_ms_direct"] = direct
    result["epoch_ms_ros_single"] = ros_single
    result["epoch_ms_ros_multi"] = multi_process(rounds * epochs, warmup)
    result["ros_overhead_ratio"] = ros_single / direct
    result["goal_ros_overhead_ratio"] = 1.10
    result["goal_met"] = result["ros_overhead_ratio"] <= 1.10
    return result
