"""Every numeric parameter of every node: an invalid value set at run time is refused with a reason and the node
keeps its previous valid configuration (value and built config object unchanged).

Invalid values per parameter: below its declared minimum (ParamSpec.lo), above its maximum (ParamSpec.hi), NaN,
+inf and -inf for every float, and 2**62 for every integer (it does not fit the C int the solvers take). Every
numeric parameter of every node has a physical range (both bounds), and the ranges of the parameters that map onto
the core's dataclasses are the dataclasses' own limits.
"""

from __future__ import annotations

import math

import pytest
from rclpy.parameter import Parameter


def _node_specs():
    from nonplanar_safety.nodes import ebd_node, road_map_node, safety_node
    from nonplanar_safety.nodes.parameters import vehicle_param_specs

    return {
        'safety_node': safety_node.NODE_PARAMS + vehicle_param_specs(),
        'ebd_node': ebd_node.NODE_PARAMS + vehicle_param_specs() + ebd_node.ebd_param_specs(),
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
    else:
        out.append(('negative', as_type(-1)))
    if spec.hi is not None:
        out.append(('above_max', as_type(spec.hi + (1 if as_type is int else max(1.0, abs(spec.hi))))))
    if as_type is float:
        out += [('nan', math.nan), ('inf', math.inf), ('-inf', -math.inf)]
    else:
        out.append(('c_int_overflow', 2**62))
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


def _all_node_specs():
    """Every node's specs, the simulator's and the driver's too (not started here: they load a road)."""
    from nonplanar_sim_bridge.nodes import driver_node, sim_node

    return {**_node_specs(), 'sim_node': sim_node.PARAMS, 'driver_node': driver_node.PARAMS}


def test_every_numeric_parameter_has_a_physical_range():
    """Both bounds declared for every int and float parameter (the descriptor shows them; a value outside is
    refused before anything is built)."""
    missing = [
        (node, spec.name)
        for node, specs in _all_node_specs().items()
        for spec in specs
        if _is_number(spec.default) and (spec.lo is None or spec.hi is None)
    ]
    assert not missing, missing


def test_ranges_mirror_the_core_dataclasses():
    """One source of truth: the declared range of each vehicle / EBD / stage / solver parameter is the limit its
    dataclass checks, so the core refuses what the node refuses."""
    from nonplanar_safety.ebd_params import EbdParams
    from nonplanar_safety.nodes import ebd_node, safety_node
    from nonplanar_safety.nodes.parameters import vehicle_param_specs
    from nonplanar_safety.planner import MAX_TIME_LIMIT_S, TIME_LIMIT_FLOOR_S
    from nonplanar_safety.stages import MAX_HORIZON, REALTIME_MAX_STAGES
    from nonplanar_safety.vehicle import VehicleParams

    vehicle = {s.name.removeprefix('vehicle.'): (s.lo, s.hi) for s in vehicle_param_specs()}
    assert vehicle == VehicleParams.limits()
    ebd = {s.name.removeprefix('ebd.'): (s.lo, s.hi) for s in ebd_node.ebd_param_specs() if s.lo is not None}
    assert ebd == EbdParams.limits()
    safety = {s.name: (s.lo, s.hi) for s in safety_node.NODE_PARAMS}
    assert safety['stages'][1] == REALTIME_MAX_STAGES and safety['horizon'][1] == MAX_HORIZON
    assert safety['solver_time_limit'] == (TIME_LIMIT_FLOOR_S, MAX_TIME_LIMIT_S)
    from nonplanar_safety.planner import MAX_SPEED
    from nonplanar_safety.vehicle import SPEED_CAP

    assert SPEED_CAP == MAX_SPEED  # the aerodynamic limits hold up to the largest speed the planner accepts


def _core_cases():
    from nonplanar_safety.ebd_params import EbdParams
    from nonplanar_safety.planner import PlannerSettings
    from nonplanar_safety.stages import StageConfig
    from nonplanar_safety.vehicle import VehicleParams

    return [
        (VehicleParams, {'mass': 1e300}, 'mass'),
        (VehicleParams, {'lift_coefficient': -1e308}, 'lift_coefficient'),
        (VehicleParams, {'lift_coefficient': -1.0}, 'lift'),  # 2.25e4 N of lift at 150 m/s > 0.9 m g for 1500 kg
        (VehicleParams, {'drag_coefficient': 5.0}, 'drag'),  # in range for 50 t, not for 1500 kg
        (EbdParams, {'rolling_radius': 1e300}, 'rolling_radius'),
        (EbdParams, {'osqp_max_iter': 2**62}, 'osqp_max_iter'),
        (EbdParams, {'torque_limits': (3000.0, 3000.0, 1500.0, math.inf)}, 'torque_limits'),
        (PlannerSettings, {'time_limit': math.inf}, 'time_limit'),
        (PlannerSettings, {'max_iter': 2**62}, 'max_iter'),
        (StageConfig, {'n_stages': 5001}, 'n_stages'),  # the offline bound; the node stops at 1000
        (StageConfig, {'horizon': 1e300}, 'horizon'),
    ]


@pytest.mark.parametrize(('cls', 'kwargs', 'named'), _core_cases(), ids=lambda c: getattr(c, '__name__', str(c)))
def test_core_dataclasses_refuse_what_the_nodes_refuse(cls, kwargs, named):
    with pytest.raises(ValueError, match=named):
        cls(**kwargs)


@pytest.mark.parametrize(
    ('default', 'value', 'why'),
    [
        (1.0, math.inf, 'finite'),
        (1.0, -math.inf, 'finite'),
        (1.0, 'fast', 'expected a number'),
        (1.0, True, 'expected a number'),
        (1, 2.5, 'expected an integer'),
        (1, 2**62, 'integer range'),
        ([1.0, 2.0], [1.0, math.inf], 'finite'),
        ('lane', 3, 'expected a string'),
    ],
)
def test_param_spec_check_refuses_non_finite_and_wrong_types(default, value, why):
    from nonplanar_safety.nodes.parameters import ParamSpec

    reason = ParamSpec('p', default, 'a parameter').check(value)
    assert reason is not None and why in reason, reason
    assert ParamSpec('p', 1.0, 'a parameter').check(3) is None  # an integer is a valid float value
