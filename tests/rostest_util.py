"""Helpers for ROS tests: bounded spinning, per-run domain ids. No fixed sleeps anywhere."""

from __future__ import annotations

import os
import time


def spin_until(executor, predicate, timeout_s: float = 10.0, step_s: float = 0.02) -> bool:
    """``executor.spin_once`` in bounded steps until ``predicate()`` holds or ``timeout_s`` (wall) passes."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=step_s)
    return True


def fresh_domain_id() -> int:
    """A ROS domain id for one multi-process test run (0-101 are valid with Fast DDS; keep 5-94)."""
    return 5 + (os.getpid() * 7 + time.monotonic_ns() // 1_000_000) % 90
