"""Helpers for tests that spin real rclpy executors."""

from __future__ import annotations

import time
from collections.abc import Callable


def spin_until(executor: object, condition: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout_s`` passes; never sleeps blind."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.05)
    return condition()
