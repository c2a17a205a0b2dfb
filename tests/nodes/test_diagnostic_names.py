"""Diagnostics a fleet can read (issue 17): each status is named after its node's fully qualified name and carries
a hardware_id, so the streams of two instances of a node (/ego and /ego2) on the one /diagnostics can be told apart.

Two safety_node instances run in one process and one private context (what composition does); a peer reads
/diagnostics. Without inputs every planning cycle reports ``inputs`` and ``planner`` as ERROR, which is all this
test needs: it checks the names and the hardware_id, not the planning.
"""

from __future__ import annotations

import socket

import pytest
from rclpy.parameter import Parameter
from rostest_util import last_status, spin_until

from nonplanar_msgs_py import TOPICS, DiagnosticReport

NAMESPACES = ('/ego', '/ego2')
#: hardware_id given to the /ego2 instance; /ego keeps the default ('' = '<hostname>:<namespace>').
UNIT = 'unit-7'
COMPONENTS = ('inputs', 'planner')


@pytest.fixture
def two_safety_nodes(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_safety.nodes.safety_node import SafetyNode

    nodes, executor, peer = [], None, None
    try:
        nodes.append(SafetyNode(context=ros_context, namespace='/ego'))
        nodes.append(
            SafetyNode(
                context=ros_context, namespace='/ego2', parameter_overrides=[Parameter('hardware_id', value=UNIT)]
            )
        )
        for node in nodes:
            node.trigger_configure()
            node.trigger_activate()
        peer = rclpy.create_node('diag_peer', context=ros_context)
        reports: list[DiagnosticReport] = []
        spec = TOPICS['diagnostics']
        peer.create_subscription(spec.msg_type, spec.name, lambda m: reports.append(DiagnosticReport.from_msg(m)), 10)
        executor = SingleThreadedExecutor(context=ros_context)
        for n in (*nodes, peer):
            executor.add_node(n)
        yield nodes, executor, reports
    finally:
        if executor is not None:
            executor.shutdown()
        for n in (*nodes, *([peer] if peer is not None else [])):
            n.destroy_node()


def test_two_instances_publish_statuses_under_their_own_names_with_a_hardware_id(two_safety_nodes):
    nodes, executor, reports = two_safety_nodes
    names = {f'{ns}/safety_node: {c}' for ns in NAMESPACES for c in COMPONENTS}

    def seen() -> set[str]:
        return {st.name for r in reports for st in r.statuses}

    # wait for the first cycle of each instance (discovery and the 20 Hz timer; no rate is asserted)
    assert spin_until(executor, lambda: names <= seen(), 15.0), sorted(seen())
    assert [n.get_fully_qualified_name() for n in nodes] == ['/ego/safety_node', '/ego2/safety_node']
    # nothing else is published (no bare legacy name); the hardware_id tells whose each status is
    assert seen() == names
    host = socket.gethostname()
    for ns, want in (('/ego', f'{host}:/ego'), ('/ego2', UNIT)):
        for c in COMPONENTS:
            st = last_status(reports, f'{ns}/safety_node: {c}')
            assert st.hardware_id == want, (ns, c, st.hardware_id)
    # what each status says is its own instance's: the default's node answers '', the other one its value
    assert nodes[0].get_parameter('hardware_id').value == '' and nodes[1].get_parameter('hardware_id').value == UNIT


def test_hardware_id_is_a_read_only_string_parameter(two_safety_nodes):
    nodes, _, _ = two_safety_nodes
    descriptor = nodes[0].describe_parameter('hardware_id')
    assert descriptor.read_only and '<hostname>:<node namespace>' in descriptor.description
    result = nodes[0].set_parameters([Parameter('hardware_id', value='other')])[0]
    assert not result.successful and nodes[0].get_parameter('hardware_id').value == ''


@pytest.mark.parametrize(
    'factory',
    [
        'nonplanar_safety.nodes.safety_node:SafetyNode',
        'nonplanar_safety.nodes.ebd_node:EbdNode',
        'nonplanar_safety.nodes.road_map_node:RoadMapNode',
        'nonplanar_sim_bridge.nodes.sim_node:SimNode',
        'nonplanar_sim_bridge.nodes.driver_node:DriverNode',
    ],
)
def test_every_node_declares_hardware_id_and_lists_it_in_its_help(factory, capsys):
    """The parameter is among each node's ParamSpec tuples (declared by its ParameterSet) and in its ``--help``."""
    import importlib

    from nonplanar_safety.nodes.parameters import HARDWARE_ID_PARAM, ParamSpec

    module_name, cls = factory.split(':')
    module = importlib.import_module(module_name)
    specs = [p for v in vars(module).values() if isinstance(v, tuple) for p in v if isinstance(p, ParamSpec)]
    assert HARDWARE_ID_PARAM in specs, factory
    assert module.main([cls, '--help']) == 0
    out = capsys.readouterr().out
    assert "  hardware_id (string, default '', read-only): hardware_id of the node's /diagnostics" in out, out[-600:]
