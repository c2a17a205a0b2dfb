"""Fuzz every node's parameters: hypothesis-generated parameter sets (fuzz_strategies.parameter_sets: names drawn
from the node's declared parameters, values of the declared type with absurd magnitudes, or of another type) sent
through the node's SetParameters service by a client in the test. The service must answer; then, with valid inputs,
the node must stay alive, keep publishing within two of its periods (at its rate after the change) and keep its
outputs finite and within their physical bounds (as in test_fuzz_topics). The parameters are set back after each
example. The test lists every distinct failure at its end.
"""

from __future__ import annotations

import pytest
from fuzz_harness import SPECS, Session, TimeBox, report
from fuzz_strategies import ParameterSetExample, parameter_sets
from hypothesis import example, given
from rclpy.parameter import Parameter

pytestmark = [pytest.mark.ros, pytest.mark.fuzz, pytest.mark.slow]

#: Parameters left alone: sim_node's duration / exit_on_done end the run by design (outputs stop; exit_on_done
#: shuts the context down).
NOT_FUZZED = {'sim_node': {'duration', 'exit_on_done'}}
D, I, S = Parameter.Type.DOUBLE, Parameter.Type.INTEGER, Parameter.Type.STRING
#: Examples tried first in every run (hypothesis' explicit phase): parameter sets that broke a node (a crash, silence
#: or an absurd output).
EXPLICIT = {
    'safety_node': (
        ParameterSetExample((('vehicle.lift_coefficient', D, -1e308),)),
        ParameterSetExample((('vehicle.mass', D, 1e300),)),
    ),
    'ebd_node': (
        ParameterSetExample((('ebd.osqp_max_iter', I, 2**62),)),
        ParameterSetExample((('yaw_moment_target', D, float('inf')),)),
        ParameterSetExample((('ebd.rolling_radius', D, 1e300),)),
        ParameterSetExample((('vehicle.mass', D, 1e300),)),
    ),
    'road_map_node': (
        ParameterSetExample((('road', S, 'x' * 300),)),
        ParameterSetExample((('road_params', S, 'straight_before=1e9'),)),
    ),
}


@pytest.mark.parametrize('name', list(SPECS))
def test_fuzz_parameters(name, fuzz_context, fuzz_budget_s, fuzz_settings):
    session = Session(fuzz_context, name, baseline_inputs=True)
    box = TimeBox(fuzz_budget_s)
    node = session.h.node
    names = sorted(n for n in session.h.originals if n not in NOT_FUZZED.get(name, ()))
    descriptors = dict(zip(names, node.describe_parameters(names), strict=True))
    defaults = {n: session.h.originals[n].value for n in names}
    try:

        def one(ps):
            if box.expired():
                return
            h = session.h
            before = h.mark()
            response = h.set_parameters(ps.messages())
            text = str(ps)
            if response is None:
                session.record('no answer from set_parameters', 'SetParameters', 'no response within 10 s', text)
            else:
                text += f' -> accepted {[r.successful for r in response.results]}'
            session.check(before, text)
            session.recover()

        for ps in EXPLICIT.get(name, ()):
            one = example(ps)(one)
        box.run(fuzz_settings(given(parameter_sets(descriptors, defaults))(one)))
    finally:
        session.close()
    assert not session.findings, f'{name}: {len(session.findings)} distinct failures\n' + report(session.findings)
