"""``scripts/bench.py system``: closed-loop epoch latency over ROS and without it.

One epoch = the interval between consecutive PlanStats in the event-paced closed loop (16
UAVs, Path-SC, 12 dB AWGN), median over epochs after warm-up; the direct figure is
:meth:`pathsc.pipeline.DirectPipeline.run_epoch` on the same map in this process.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

from pathsc.maps import generate_map
from pathsc.pipeline import DirectPipeline, SystemConfig
from pathsc.timing import limit_to_one_core
from pathsc_ros.environment import apply_ros_environment, claim_domain_id

ROOT = Path(__file__).resolve().parents[1]


def _intervals(stamps: list[float], warmup: int) -> float:
    gaps = [b - a for a, b in zip(stamps[warmup:], stamps[warmup + 1 :], strict=False)]
    return statistics.median(gaps) * 1e3 if gaps else float("nan")


def single_process(epochs: int, warmup: int) -> float:
    from pathsc_msgs.msg import PlanStats

    from pathsc_ros.system import InProcessSystem, SystemParams

    with InProcessSystem(SystemParams(decoder_timeout_s=60.0), "bench_observer") as system:
        stamps = system.collect(
            PlanStats, "/ugv/plan_stats", transform=lambda _: time.perf_counter()
        )
        system.spin_until(lambda: len(stamps) >= warmup + epochs + 1, timeout_s=300, period_s=0.01)
    return _intervals(stamps, warmup)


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
    return _intervals(stamps, warmup)


def direct(epochs: int, warmup: int) -> float:
    image = generate_map(1500, seed=0).image
    pipeline = DirectPipeline(image.shape[:2], SystemConfig())
    times = [pipeline.run_epoch(image).epoch_ms for _ in range(warmup + epochs)]
    return statistics.median(times[warmup:])


def system(epochs: int = 6, warmup: int = 2) -> dict:
    apply_ros_environment(domain_id=claim_domain_id(first=60, last=99))
    limit_to_one_core()
    result = {
        "uavs": 16,
        "codec": "path_sc",
        "channel": "awgn 12 dB",
        "epochs": epochs,
        "warmup": warmup,
        "python": sys.version.split()[0],
    }
    result["epoch_ms_direct"] = direct(epochs, warmup)
    result["epoch_ms_ros_single"] = single_process(epochs, warmup)
    result["epoch_ms_ros_multi"] = multi_process(epochs, warmup)
    result["ros_overhead_ratio"] = result["epoch_ms_ros_single"] / result["epoch_ms_direct"]
    result["goal_ros_overhead_ratio"] = 1.10
    result["goal_met"] = result["ros_overhead_ratio"] <= 1.10
    return result
