"""InputMonitor's delayed pick (the input delays of the EBD and the planner): plain, no ROS graph."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from nonplanar_safety.nodes.input_monitor import InputMonitor

MS = 1_000_000


@dataclass(frozen=True)
class Sample:
    stamp_ns: int
    value: float


def _decode(msg):
    if msg[1] != msg[1]:  # NaN
        raise ValueError('Sample.value: NaN')
    return Sample(*msg)


def test_pick_takes_the_latest_sample_stamped_the_delay_before_and_checks_its_age():
    m = InputMonitor('pedal', _decode, timeout=0.05, keep=3)
    for k in (1, 2, 3, 4):  # 10, 20, 30, 40 ms; only the last 3 are kept
        m.on_msg((10 * k * MS, float(k)))
    assert m.pick(45 * MS) == (Sample(40 * MS, 4.0), '')  # no delay: the latest
    assert m.pick(45 * MS, 10 * MS) == (Sample(30 * MS, 3.0), '')  # <= 35 ms
    assert m.pick(45 * MS, 10 * MS, at_ns=40 * MS) == (Sample(30 * MS, 3.0), '')  # <= 30 ms, inclusive
    assert m.pick(45 * MS, 30 * MS)[1] == 'pedal: no valid message stamped at or before 0.015 s yet'  # dropped
    value, problem = m.pick(75 * MS, 50 * MS)  # <= 25 ms: the one of 20 ms, 55 ms old, stale; the latest is not
    assert value is None and problem.startswith('pedal: stale (0.06 s')
    assert m.pick(100 * MS, 10 * MS)[1].startswith('pedal: stale')  # the latest itself stale


def test_a_rejected_message_time_going_backwards_and_a_rebuild():
    m = InputMonitor('pedal', _decode, timeout=0.05, keep=4)
    m.on_msg((10 * MS, 1.0))
    m.on_msg((20 * MS, float('nan')))
    value, problem = m.pick(25 * MS, 10 * MS)
    assert value is None and 'invalid message rejected' in problem  # as without a delay, until a valid one
    m.on_msg((20 * MS, 2.0))
    assert m.pick(25 * MS, 5 * MS) == (Sample(20 * MS, 2.0), '')
    rebuilt = InputMonitor('pedal', _decode, timeout=0.05, keep=4)
    rebuilt.adopt(m)  # a parameter change rebuilt the monitor: the history goes along
    assert rebuilt.pick(25 * MS, 10 * MS) == (Sample(10 * MS, 1.0), '')
    value, problem = m.pick(-100 * MS, 10 * MS)  # the clock went back (bag loop, sim reset)
    assert value is None and 'in the future' in problem
    assert m.pick(30 * MS, 0)[1] == 'pedal: no valid message received yet'  # reset, history too
    with pytest.raises(ValueError, match='keep > 1'):
        InputMonitor('odom', _decode, timeout=0.05).pick(0, 10 * MS)
