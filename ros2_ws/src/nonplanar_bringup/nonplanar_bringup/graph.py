"""The node graph, described once: used by launch/*.launch.py (real ROS) and by nonplanar-launch (PyPI).

A :class:`NodeSpec` names the package, executable, node name, the shipped parameter file and
per-run parameter overrides; ``factory`` is the node class for the one-process mode; ``respawn``
and ``respawn_delay`` say whether a launcher restarts the node's process when it ends (as ros2
launch's ``Node(respawn=..., respawn_delay=...)``). This module is plain data (no rclpy import), so
a launch file can import it in a real ROS install.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field, replace
from typing import Any

__all__ = [
    'NodeSpec',
    'demo_graph',
    'GRAPH_NODES',
    'OUTPUT_PERIOD',
    'PLANNER_LATENCY',
    'PLANNER_RATE_HZ',
    'RESPAWN_DELAY',
    'RESPAWN_NODES',
    'SAFETY_STACK_NODES',
    'safety_stack',
]

#: The safety planner's rate in the demo graph [Hz of sim time] (the shipped safety_node.yaml's rate_hz).
PLANNER_RATE_HZ = 20.0
#: The simulator's output period = the lockstep period [s] (the shipped sim_node.yaml's 1 / publish_rate_hz).
OUTPUT_PERIOD = 0.01
#: Sim time the planner's correction may take after its tick (sim_node lockstep_correction_latency) [s].
PLANNER_LATENCY = 0.01
#: Wall time a launcher waits before it restarts a node that ended (ros2 launch's ``respawn_delay``) [s].
RESPAWN_DELAY = 0.5
#: The nodes of the demo graph whose process is restarted when it ends: the safety planner and the EBD, the
#: protection itself; the simulator (the run), the driver and the road map are not.
RESPAWN_NODES = ('safety_node', 'ebd_node')


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph."""

    package: str
    executable: str
    name: str
    params_file: str  #: file name in <package share>/config/
    factory: str  #: 'module:Class' for the one-process mode
    parameters: dict[str, Any] = field(default_factory=dict)  #: overrides on top of the file
    use_sim_time: bool = True  #: all but the simulator (the time source)
    managed: bool = False  #: lifecycle node: configure + activate after creation
    respawn: bool = False  #: a launcher restarts the node's process when it ends
    respawn_delay: float = RESPAWN_DELAY  #: wall time before that restart [s]

    def with_parameters(self, **params) -> NodeSpec:
        return replace(self, parameters={**self.parameters, **params})


#: Every node of the product, with its shipped parameter file.
GRAPH_NODES: dict[str, NodeSpec] = {
    'sim': NodeSpec(
        'nonplanar_sim_bridge',
        'sim_node',
        'sim_node',
        'sim_node.yaml',
        'nonplanar_sim_bridge.nodes.sim_node:SimNode',
        use_sim_time=False,
    ),
    'driver': NodeSpec(
        'nonplanar_sim_bridge',
        'driver_node',
        'driver_node',
        'driver_node.yaml',
        'nonplanar_sim_bridge.nodes.driver_node:DriverNode',
    ),
    'road_map': NodeSpec(
        'nonplanar_safety',
        'road_map_node',
        'road_map_node',
        'road_map_node.yaml',
        'nonplanar_safety.nodes.road_map_node:RoadMapNode',
    ),
    'safety': NodeSpec(
        'nonplanar_safety',
        'safety_node',
        'safety_node',
        'safety_node.yaml',
        'nonplanar_safety.nodes.safety_node:SafetyNode',
        managed=True,
    ),
    'ebd': NodeSpec('nonplanar_safety', 'ebd_node', 'ebd_node', 'ebd.yaml', 'nonplanar_safety.nodes.ebd_node:EbdNode'),
}


def demo_graph(
    road: str = 'uturn',
    road_params: str = '',
    safety: bool = True,
    road_model: str = 'nonplanar',
    speed: float = 20.0,
    duration: float = 12.0,
    driver: dict[str, Any] | None = None,
    overrides: dict[str, dict[str, Any]] | None = None,
    respawn: Collection[str] = RESPAWN_NODES,
) -> list[NodeSpec]:
    """The closed-loop graph of the demo: simulator in lockstep, driver, road map, EBD, safety (optional).

    All nodes get the same road. The simulator waits each period for the driver's steering and the
    EBD's brake command, and with the safety planner at each of the planner's periods for its correction
    (``lockstep_correction_period`` = 1 / the planner's ``rate_hz``), so no controller falls behind sim time
    and the graph runs faster than real time. The EBD takes the pedal and the correction with the delays
    after which the lockstep guarantees them (one output period; the planner's latency plus one), the
    planner its pedal and road patch one output period late, so the run does not depend on the order in
    which messages arrive. ``overrides`` maps node names
    (``sim_node``, ``road_map_node``, ...) to extra parameter values; ``respawn`` names the nodes whose
    process a launcher restarts when it ends (by default :data:`RESPAWN_NODES`).
    """
    extra = overrides or {}
    same_road = {'road': road, 'road_params': road_params}
    nodes = [
        GRAPH_NODES['sim'].with_parameters(
            **same_road,
            mode='lockstep',
            initial_speed=float(speed),
            duration=float(duration),
            lockstep_wait_for_brake=True,
        ),
        GRAPH_NODES['driver'].with_parameters(**same_road, **(driver or {})),
        GRAPH_NODES['ebd'].with_parameters(
            pedal_delay=OUTPUT_PERIOD, correction_delay=(PLANNER_LATENCY + OUTPUT_PERIOD) if safety else 0.0
        ),
    ]
    if safety:
        rate_hz = float(extra.get('safety_node', {}).get('rate_hz', PLANNER_RATE_HZ))
        nodes[0] = nodes[0].with_parameters(
            lockstep_correction_period=1.0 / rate_hz, lockstep_correction_latency=PLANNER_LATENCY
        )
        nodes += [
            GRAPH_NODES['road_map'].with_parameters(**same_road),
            GRAPH_NODES['safety'].with_parameters(
                road_model=road_model,
                rate_hz=rate_hz,
                pedal_delay=OUTPUT_PERIOD,
                patch_delay=OUTPUT_PERIOD,
                # in lockstep the planner's computation is not part of sim time: an iteration budget, not the
                # wall clock, so a loaded host gives the same run as an idle one
                solver_budget='iterations',
            ),
        ]
    # every other node subscribes odom and /clock: the first step waits until all of them are matched, so
    # that none misses t = 0 when they run in other processes
    nodes[0] = nodes[0].with_parameters(lockstep_start_subscribers=len(nodes) - 1)
    names = {n.name for n in nodes}
    unknown = set(extra) - names
    if unknown:
        raise ValueError(f'overrides for nodes not in the graph: {sorted(unknown)}')
    respawning = set(respawn)
    not_nodes = respawning - {spec.name for spec in GRAPH_NODES.values()}
    if not_nodes:  # a node left out of this graph (safety_node with safety=False) may be named
        raise ValueError(f'respawn: not nodes of the graph: {sorted(not_nodes)}')
    return [replace(n.with_parameters(**extra.get(n.name, {})), respawn=n.name in respawning) for n in nodes]


#: The nodes an existing vehicle stack adds for predictive braking (keys of :data:`GRAPH_NODES`), in start order.
SAFETY_STACK_NODES = ('road_map', 'safety', 'ebd')


def safety_stack(
    road: str = 'uturn',
    road_params: str = '',
    road_model: str = 'nonplanar',
    use_sim_time: bool = False,
    overrides: dict[str, dict[str, Any]] | None = None,
    respawn: Collection[str] = RESPAWN_NODES,
) -> list[NodeSpec]:
    """road_map_node, safety_node and ebd_node alone, for a stack that publishes odometry, IMU and pedal itself.

    No simulator and no driver: the nodes run on their shipped parameter files with the road (``road``,
    ``road_params``) and safety_node's ``road_model``; none of the demo's lockstep values (input delays, iteration
    budget) is set. ``use_sim_time`` (default False: the vehicle's wall clock) is set on all three, for a stack that
    publishes /clock (a bag replay, an external simulator). ``overrides`` maps node names to extra parameter
    values; ``respawn`` names the nodes whose process a launcher restarts when it ends (default
    :data:`RESPAWN_NODES`). Raises ValueError for a name in ``overrides`` or ``respawn`` that is not a node of
    the stack.
    """
    extra = overrides or {}
    given = {'road_map_node': {'road': road, 'road_params': road_params}, 'safety_node': {'road_model': road_model}}
    nodes = [GRAPH_NODES[key] for key in SAFETY_STACK_NODES]
    nodes = [n.with_parameters(**given.get(n.name, {})) for n in nodes]
    names = {n.name for n in nodes}
    for what, named in (('overrides for nodes', set(extra)), ('respawn: nodes', set(respawn))):
        if named - names:
            raise ValueError(f'{what} not in the safety stack {sorted(names)}: {sorted(named - names)}')
    return [
        replace(n.with_parameters(**extra.get(n.name, {})), use_sim_time=bool(use_sim_time), respawn=n.name in respawn)
        for n in nodes
    ]
