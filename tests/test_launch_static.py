"""Launch files (real ROS only: `launch` is not on PyPI) checked statically, and the shared graph description."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from nonplanar_bringup.graph import GRAPH_NODES, demo_graph
from nonplanar_msgs_py.contract import TOPICS

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
LAUNCH_FILES = sorted(SRC.glob('*/launch/*.launch.py'))
#: Launch files that take their nodes from the graph description: file name -> the graph.py function they call.
GRAPH_LAUNCH_FILES = {'demo.launch.py': 'demo_graph', 'safety_stack.launch.py': 'safety_stack'}


def _entry_points(pkg: str) -> set[str]:
    tree = ast.parse((SRC / pkg / 'setup.py').read_text())
    return {
        n.value.split(' = ')[0].strip()
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and ' = ' in n.value
    }


def test_every_launch_file_is_in_the_bringup_package_and_every_node_has_one():
    assert {p.parent.parent.name for p in LAUNCH_FILES} == {'nonplanar_bringup'}
    launched = {exe for path in LAUNCH_FILES for exe in _single_node_executables(path)}
    assert launched == {spec.executable for spec in GRAPH_NODES.values()}
    assert (SRC / 'nonplanar_bringup/launch/demo.launch.py') in LAUNCH_FILES


def _single_node_executables(path: Path) -> list[str]:
    calls = [n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.Call)]
    return [c.args[1].value for c in calls if getattr(c.func, 'id', '') == 'single_node_launch']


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
    if path.name not in GRAPH_LAUNCH_FILES:
        assert len(singles) == 1, path.name
    else:  # the demo and the safety stack take their nodes from the graph description (checked below)
        assert f'{GRAPH_LAUNCH_FILES[path.name]}(' in path.read_text()


def test_single_node_launch_builds_one_node_with_the_shipped_parameters_and_its_arguments(monkeypatch):
    from nonplanar_bringup.launch_support import single_node_launch

    _install_launch_stand_ins({}, monkeypatch)
    *declared, node = single_node_launch('nonplanar_safety', 'ebd_node', 'ebd.yaml')
    defaults = {a['name']: a['default_value'] for a in declared}
    assert defaults['namespace'] == 'ego' and defaults['use_sim_time'] == 'true'
    assert Path(defaults['params_file']).resolve() == (SRC / 'nonplanar_safety/config/ebd.yaml').resolve()
    assert (node['package'], node['executable'], node['name']) == ('nonplanar_safety', 'ebd_node', 'ebd_node')
    params_file, overrides = node['parameters']
    assert (params_file.name, node['namespace'].name, overrides['use_sim_time'].name) == (
        'params_file',
        'namespace',
        'use_sim_time',
    )
    sim = single_node_launch('nonplanar_sim_bridge', 'sim_node', 'sim_node.yaml', use_sim_time=False)
    assert {a['name']: a['default_value'] for a in sim[:3]}['use_sim_time'] == 'false'


def test_graph_node_runs_a_spec_with_its_parameters_over_the_parameter_file(monkeypatch):
    from nonplanar_bringup.launch_support import graph_node

    _install_launch_stand_ins({}, monkeypatch)
    spec = GRAPH_NODES['safety'].with_parameters(road='crest')
    node = graph_node(spec, 'ego')
    shipped, overrides = node['parameters']
    assert Path(shipped).resolve() == (SRC / 'nonplanar_safety/config/safety_node.yaml').resolve()
    assert overrides == {'road': 'crest', 'use_sim_time': True}
    assert (node['executable'], node['name'], node['namespace'], node['remappings']) == (
        'safety_node',
        'safety_node',
        'ego',
        [],
    )
    assert (node['respawn'], node['respawn_delay']) == (spec.respawn, spec.respawn_delay)
    given = graph_node(GRAPH_NODES['sim'], 'ego', '/tmp/mine.yaml', [('odom', '/loc/odom')])
    assert given['parameters'] == ['/tmp/mine.yaml', {'use_sim_time': False}]
    assert given['remappings'] == [('odom', '/loc/odom')]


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

    from nonplanar_bringup.graph import PLANNER_RATE_HZ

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

    from nonplanar_bringup.graph import OUTPUT_PERIOD, PLANNER_LATENCY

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
    from nonplanar_bringup.launcher import COMPOSED_GROUPS

    hosted = [name for group in COMPOSED_GROUPS for name in group.nodes]
    assert {group.executor for group in COMPOSED_GROUPS} <= {'single', 'events'}
    assert sorted(hosted) == sorted(spec.name for spec in GRAPH_NODES.values())
    assert 'graph_container' in _entry_points('nonplanar_bringup')
    demo = (SRC / 'nonplanar_bringup/launch/demo.launch.py').read_text()
    assert "executable='graph_container'" in demo and 'composed_groups(' in demo  # the groups of the launcher
    assert "DeclareLaunchArgument('compose'" in demo


@pytest.mark.parametrize('compose', ['false', 'true'])
def test_demo_launch_builds_the_graph_per_node_or_composed(compose, monkeypatch):
    """demo.launch.py's node builder run with stand-ins for the launch API (not on PyPI): one Node per graph
    node, or with compose:=true one graph_container per composed group with its executor and the graph options."""
    from nonplanar_bringup.graph import RESPAWN_DELAY
    from nonplanar_bringup.launcher import COMPOSED_GROUPS

    values = {'namespace': 'ego', 'road': 'crest', 'road_model': 'planar', 'safety': 'true', 'speed': '15.0'}
    values |= {'duration': '3.0', 'compose': compose}
    demo = _load_launch_file(SRC / 'nonplanar_bringup/launch/demo.launch.py', values, monkeypatch)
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
    from nonplanar_bringup.graph import RESPAWN_NODES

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

    from nonplanar_bringup.launcher import ComposedGroup, group_respawn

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
    from nonplanar_bringup.launcher import main

    with pytest.raises(SystemExit) as exit_info:
        main(['--processes', '--respawn', 'safety_node,sim_nod'])
    assert exit_info.value.code == 2
    assert "respawn: not nodes of the graph: ['sim_nod']" in capsys.readouterr().err


def _install_launch_stand_ins(values: dict[str, str], monkeypatch) -> None:
    """Stand-ins for the launch API (not on PyPI) in ``sys.modules``: LaunchDescription is a list,
    DeclareLaunchArgument, OpaqueFunction and Node are dicts of their arguments (the argument's name under
    ``name``), and LaunchConfiguration(name) performs to ``values[name]``."""
    import sys
    import types

    def declare(name, **kwargs):
        return {'name': name, **kwargs}

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return values[self.name]

    stand_ins = {
        'launch': types.SimpleNamespace(LaunchDescription=list),
        'launch.actions': types.SimpleNamespace(DeclareLaunchArgument=declare, OpaqueFunction=dict),
        'launch.substitutions': types.SimpleNamespace(LaunchConfiguration=LaunchConfiguration),
        'launch_ros': types.SimpleNamespace(),
        'launch_ros.actions': types.SimpleNamespace(Node=dict),
    }
    for name, module in stand_ins.items():
        monkeypatch.setitem(sys.modules, name, module)


def _load_launch_file(path: Path, values: dict[str, str], monkeypatch):
    """The launch file at ``path`` loaded with :func:`_install_launch_stand_ins` of ``values``."""
    import importlib.util

    _install_launch_stand_ins(values, monkeypatch)
    spec = importlib.util.spec_from_file_location(path.stem.replace('.', '_'), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


SAFETY_STACK_LAUNCH = SRC / 'nonplanar_bringup/launch/safety_stack.launch.py'


def _safety_stack_defaults(monkeypatch) -> dict[str, str]:
    """The default value of every launch argument safety_stack.launch.py declares."""
    module = _load_launch_file(SAFETY_STACK_LAUNCH, {}, monkeypatch)
    return {a['name']: a['default_value'] for a in module.generate_launch_description() if 'name' in a}


def test_safety_stack_launch_declares_namespace_sim_time_road_remaps_and_parameter_files(monkeypatch):
    declared = _safety_stack_defaults(monkeypatch)
    # an existing stack runs on its own clock: wall time unless told otherwise
    assert declared['use_sim_time'] == 'false' and declared['namespace'] == 'ego' and declared['road'] == 'uturn'
    # the remap arguments default to the contract's names, so that leaving them out remaps nothing
    assert {declared[k] for k in ('odom_topic', 'imu_topic', 'brake_pedal_topic')} == {
        TOPICS['odom'].name,
        TOPICS['imu'].name,
        TOPICS['brake_pedal'].name,
    }
    assert {'road_map_params_file', 'safety_params_file', 'ebd_params_file', 'road_params', 'road_model'} <= set(
        declared
    )


def test_safety_stack_launch_starts_the_three_nodes_of_the_graph_description_with_shipped_files(monkeypatch):
    from nonplanar_bringup.graph import RESPAWN_DELAY, safety_stack

    values = _safety_stack_defaults(monkeypatch)
    module = _load_launch_file(SAFETY_STACK_LAUNCH, values, monkeypatch)
    actions = module._nodes(None)
    specs = safety_stack()
    assert [a['name'] for a in actions] == [s.name for s in specs] == ['road_map_node', 'safety_node', 'ebd_node']
    for action, spec in zip(actions, specs, strict=True):
        assert action['executable'] in _entry_points(action['package'])
        shipped, values_of_node = action['parameters']
        assert Path(shipped).name == spec.params_file and Path(shipped).is_file()
        assert values_of_node['use_sim_time'] is False
        assert action['namespace'] == 'ego' and action['remappings'] == []
    assert {a['name']: a['respawn_delay'] for a in actions if a['respawn']} == {
        'safety_node': RESPAWN_DELAY,
        'ebd_node': RESPAWN_DELAY,
    }
    assert actions[0]['parameters'][1]['road'] == 'uturn'


def test_safety_stack_launch_remaps_inputs_and_takes_sim_time_road_and_parameter_files_from_its_arguments(
    monkeypatch, tmp_path
):
    values = _safety_stack_defaults(monkeypatch)
    custom = tmp_path / 'my_safety.yaml'
    values |= {
        'namespace': 'car1',
        'use_sim_time': 'true',
        'road': 'crest',
        'road_params': 'length=300',
        'road_model': 'planar',
        'odom_topic': '/localization/odometry',
        'imu_topic': 'sensing/imu',
        'safety_params_file': str(custom),
    }
    actions = {a['name']: a for a in _load_launch_file(SAFETY_STACK_LAUNCH, values, monkeypatch)._nodes(None)}
    expected = [('odom', '/localization/odometry'), ('imu', 'sensing/imu')]  # the pedal keeps its name
    for action in actions.values():
        assert action['remappings'] == expected and action['namespace'] == 'car1'
        assert action['parameters'][1]['use_sim_time'] is True
    assert actions['safety_node']['parameters'][0] == str(custom)
    assert Path(actions['ebd_node']['parameters'][0]).name == 'ebd.yaml'
    road_map = actions['road_map_node']['parameters'][1]
    assert (road_map['road'], road_map['road_params']) == ('crest', 'length=300')
    assert actions['safety_node']['parameters'][1]['road_model'] == 'planar'


def test_safety_stack_has_no_simulator_values_and_refuses_names_outside_it():
    from nonplanar_bringup.graph import safety_stack

    specs = {s.name: s for s in safety_stack(use_sim_time=True)}
    assert all(s.use_sim_time for s in specs.values())
    # none of the lockstep values of demo_graph: the stack's inputs come whenever the vehicle sends them
    assert not {'pedal_delay', 'patch_delay', 'solver_budget'} & set(specs['safety_node'].parameters)
    assert not {'pedal_delay', 'correction_delay'} & set(specs['ebd_node'].parameters)
    with pytest.raises(ValueError, match=r"respawn: nodes not in the safety stack .*\['driver_node'\]"):
        safety_stack(respawn=['driver_node'])
    with pytest.raises(ValueError, match=r"overrides for nodes not in the safety stack .*\['sim_node'\]"):
        safety_stack(overrides={'sim_node': {}})


@pytest.mark.parametrize(
    'argv, message',
    [
        (['--safety-only', '--no-safety'], '--safety-only and --no-safety exclude each other'),
        (['--use-sim-time'], '--use-sim-time: only with --safety-only'),
        (['--safety-only', '--respawn', 'sim_node'], 'respawn: nodes not in the safety stack'),
        (['--remap', 'odom:=/loc/odom'], '--remap: only with --safety-only'),
        (['--safety-only', '--remap', 'odom'], "--remap: expected FROM:=TO with two topic names, got 'odom'"),
        (['--safety-only', '--remap', 'odom:=/a//b'], "--remap: expected FROM:=TO with two topic names, got 'odom:="),
    ],
)
def test_launcher_refuses_safety_only_combinations_that_mean_nothing(argv, message, capsys):
    from nonplanar_bringup.launcher import main

    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_safety_only_graph_options_reach_the_containers():
    """--compose --safety-only: the containers get --safety-only (and --use-sim-time), so graph_container builds
    the safety stack's nodes, not the closed loop's; the groups keep only the stack's nodes."""
    from nonplanar_bringup.graph import safety_stack
    from nonplanar_bringup.launcher import composed_groups, graph_options

    options = graph_options(safety_only=True, use_sim_time=True)
    assert '--safety-only' in options and '--use-sim-time' in options
    assert '--safety-only' not in graph_options()
    groups = composed_groups({s.name for s in safety_stack()})
    assert [g.nodes for g in groups] == [('ebd_node',), ('road_map_node', 'safety_node')]


#: Modules a launch file may import besides the workspace's packages: the launch system and the standard library.
LAUNCH_SYSTEM_MODULES = {'launch', 'launch_ros', 'ament_index_python', 'os', 'sys', 'pathlib', '__future__'}


def test_launch_files_import_only_their_package_and_its_declared_dependencies():
    """A launch file of package P that imports package Q needs Q in P's package.xml, or `ros2 launch P ...` breaks
    in an install that has P without Q (nonplanar_safety must not need the simulator package)."""
    from catkin_pkg.package import parse_package

    for path in LAUNCH_FILES:
        pkg = path.parent.parent.name
        manifest = parse_package(str(SRC / pkg / 'package.xml'))
        allowed = {pkg, *(d.name for d in manifest.exec_depends)} | LAUNCH_SYSTEM_MODULES
        tree = ast.parse(path.read_text())
        imported = {a.name.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        imported |= {n.module.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert imported <= allowed, (
            f'{path.relative_to(ROOT)} imports {sorted(imported - allowed)} ({pkg} does not depend on it)'
        )
