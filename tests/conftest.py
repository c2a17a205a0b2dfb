"""Shared pytest setup: loopback-only discovery, a private rclpy Context per test."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

# Tests never leave the loopback interface (see README, "Isolation").
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# 16 MiB shared-memory segments for the large road patches (see the profile's comment).
os.environ.setdefault(
    'FASTRTPS_DEFAULT_PROFILES_FILE',
    str(Path(__file__).resolve().parents[1] / 'ros2_ws/src/nonplanar_msgs_py/config/fastdds_localhost.xml'),
)
# Make tests/rostest_util.py importable from every test folder.
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def ros_context():
    """A private, initialised rclpy Context, shut down after the test (rclpy's own test style)."""
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.fixture
def ros_context_on_fresh_domain():
    """(Context, domain id): a private rclpy Context on a domain of its own, for tests that start processes."""
    import rclpy
    from rostest_util import fresh_domain_id

    domain = fresh_domain_id()
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        yield context, domain
    finally:
        context.try_shutdown()
