"""Health of the graph under benchmark: does the safety node keep its rate, and does any node report trouble?

Started by bench_graph.py beside the nodes (a fresh shell with the overlay sourced). Subscribes
``<ns>/safety/brake_correction`` (stamps: count and largest gap in sim time) and ``/diagnostics`` (entries
above OK, per status name: the node's fully qualified name and the component, ``/ego/safety_node: planner``).
On SIGINT writes the summary as JSON to the path given and exits.

    python bench/graph_monitor.py OUT.json [--namespace /ego]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from nonplanar_msgs_py import BrakeCorrection, CodecError, DiagnosticReport
from nonplanar_safety.nodes.endpoints import contract_subscription
from nonplanar_safety.nodes.runtime import make_executor, spin_executor


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('out')
    parser.add_argument('--namespace', default='/ego')
    args = parser.parse_args(argv)
    rclpy.init()
    node = Node('graph_monitor', namespace=args.namespace)
    stamps: list[int] = []
    braking: list[int] = []  # stamps of corrections that brake (F1 - B below -100 N)
    problems: Counter = Counter()
    examples: dict[str, str] = {}

    def on_correction(msg) -> None:
        try:
            c = BrakeCorrection.from_msg(msg)
            stamps.append(c.stamp_ns)
            if c.f1_minus_b < -100.0:
                braking.append(c.stamp_ns)
        except CodecError as exc:
            problems['monitor: invalid correction'] += 1
            examples.setdefault('monitor: invalid correction', str(exc))

    def on_diagnostics(msg) -> None:
        try:
            report = DiagnosticReport.from_msg(msg)
        except CodecError:
            return
        for entry in report.statuses:
            if entry.level > 0:
                problems[entry.name] += 1
                examples.setdefault(entry.name, entry.message)

    subs = {
        key: contract_subscription(node, key, cb)
        for key, cb in (('brake_correction', on_correction), ('diagnostics', on_diagnostics))
    }
    print('monitor ready', flush=True)

    def announce_match() -> None:  # bench_graph starts the simulator after this line (bounded wait)
        if subs['brake_correction'].get_publisher_count() > 0:
            print('monitor matched the safety correction', flush=True)
            node.destroy_timer(match_timer)

    match_timer = node.create_timer(0.02, announce_match)
    executor = make_executor('events')  # the monitor's own load stays small beside the graph it measures
    executor.add_node(node)
    try:
        spin_executor(executor, 'events')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        gaps = [(b - a) * 1e-9 for a, b in zip(stamps[:-1], stamps[1:], strict=True)]
        summary = {
            'corrections': len(stamps),
            'correction_first_s': stamps[0] * 1e-9 if stamps else None,
            'correction_last_s': stamps[-1] * 1e-9 if stamps else None,
            'correction_max_gap_s': max(gaps) if gaps else None,
            'first_braking_correction_s': braking[0] * 1e-9 if braking else None,
            'diagnostics_above_ok': dict(problems),
            'diagnostics_examples': examples,
        }
        with open(args.out, 'w') as fh:
            json.dump(summary, fh, indent=2)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
