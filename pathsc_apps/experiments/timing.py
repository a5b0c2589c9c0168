"""Timing helpers shared by benchmarks and the per-epoch statistics."""

from __future__ import annotations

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
