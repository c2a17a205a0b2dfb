"""Load generator for the recorder tests (run as its own process): contract topics at given rates.

    python load_publisher.py --duration 2 --rate odom=1000 --rate imu=1000 --rate road_patch=100 ...

Each writer keeps :data:`HISTORY_S` of its samples (the contract's QoS with a deeper history): what a test
measures is the recorder's capacity, not how long the scheduler of a loaded machine leaves it without a core. With
the contract's 10 samples (10 ms at 1 kHz), a CI run with both cores busy lost 5 samples of every 1 kHz topic in
one stall of the recorder (2026-12-18), unacknowledged samples the writers' histories overwrote.

Waits (bounded) until every publisher has matched a subscription and one warm-up message per topic
has been acknowledged (so the recorder's reader has matched the writer too), publishes on a fixed
schedule (stamp.nanosec = sequence number, stamp.sec = 1), waits for every message to be acknowledged
and prints one JSON line: counts per topic name, publish wall time, payload bytes.

With ``--steps`` it also prints ``{"event": "warm"}`` after the warm-up and ``{"event": "published"}``
once the schedule is published (before waiting for the acknowledgements), and waits for a line on
stdin before publishing the schedule, so that a test can act on the recorder between those steps.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile

from nonplanar_msgs_py import (
    TOPICS,
    BrakeCorrection,
    ClockTime,
    DiagnosticEntry,
    DiagnosticReport,
    ImuSample,
    OdometryState,
    RoadPatch,
)

#: [s] of samples each writer keeps (its history depth: rate x this, at least the contract's).
HISTORY_S = 0.5


def _deep(qos: QoSProfile, rate_hz: float) -> QoSProfile:
    """``qos`` with a history of :data:`HISTORY_S` at ``rate_hz``."""
    return QoSProfile(
        history=qos.history,
        depth=max(qos.depth, math.ceil(rate_hz * HISTORY_S)),
        reliability=qos.reliability,
        durability=qos.durability,
    )


def template(key: str, patch_shape: tuple[int, int]):
    rng = np.random.default_rng(0)
    if key == 'odom':
        return OdometryState(1, (1.0, 2.0, 3.0), (0, 0, 0, 1), (10.0, 0, 0), (0, 0, 0.1)).to_msg()
    if key == 'imu':
        return ImuSample(1, (0, 0, 0.1), (0, 0, 9.81)).to_msg()
    if key == 'road_patch':
        ns, ny = patch_shape
        arrays = (rng.normal(size=(ns, ny, 3)) for _ in range(6))
        return RoadPatch(1, np.arange(ns) * 1.0, np.arange(ny) * 0.5, *arrays).to_msg()
    if key == 'brake_correction':
        return BrakeCorrection(1, -100.0, -100.0, 0.0).to_msg()
    if key == 'diagnostics':
        return DiagnosticReport(1, (DiagnosticEntry('load: solver', 0, 'optimal', values=(('ms', '0.8'),)),)).to_msg()
    if key == 'clock':
        return ClockTime(1).to_msg()
    raise SystemExit(f'load_publisher: no template for {key!r}')


def stamp_of(msg):
    return msg.clock if hasattr(msg, 'clock') else msg.header.stamp


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument('--duration', type=float, required=True)
    p.add_argument('--rate', action='append', required=True, help='key=Hz')
    p.add_argument('--patch-shape', default='150x25', help='ns x ny of the road patch (150x25 = 0.63 MB)')
    p.add_argument('--match-timeout', type=float, default=20.0)
    p.add_argument('--steps', action='store_true', help='announce the steps on stdout, wait for stdin to publish')
    a = p.parse_args()
    rates = {k: float(v) for k, v in (r.split('=') for r in a.rate)}
    shape = tuple(int(x) for x in a.patch_shape.split('x'))
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('load_publisher', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    pubs = {
        k: node.create_publisher(TOPICS[k].msg_type, TOPICS[k].name, _deep(TOPICS[k].qos, r)) for k, r in rates.items()
    }
    msgs = {k: template(k, shape) for k in rates}
    t0 = time.monotonic()
    deadline = t0 + a.match_timeout
    while not all(pub.get_subscription_count() > 0 for pub in pubs.values()):
        if time.monotonic() > deadline:
            print(json.dumps({'error': 'no subscription matched'}), flush=True)
            return 3
        executor.spin_once(timeout_sec=0.05)
    t_match = time.monotonic()
    counts = dict.fromkeys(rates, 0)
    for k, pub in pubs.items():  # warm-up, sequence 0
        stamp_of(msgs[k]).sec, stamp_of(msgs[k]).nanosec = 1, 0
        pub.publish(msgs[k])
        counts[k] = 1
        if not pub.wait_for_all_acked(Duration(seconds=a.match_timeout)):
            print(json.dumps({'error': f'warm-up on {k} not acknowledged'}), flush=True)
            return 3
    if a.steps:
        print(json.dumps({'event': 'warm'}), flush=True)
        sys.stdin.readline()
    t_warm = time.monotonic()
    events = sorted((i / r, k) for k, r in rates.items() for i in range(1, int(r * a.duration) + 1))
    payload = 0
    start = time.monotonic()
    for t, k in events:
        delay = start + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        stamp_of(msgs[k]).nanosec = counts[k]
        pubs[k].publish(msgs[k])
        counts[k] += 1
    publish_s = time.monotonic() - start
    if a.steps:
        print(json.dumps({'event': 'published'}), flush=True)
    acked = all(pub.wait_for_all_acked(Duration(seconds=30)) for pub in pubs.values())
    t_ack = time.monotonic()
    for k, m in msgs.items():
        payload += (len(m.data) if k == 'road_patch' else 0) * counts[k]
    names = {node.resolve_topic_name(TOPICS[k].name): n for k, n in counts.items()}
    print(
        json.dumps(
            {
                'counts': names,
                'publish_s': publish_s,
                'acked': acked,
                'patch_bytes': payload,
                'match_s': t_match - t0,
                'warmup_s': t_warm - t_match,
                'final_ack_s': t_ack - start - publish_s,
            }
        ),
        flush=True,
    )
    node.destroy_node()
    context.try_shutdown()
    return 0 if acked else 4


if __name__ == '__main__':
    sys.exit(main())
