"""Every numeric parameter of every node: an invalid value set at run time is refused with a reason and the node
keeps its previous valid configuration (value and built config object unchanged).

Invalid values per parameter: below its declared minimum (ParamSpec.lo), above its maximum (ParamSpec.hi), NaN
for every float, and -1 for the EBD core's parameters (all of which must be positive or >= 0, see EbdParams).
"""

from __future__ import annotations

import math

import pytest
from rclpy.parameter import Parameter

#: Parameters with no lower bound by design: only NaN is invalid for them.
UNBOUNDED = {'yaw_moment_target', 'vehicle.lift_coefficient'}


def _node_specs():
    from nonplanar_safety.nodes import ebd_node, road_map_node, safety_node
    from nonplanar_safety.nodes.common import vehicle_param_specs

    return {
        'safety_node': safety_node.NODE_PARAMS + vehicle_param_specs(),
        'ebd_node': ebd_node.NODE_PARAMS + vehicle_param_specs() + ebd_node._ebd_specs(),
        'road_map_node': road_map_node.PARAMS,
    }


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _invalid_values(spec):
    """(label, value) pairs that must be refused for ``spec``."""
    d = spec.default
    out = []
    if isinstance(d, list):  # torque limits: every element must be >= 0
        return [('negative', [-1.0] * len(d)), ('nan', [math.nan] * len(d))]
    if not _is_number(d) or spec.read_only:
        return out
    as_type = int if isinstance(d, int) else float
    if spec.lo is not None:
        out.append(('below_min', as_type(spec.lo - (1 if as_type is int else max(1.0, abs(spec.lo))))))
    elif spec.name not in UNBOUNDED:
        out.append(('negative', as_type(-1)))
    if spec.hi is not None:
        out.append(('above_max', as_type(spec.hi + (1 if as_type is int else max(1.0, abs(spec.hi))))))
    if as_type is float:
        out.append(('nan', math.nan))
    return out


CASES = [
    (node, spec.name, label, value)
    for node, specs in _node_specs().items()
    for spec in specs
    for label, value in _invalid_values(spec)
]


@pytest.fixture(scope='module')
def nodes():
    import rclpy

    from nonplanar_safety.nodes.ebd_node import EbdNode
    from nonplanar_safety.nodes.road_map_node import RoadMapNode
    from nonplanar_safety.nodes.safety_node import SafetyNode

    context = rclpy.context.Context()
    rclpy.init(context=context)
    made = {
        'safety_node': SafetyNode(context=context, namespace='/params'),
        'ebd_node': EbdNode(context=context, namespace='/params'),
        'road_map_node': RoadMapNode(context=context, namespace='/params'),
    }
    try:
        yield made
    finally:
        for n in made.values():
            n.destroy_node()
        context.try_shutdown()


def test_every_numeric_parameter_has_an_invalid_case():
    covered = {(n, p) for n, p, _, _ in CASES}
    for node, specs in _node_specs().items():
        for spec in specs:
            if (_is_number(spec.default) or isinstance(spec.default, list)) and not spec.read_only:
                assert (node, spec.name) in covered, (node, spec.name)


@pytest.mark.parametrize(('node', 'name', 'label', 'value'), CASES, ids=[f'{c[0]}:{c[1]}:{c[2]}' for c in CASES])
def test_invalid_value_is_refused_and_previous_config_kept(nodes, node, name, label, value):
    n = nodes[node]
    before_value = n.get_parameter(name).value
    before_config = n.params.config
    result = n.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful, (name, value)
    assert result.reason, 'a refusal must say why'
    after = n.get_parameter(name).value
    assert after == before_value or (isinstance(after, (list, tuple)) and list(after) == list(before_value))
    assert n.params.config is before_config
