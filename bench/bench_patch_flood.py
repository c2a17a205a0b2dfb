"""Benchmark: the safety planner's rate while a 29 MB road patch arrives at 10 Hz (hostile or broken producer).

Two processes on a private ROS domain: ``safety_node`` on the system clock at 20 Hz in this one, and a feeder
process publishing valid odometry and pedal at 50 Hz and a normal road patch (a flat straight, 4 221 points) at
10 Hz, for ``--seconds`` of baseline; then the same plus a flat-plane patch of 2 000 x 87 points (29 MB of
PointCloud2; within the contract's limits, beyond the node's ``patch_max_points``) at 10 Hz. Reports the
planner's correction rate and largest wall-clock gap in both phases, and the node's CPU time per patch. The node
refuses the big patch by its size (``patch_max_points``) before converting it; what is left is the middleware's
cost of delivering 29 MB. Writes ``out/bench/patch_flood.json``.

    python bench/bench_patch_flood.py [--seconds S] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def flat_patch(ns: int, ny: int, ds: float, half_width: float, stamp_ns: int):
    """A flat plane z = 0 as a RoadPatch: x(s, y) = (s, y, 0)."""
    from nonplanar_msgs_py import RoadPatch

    s = np.arange(ns) * ds
    y = np.linspace(-half_width, half_width, ny)
    S, Y = np.meshgrid(s, y, indexing='ij')
    zeros = np.zeros((ns, ny, 3))
    xs, xy = zeros.copy(), zeros.copy()
    xs[..., 0] = 1.0
    xy[..., 1] = 1.0
    x = np.stack([S, Y, np.zeros_like(S)], axis=-1)
    return RoadPatch(stamp_ns=stamp_ns, s=s, y=y, x=x, xs=xs, xy=xy, xss=zeros, xsy=zeros, xyy=zeros).to_msg()


def feed(seconds: float, big: bool) -> None:
    """The feeder process: publish the inputs for ``seconds`` of wall time (with the big patch if ``big``)."""
    import rclpy

    from nonplanar_msgs_py import TOPICS, BrakePedal, OdometryState

    rclpy.init()
    node = rclpy.create_node('flood_feeder')
    pubs = {k: node.create_publisher(TOPICS[k].msg_type, TOPICS[k].name, TOPICS[k].qos) for k in TOPICS}
    msgs = [flat_patch(201, 21, 1.0, 5.0, 0)] + ([flat_patch(2000, 87, 1.0, 43.0, 0)] if big else [])
    deadline = time.monotonic() + 20.0
    while pubs['odom'].get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)  # a feeder waiting for its reader, not a test: nothing to spin
    clock = node.get_clock()
    t_end = time.monotonic() + seconds
    next_patch = next_odom = time.monotonic()
    while time.monotonic() < t_end:
        t = time.monotonic()
        stamp = clock.now().nanoseconds
        if t >= next_odom:
            pubs['odom'].publish(
                OdometryState(stamp, (20.0, 0.0, 0.55), (0, 0, 0, 1), (15.0, 0, 0), (0, 0, 0)).to_msg()
            )
            pubs['brake_pedal'].publish(BrakePedal(stamp, force=0.0).to_msg())
            next_odom += 0.02
        if t >= next_patch:
            for msg in msgs:
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
                pubs['road_patch'].publish(msg)
            next_patch += 0.1
        time.sleep(max(0.0, min(next_odom, next_patch) - time.monotonic()))
    node.destroy_node()
    rclpy.shutdown()


def _phase(executor, node, stamps: list, seconds: float, big: bool, env: dict) -> dict:
    import subprocess

    monitor = node.inputs['patch']
    rejected0 = monitor.rejected
    proc = subprocess.Popen([sys.executable, __file__, '--feed', str(seconds)] + (['--big'] if big else []), env=env)
    try:
        while proc.poll() is None and not monitor.received:
            executor.spin_once(timeout_sec=0.05)
        first, cpu0, t0 = len(stamps), time.process_time(), time.monotonic()
        while proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - t0
    finally:
        proc.wait(timeout=30)
    got = np.array(stamps[first:], dtype=float) * 1e-9
    gaps = np.diff(got) if got.size > 1 else np.array([np.inf])
    return {
        'seconds': wall,
        'corrections': int(got.size),
        'rate_hz': float(got.size / wall),
        'largest_gap_s': float(gaps.max()),
        'planner_cpu_s': float(time.process_time() - cpu0),
        'patches_rejected': int(monitor.rejected - rejected0),
    }


def run(seconds: float) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_msgs_py import TOPICS
    from nonplanar_safety.nodes.safety_node import SafetyNode

    domain = 90 + os.getpid() % 10
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain)}
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    node = SafetyNode(context=context, parameter_overrides=[rclpy.parameter.Parameter('sample_window', value=0.0)])
    node.trigger_configure()
    node.trigger_activate()
    stamps: list[int] = []
    spec = TOPICS['brake_correction']
    node.create_subscription(
        spec.msg_type, spec.name, lambda m: stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), spec.qos
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        baseline = _phase(executor, node, stamps, seconds, False, env)
        flood = _phase(executor, node, stamps, seconds, True, env)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    return {'big_patch_mb': 2000 * 87 * 168 / 1e6, 'baseline': baseline, 'flood': flood}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=5.0, help='length of each phase [s of wall time]')
    parser.add_argument('--out', type=Path, default=ROOT / 'out/bench/patch_flood.json')
    parser.add_argument('--feed', type=float, help=argparse.SUPPRESS)  # the feeder process
    parser.add_argument('--big', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.feed is not None:
        feed(args.feed, args.big)
        return 0
    result = run(args.seconds)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    b, f = result['baseline'], result['flood']
    print(
        f'patch flood ({result["big_patch_mb"]:.1f} MB at 10 Hz): planner {b["rate_hz"]:.1f} Hz '
        f'(largest gap {b["largest_gap_s"] * 1e3:.0f} ms) without, {f["rate_hz"]:.1f} Hz '
        f'(largest gap {f["largest_gap_s"] * 1e3:.0f} ms) with the flood; planner CPU {b["planner_cpu_s"]:.2f} '
        f'-> {f["planner_cpu_s"]:.2f} s, {f["patches_rejected"]} big patches rejected'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
