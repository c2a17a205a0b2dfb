"""Fuzz every subscribed topic of every node: hypothesis-generated messages (fuzz_strategies.messages) published
through real rclpy publishers with the contract's names and QoS into the running node. After each example the node
must still be alive (no exception out of a callback), keep publishing its output within two of its periods of sim
time, and every output must be finite and within its physical bound (fuzz_harness: |target force F1| <= 5 m g,
brake torques in [0, the EBD's limit], a finite speed profile, a road patch of the contract's size, steering within
steer_max, the simulator's speed within its energy bound). The test lists every distinct failure at its end.
"""

from __future__ import annotations

import pytest
from fuzz_harness import SPECS, Session, TimeBox, report
from fuzz_strategies import FuzzMessage, PatchMessage, messages
from hypothesis import example, given
from hypothesis import strategies as st

pytestmark = [pytest.mark.ros, pytest.mark.fuzz, pytest.mark.slow]

#: Examples tried first in every run (hypothesis' explicit phase): inputs that broke a node (a crash, silence or an
#: invalid output).
EXPLICIT = {
    'safety_node': (
        [PatchMessage('road_patch', (('synthetic', 2, 2, (0.0, 1e15), (-3.0, 3.0)),))],
        [PatchMessage('road_patch', (('synthetic', 2, 2, (-1.7e308, 1.7e308), (-3.0, 3.0)),))],
        [FuzzMessage('odom', (('twist.twist.linear.x', 1e200),))],
    ),
    'driver_node': ([FuzzMessage('odom', (('stamp', ('abs', 2**31 - 1, 2**32 - 1)),))],),
}


def batches(inputs):
    """One to two fuzz messages for one of ``inputs``."""
    return st.sampled_from(inputs).flatmap(lambda key: st.lists(messages(key), min_size=1, max_size=2))


@pytest.mark.parametrize('name', list(SPECS))
def test_fuzz_topics(name, fuzz_context, fuzz_budget_s, fuzz_settings):
    session = Session(fuzz_context, name)
    inputs = SPECS[name].inputs
    box = TimeBox(fuzz_budget_s)
    try:

        def one(batch):
            if box.expired():
                return
            h = session.h
            before = h.mark()
            key = batch[0].key
            for m in batch:
                h.deliver(key, m.build(h.now_ns()))
            if not session.check(before, ' then '.join(str(m) for m in batch), skip=key):
                session.recover()

        for batch in EXPLICIT.get(name, ()):
            one = example(batch)(one)
        box.run(fuzz_settings(given(batches(inputs))(one)))
    finally:
        session.close()
    assert not session.findings, f'{name}: {len(session.findings)} distinct failures\n' + report(session.findings)
