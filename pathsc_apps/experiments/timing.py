"""Timing helpers shared by benchmarks and the per-epoch statistics."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable


def median_ms(function: Callable[[], object], repeats: int = 15, warmup: int = 2) -> float:
    """Median wall time of ``function()`` in milliseconds over ``repeats`` calls."""
    for _ in range(warmup):
        function()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        samples.append((time.perf_counter() - start) * 1e3)
    return statistics.median(samples)


def limit_to_one_core() -> None:
    """Pin the numeric libraries to one thread, as the benchmarks' goals are per core."""
    import cv2

    cv2.setNumThreads(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # the planning benchmark does not need torch
        pass


# The instruction sets that decide which kernels the numeric libraries can run: the UGV
# bench's epoch took 101 ms on one CPU and 315 ms on this AVX2-only one, whose float32
# products ran 7x slower, so a benchmark figure means little without them.
SIMD_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "avx512_vnni", "amx_bf16", "amx_tile")


def cpu_facts(cpuinfo: str) -> dict:
    """The first processor's model, family and SIMD flags from ``/proc/cpuinfo`` text; a
    field the text lacks (other architectures name them differently) is ``None``."""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            if fields:
                break  # the first processor's block is enough: every core is the same
            continue
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    flags = set(fields["flags"].split()) if "flags" in fields else None
    return {
        "cpu": fields.get("model name"),
        "cpu_family": fields.get("cpu family"),
        "cpu_model": fields.get("model"),
        "simd": None if flags is None else [f for f in SIMD_FLAGS if f in flags],
    }


def machine_facts(cpuinfo_path: str = "/proc/cpuinfo") -> dict:
    """What a benchmark JSON records of the machine it ran on."""
    try:
        with open(cpuinfo_path, encoding="utf-8") as file:
            facts = cpu_facts(file.read())
    except OSError:
        facts = cpu_facts("")
    return {"arch": platform.machine(), "logical_cpus": os.cpu_count(), **facts}
