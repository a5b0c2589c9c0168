"""Test-wide ROS set-up: every pytest process claims its own ROS domain before rclpy loads."""

from __future__ import annotations

import os
from collections.abc import Iterator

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
