"""sim_node's ``stop_at_road_end`` (issue 17, ``nonplanar-launch --duration 0``): in-process, lockstep, bounded spins.

The node runs on a 5 m straight at 10 m/s with a peer that answers every period as the driver does; with the
parameter it stops at the first output period whose state is at or beyond the road's end, without it it steps on.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rostest_util import NodeHarness, spin_until

from nonplanar_msgs_py import (
    BrakePedal,
    ClockTime,
    DiagnosticReport,
    OdometryState,
    SteeringCommand,
    VehicleGroundTruth,
)

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_sim_bridge/config/sim_node.yaml'
#: The road and the speed: 5 m at 10 m/s take 50 output periods of 10 ms (0.1 m each).
LENGTH, SPEED, PERIOD_S = 5.0, 10.0, 0.01
#: Answers given at most: the road's end is reached after 50; 80 leave room to see a run go past it.
MAX_ANSWERS = 80


def _harness(context):
    from nonplanar_sim_bridge.nodes.sim_node import SimNode

    node = SimNode(context=context, namespace='/ego')
    # odom and /clock: the subscribers the lockstep waits for before its first step
    outputs = {
        'odom': OdometryState,
        'clock': ClockTime,
        'sim_state': VehicleGroundTruth,
        'diagnostics': DiagnosticReport,
    }
    h = NodeHarness(context, node, outputs=outputs, inputs=('steering', 'brake_pedal'))
    assert spin_until(h.executor, lambda: len(h.received['odom']) >= 1, 10.0), 'no odometry at t = 0'
    return h


def _drive(h) -> int:
    """Answer each period's odometry as the driver does (straight steering, no pedal) until the node stops
    answering (or MAX_ANSWERS); returns the number of periods it advanced."""
    for k in range(MAX_ANSWERS):
        n = len(h.received['odom'])
        stamp = h.received['odom'][-1].stamp_ns
        h.pubs['brake_pedal'].publish(BrakePedal(stamp, force=0.0).to_msg())  # the peer publishes a pedal: answer it
        h.pubs['steering'].publish(SteeringCommand(stamp, 0.0).to_msg())
        if not spin_until(h.executor, lambda n=n: len(h.received['odom']) > n, 2.0):
            return k
    return MAX_ANSWERS


@pytest.fixture
def run():
    import rclpy

    made = []

    def start(stop_at_road_end: bool):
        context = rclpy.context.Context()
        params = {
            'road': 'straight',
            'road_params': f'length={LENGTH:g}',
            'initial_speed': SPEED,
            'lockstep_timeout': 30.0,  # never advance without the answer: each period is one answer
            'stop_at_road_end': 'true' if stop_at_road_end else 'false',
        }
        args = ['--ros-args', '--params-file', str(CONFIG)]
        for k, v in params.items():
            args += ['-p', f'{k}:={v}']
        rclpy.init(args=args, context=context)
        made.append(context)
        h = _harness(context)
        made.append(h)
        return h

    yield start
    for item in reversed(made):
        if isinstance(item, NodeHarness):
            item.close()
        else:
            item.try_shutdown()


@pytest.mark.slow
def test_stop_at_road_end_stops_at_the_first_state_beyond_the_end(run):
    """Final s in [LENGTH, LENGTH + one period's travel] (0.1 m at 10 m/s; coasting only slows the car), status
    'done' with the reason in the diagnostic, and no period after it (the next answer gets no output)."""
    h = run(True)
    advanced = _drive(h)
    assert advanced < MAX_ANSWERS, 'the node did not stop at the road end'
    states = h.received['sim_state']
    assert states, 'no sim/state'
    assert LENGTH <= states[-1].s <= LENGTH + SPEED * PERIOD_S, states[-1].s
    assert states[-2].s < LENGTH  # the one before was still on the road: it stopped at the first beyond
    assert h.node.status == 'done'

    def said_so() -> bool:
        reports = h.received['diagnostics']
        return any("done: road's end reached" in st.message for r in reports for st in r.statuses)

    assert spin_until(h.executor, said_so, 5.0), [st.message for r in h.received['diagnostics'] for st in r.statuses]


def test_without_stop_at_road_end_the_run_goes_past_the_end(run):
    """The default (duration 0, no stop_at_road_end): the node keeps stepping beyond s = LENGTH."""
    h = run(False)
    assert _drive(h) == MAX_ANSWERS
    assert h.received['sim_state'][-1].s > LENGTH + 2.0  # 80 periods at ~10 m/s: ~8 m
    assert h.node.status not in ('done', 'diverged')
