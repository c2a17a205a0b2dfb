"""Launch files (real ROS only: `launch` is not on PyPI) checked statically, and the shared graph description."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from nonplanar_sim_bridge.graph import GRAPH_NODES, demo_graph

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
LAUNCH_FILES = sorted(SRC.glob('*/launch/*.launch.py'))


def _entry_points(pkg: str) -> set[str]:
    tree = ast.parse((SRC / pkg / 'setup.py').read_text())
    return {
        n.value.split(' = ')[0].strip()
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and ' = ' in n.value
    }


def test_every_package_with_nodes_ships_launch_files():
    assert {p.parent.parent.name for p in LAUNCH_FILES} == {'nonplanar_safety', 'nonplanar_sim_bridge'}
    assert (SRC / 'nonplanar_sim_bridge/launch/demo.launch.py') in LAUNCH_FILES


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_parses_and_names_existing_executables_and_parameter_files(path):
    tree = ast.parse(path.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description' for n in tree.body)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    singles = [c for c in calls if getattr(c.func, 'id', '') == 'single_node_launch']
    for call in singles:  # single_node_launch(package, executable, params_file, ...)
        pkg, exe, params = (a.value for a in call.args[:3])
        assert exe in _entry_points(pkg), f'{path.name}: {pkg} has no executable {exe}'
        assert (SRC / pkg / 'config' / params).is_file(), f'{path.name}: {pkg}/config/{params} missing'
    if path.name != 'demo.launch.py':
        assert len(singles) == 1, path.name
    else:  # the demo takes its nodes from the graph description (checked below)
        assert 'demo_graph' in path.read_text()


def test_single_node_launch_helper_builds_a_node_with_the_shipped_parameters():
    src = (SRC / 'nonplanar_safety/nonplanar_safety/launch_support.py').read_text()
    tree = ast.parse(src)
    node_calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, 'id', '') == 'Node']
    assert len(node_calls) == 1
    kwargs = {k.arg for k in node_calls[0].keywords}
    assert {'package', 'executable', 'name', 'namespace', 'parameters'} <= kwargs
    assert "get_package_share_directory(package), 'config', params_file" in src


def test_graph_nodes_point_to_installed_executables_and_shipped_parameter_files():
    for spec in GRAPH_NODES.values():
        assert spec.executable in _entry_points(spec.package)
        assert (SRC / spec.package / 'config' / spec.params_file).is_file()
        module, cls = spec.factory.split(':')
        assert (SRC / spec.package / (module.replace('.', '/') + '.py')).is_file()
    assert not GRAPH_NODES['sim'].use_sim_time  # the time source
    names = [s.name for s in demo_graph(safety=False)]
    assert 'safety_node' not in names and 'sim_node' in names


def test_demo_graph_puts_the_planner_in_the_lockstep_at_its_own_rate():
    import yaml

    from nonplanar_sim_bridge.graph import PLANNER_RATE_HZ

    shipped = yaml.safe_load((SRC / 'nonplanar_safety/config/safety_node.yaml').read_text())
    assert shipped['/**/safety_node']['ros__parameters']['rate_hz'] == PLANNER_RATE_HZ
    for overrides, rate in (({}, PLANNER_RATE_HZ), ({'safety_node': {'rate_hz': 10.0}}, 10.0)):
        specs = {s.name: s for s in demo_graph(overrides=overrides)}
        assert specs['safety_node'].parameters['rate_hz'] == rate
        assert specs['sim_node'].parameters['lockstep_correction_period'] == pytest.approx(1.0 / rate)
    # without the planner nothing is waited for (the shipped default)
    assert 'lockstep_correction_period' not in demo_graph(safety=False)[0].parameters


def test_demo_graph_input_delays_are_those_after_which_the_lockstep_guarantees_the_inputs():
    import yaml

    from nonplanar_sim_bridge.graph import OUTPUT_PERIOD, PLANNER_LATENCY

    sim_yaml = yaml.safe_load((SRC / 'nonplanar_sim_bridge/config/sim_node.yaml').read_text())
    assert next(iter(sim_yaml.values()))['ros__parameters']['publish_rate_hz'] == pytest.approx(1.0 / OUTPUT_PERIOD)
    specs = {s.name: s for s in demo_graph()}
    assert specs['sim_node'].parameters['lockstep_correction_latency'] == PLANNER_LATENCY
    ebd = specs['ebd_node'].parameters
    # the simulator waits for the pedal of t before it advances, for the correction of t_k before t_k + latency
    assert ebd['pedal_delay'] == OUTPUT_PERIOD and ebd['correction_delay'] == PLANNER_LATENCY + OUTPUT_PERIOD
    safety = specs['safety_node'].parameters
    assert safety['pedal_delay'] == OUTPUT_PERIOD and safety['patch_delay'] == OUTPUT_PERIOD
    assert demo_graph(safety=False)[2].parameters['correction_delay'] == 0.0  # no planner: nothing to wait for


def test_the_lockstep_planner_has_an_iteration_budget_not_a_wall_clock_deadline():
    # In lockstep the planner's computation takes no sim time; a wall-clock deadline would make the run depend on
    # the host's load (issue 19: maximum-braking pulses when a loaded machine missed the 50 ms limit).
    safety = {s.name: s for s in demo_graph()}['safety_node'].parameters
    assert safety['solver_budget'] == 'iterations'


def test_composed_layout_hosts_every_node_of_the_graph_once_in_an_installed_container():
    from nonplanar_sim_bridge.launcher import COMPOSED_GROUPS

    hosted = [name for group in COMPOSED_GROUPS for name in group.nodes]
    assert {group.executor for group in COMPOSED_GROUPS} <= {'single', 'events'}
    assert sorted(hosted) == sorted(spec.name for spec in GRAPH_NODES.values())
    assert 'graph_container' in _entry_points('nonplanar_sim_bridge')
    demo = (SRC / 'nonplanar_sim_bridge/launch/demo.launch.py').read_text()
    assert "executable='graph_container'" in demo and 'composed_groups(' in demo  # the groups of the launcher
    assert "DeclareLaunchArgument('compose'" in demo


@pytest.mark.parametrize('compose', ['false', 'true'])
def test_demo_launch_builds_the_graph_per_node_or_composed(compose, monkeypatch):
    """demo.launch.py's node builder run with stand-ins for the launch API (not on PyPI): one Node per graph
    node, or with compose:=true one graph_container per composed group with its executor and the graph options."""
    import importlib.util
    import sys
    import types

    from nonplanar_sim_bridge.graph import RESPAWN_DELAY
    from nonplanar_sim_bridge.launcher import COMPOSED_GROUPS

    values = {'namespace': 'ego', 'road': 'crest', 'road_model': 'planar', 'safety': 'true', 'speed': '15.0'}
    values |= {'duration': '3.0', 'compose': compose}

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return values[self.name]

    stand_ins = {
        'launch': types.SimpleNamespace(LaunchDescription=list),
        'launch.actions': types.SimpleNamespace(DeclareLaunchArgument=dict, OpaqueFunction=dict),
        'launch.substitutions': types.SimpleNamespace(LaunchConfiguration=LaunchConfiguration),
        'launch_ros': types.SimpleNamespace(),
        'launch_ros.actions': types.SimpleNamespace(Node=dict),
    }
    for name, module in stand_ins.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('demo_launch', SRC / 'nonplanar_sim_bridge/launch/demo.launch.py')
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    actions = demo._nodes(None)
    if compose == 'false':
        assert [a['executable'] for a in actions] == [s.executable for s in demo_graph()]
        # ros2 launch restarts the respawn nodes' processes (safety_node, ebd_node), after their delay
        respawning = {a['name']: a['respawn_delay'] for a in actions if a['respawn']}
        assert respawning == {'safety_node': RESPAWN_DELAY, 'ebd_node': RESPAWN_DELAY}
        return
    assert [a['executable'] for a in actions] == ['graph_container'] * len(COMPOSED_GROUPS)
    # the planner's container respawns (safety_node has respawn), not the simulator's (that would restart the run)
    assert [(a['respawn'], a['respawn_delay']) for a in actions] == [(False, 0.0), (True, RESPAWN_DELAY)]
    for action, group in zip(actions, COMPOSED_GROUPS, strict=True):
        args = action['arguments']
        assert args[: len(group.nodes)] == list(group.nodes)
        assert args[args.index('--executor') + 1] == group.executor
        assert args[args.index('--road') + 1] == 'crest' and args[args.index('--speed') + 1] == '15.0'
        assert args[args.index('--road-model') + 1] == 'planar' and action['namespace'] == 'ego'


def test_demo_graph_respawns_the_safety_and_ebd_nodes_unless_told_otherwise():
    from nonplanar_sim_bridge.graph import RESPAWN_NODES

    assert RESPAWN_NODES == ('safety_node', 'ebd_node')
    assert {s.name for s in demo_graph() if s.respawn} == set(RESPAWN_NODES)
    assert not any(s.respawn for s in demo_graph(respawn=()))
    assert [s.name for s in demo_graph(respawn=['driver_node']) if s.respawn] == ['driver_node']
    assert {s.name for s in demo_graph(safety=False) if s.respawn} == {'ebd_node'}  # safety_node is not there
    with pytest.raises(ValueError, match=r"respawn: not nodes of the graph: \['no_node'\]"):
        demo_graph(respawn=['no_node'])


def test_a_container_respawns_when_one_of_its_nodes_does_unless_it_hosts_the_simulator():
    """graph_container processes under nonplanar-launch --compose and ros2 launch compose:=true: restarted with
    the largest delay of their respawn nodes; never the simulator's, whose restart would start the run over."""
    from dataclasses import replace

    from nonplanar_sim_bridge.launcher import ComposedGroup, group_respawn

    specs = {s.name: s for s in demo_graph()}
    planner = ComposedGroup(('road_map_node', 'safety_node'), 'single')
    loop = ComposedGroup(('sim_node', 'driver_node', 'ebd_node'), 'events')
    assert group_respawn(planner, specs.values()) == (True, specs['safety_node'].respawn_delay)
    assert group_respawn(loop, specs.values()) == (False, 0.0)  # ebd_node has respawn, but the run would start over
    assert group_respawn(ComposedGroup(('driver_node',), 'single'), specs.values()) == (False, 0.0)
    # a second respawn node with a longer delay: the container waits that long
    specs['road_map_node'] = replace(specs['road_map_node'], respawn=True, respawn_delay=2.0)
    assert group_respawn(planner, specs.values()) == (True, 2.0)


def test_launcher_refuses_respawn_names_that_are_not_nodes_of_the_graph(capsys):
    from nonplanar_sim_bridge.launcher import main

    with pytest.raises(SystemExit) as exit_info:
        main(['--processes', '--respawn', 'safety_node,sim_nod'])
    assert exit_info.value.code == 2
    assert "respawn: not nodes of the graph: ['sim_nod']" in capsys.readouterr().err
