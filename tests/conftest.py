"""Test-wide ROS set-up: every pytest process claims its own ROS domain before rclpy loads."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from pathsc_ros.environment import apply_ros_environment, claim_domain_id

DOMAIN_ID = claim_domain_id()
apply_ros_environment(domain_id=DOMAIN_ID)
# Tests never leave loopback, whatever the developer's shell says.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A fresh rclpy Context on this process's domain, shut down after the test."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.fixture
def exclusive_launcher() -> Iterator[None]:
    """Tests that start ``scripts/run_system`` look for leftover node processes machine-wide,
    so they run one at a time across pytest workers: a lock file, held for the test.

    (pytest-xdist 3.8's ``xdist_group`` cannot do this under pytest 9.2: it renames the test
    through an attribute pytest no longer reads, so grouped tests still spread over workers.)
    """
    with open(Path("/tmp") / "pathsc-run-system.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
