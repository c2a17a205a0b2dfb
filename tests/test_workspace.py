"""The built workspace as a new user meets it: a fresh shell, `source ros2_ws/install/setup.bash`, and go."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from rostest_util import spin_until, start_in_fresh_shell, stop_process

ROOT = Path(__file__).resolve().parents[1]
SETUP = ROOT / 'ros2_ws' / 'install' / 'setup.bash'
PACKAGES = ('nonplanar_msgs_py', 'nonplanar_safety', 'nonplanar_sim_bridge', 'nonplanar_bringup')
EXECUTABLES = {
    'nonplanar_safety': (
        'safety_node',
        'road_map_node',
        'ebd_node',
        'recorder_node',
        'nonplanar-road',
        'nonplanar-envelope',
        'nonplanar-record',
    ),
    'nonplanar_sim_bridge': ('sim_node', 'driver_node'),
    'nonplanar_bringup': ('nonplanar-launch', 'graph_container', 'nonplanar-demo', 'foxglove_node'),
}


def _fresh_shell(script: str, extra_env: dict[str, str] | None = None, **kw) -> subprocess.CompletedProcess:
    """Run ``script`` after sourcing the overlay in a shell with a minimal environment (no venv, no ROS)."""
    env = {'HOME': os.environ.get('HOME', '/tmp'), 'PATH': '/usr/local/bin:/usr/bin:/bin', **(extra_env or {})}
    return subprocess.run(
        ['bash', '--norc', '--noprofile', '-c', f'source {SETUP} && {script}'],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        **kw,
    )


def test_package_manifests_are_valid_ament_python_format_3():
    from catkin_pkg.package import parse_package

    for pkg in PACKAGES:
        manifest = parse_package(str(ROOT / 'ros2_ws' / 'src' / pkg / 'package.xml'))
        manifest.validate()
        assert manifest.package_format == 3
        assert manifest.get_build_type() == 'ament_python'
        assert manifest.exec_depends, f'{pkg} declares no run dependencies'


@pytest.mark.multiprocess
def test_fresh_shell_finds_packages_std_msgs_executables_and_rclpy():
    script = (
        'python -c "import rclpy, numpy, osqp, clarabel, mcap_ros2; '
        'from ament_index_python.packages import get_package_share_directory as g; '
        f'print(*[g(p) for p in {("std_msgs", *PACKAGES)!r}])"'
        ' && command -v ' + ' '.join(e for exes in EXECUTABLES.values() for e in exes)
    )
    out = _fresh_shell(script)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split()
    shares = lines[: 1 + len(PACKAGES)]
    assert shares[0].endswith('share/std_msgs')
    for pkg, share in zip(PACKAGES, shares[1:], strict=True):
        assert Path(share).is_dir() and share.endswith(f'share/{pkg}')
    for pkg, exes in EXECUTABLES.items():
        for exe in exes:
            assert any(p.endswith(f'lib/{pkg}/{exe}') for p in lines[1 + len(PACKAGES) :]), f'{exe} not on PATH'


@pytest.mark.multiprocess
def test_cli_runs_from_a_fresh_shell():
    out = _fresh_shell('nonplanar-road check no_such_file.yaml')
    assert out.returncode != 0
    assert 'no_such_file.yaml' in (out.stdout + out.stderr)
    assert 'Traceback' not in out.stderr


@pytest.mark.multiprocess
def test_installed_executable_starts_with_namespace_and_shipped_params(ros_context_on_fresh_domain):
    """road_map_node from a fresh shell: `--ros-args -r __ns:=/ego --params-file <installed yaml>`."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context, domain = ros_context_on_fresh_domain
    params = ROOT / 'ros2_ws/install/nonplanar_safety/share/nonplanar_safety/config/road_map_node.yaml'
    assert params.is_file()
    proc = start_in_fresh_shell(f'road_map_node --ros-args -r __ns:=/ego --params-file {params}', domain)
    from nonplanar_msgs_py import TOPICS

    node = rclpy.create_node('workspace_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    # the latched road map comes once the node is fully up (after its start-up log line): a SIGINT before
    # that would end the node, correctly, before it said anything
    spec = TOPICS['road_map']
    maps = []
    node.create_subscription(spec.msg_type, '/ego/road/map', maps.append, spec.qos)
    try:
        found = spin_until(
            executor,
            lambda: (
                ('road_map_node', '/ego') in node.get_node_names_and_namespaces()
                and any(name == '/ego/road/patch' for name, _ in node.get_topic_names_and_types())
                and len(maps) > 0
            ),
            timeout_s=20.0,
        )
        assert found, 'road_map_node did not appear as /ego/road_map_node publishing /ego/road/patch and map'
        assert proc.poll() is None, 'node exited early'
    finally:
        try:
            code, output = stop_process(proc, timeout_s=15)
        finally:
            executor.shutdown()
            node.destroy_node()
    assert code == 0, output
    assert "road 'uturn'" in output
