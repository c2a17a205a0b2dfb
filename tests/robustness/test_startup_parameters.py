"""Start-up parameters (issue 18, item 5), with the real executables run from a fresh shell.

An invalid value in ``--params-file`` or ``-p`` ends the process with exit code 2 and one line ``error: ...``
naming the parameter and where it was set, never a traceback. A misspelled key, and a parameter-file node key
that matches no node of the process, are warned about at start-up with the closest valid name (the node still
starts: an unused key changes nothing). The shipped parameter files give no such warning.
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from rostest_util import fresh_domain_id, start_in_fresh_shell, wait_exit

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'ros2_ws/src/nonplanar_safety/config'
SIM_CONFIG = ROOT / 'ros2_ws/src/nonplanar_sim_bridge/config'
#: A node that should exit at once still imports rclpy, numpy, scipy and clarabel first (1-3 s, both cores busy).
EXIT_TIMEOUT_S = 30.0


def _bad_files():
    safety = '/**/safety_node:\n  ros__parameters:\n'
    return [
        # (executable, file content, parameter named in the error)
        ('safety_node', safety + '    stages: 1\n', 'stages'),
        ('safety_node', safety + '    stages: "many"\n', 'stages'),
        ('safety_node', safety + '    vehicle.mass: 1.0e300\n', 'vehicle.mass'),
        ('safety_node', safety + '    solver_time_limit: 1.0e-4\n', 'solver_time_limit'),
        ('safety_node', safety + '    solver_time_limit: 0.01\n', 'solver_time_limit'),  # too short for 100 stages
        ('safety_node', safety + '    vehicle:\n      lift_coefficient: -10.0\n', 'vehicle.lift_coefficient'),
        ('ebd_node', '/**/ebd_node:\n  ros__parameters:\n    ebd:\n      osqp_max_iter: 4611686018427387904\n', 'ebd'),
        ('ebd_node', '/**/ebd_node:\n  ros__parameters:\n    yaw_moment_target: .inf\n', 'yaw_moment_target'),
    ]


BAD = _bad_files()


def _assert_one_clear_error(rc: int, out: str, *named: str) -> None:
    assert rc == 2, out
    assert 'Traceback' not in out, out
    errors = [line for line in out.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1, out
    for text in named:
        assert text in errors[0], (text, errors[0])


@pytest.mark.multiprocess
@pytest.mark.parametrize(('exe', 'content', 'name'), BAD, ids=[f'{b[0]}:{b[2]}:{i}' for i, b in enumerate(BAD)])
def test_invalid_value_in_a_params_file_is_one_line_and_exit_code_2(tmp_path, exe, content, name):
    path = tmp_path / 'bad.yaml'
    path.write_text(content)
    proc = start_in_fresh_shell(f'{exe} --ros-args --params-file {path}', fresh_domain_id())
    rc, out = wait_exit(proc, EXIT_TIMEOUT_S)
    _assert_one_clear_error(rc, out, name, str(path))


@pytest.mark.multiprocess
def test_invalid_value_with_dash_p_names_the_rule():
    proc = start_in_fresh_shell('safety_node --ros-args -p stages:=1', fresh_domain_id())
    rc, out = wait_exit(proc, EXIT_TIMEOUT_S)
    _assert_one_clear_error(rc, out, 'stages', '-p stages:=1')


@pytest.mark.multiprocess
def test_unreadable_params_file_is_one_line_and_exit_code_2(tmp_path):
    path = tmp_path / 'broken.yaml'
    path.write_text('/**/safety_node:\n  ros__parameters:\n    stages: [1,\n')
    proc = start_in_fresh_shell(f'safety_node --ros-args --params-file {path}', fresh_domain_id())
    rc, out = wait_exit(proc, EXIT_TIMEOUT_S)
    _assert_one_clear_error(rc, out, str(path))


class _Lines:
    """Collects a process's output lines on a thread, so that the test can wait for a line with a timeout."""

    def __init__(self, proc: subprocess.Popen):
        self.proc, self.lines = proc, []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    def wait_for(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(self.lines) or self.proc.poll() is not None:
                break
            time.sleep(0.05)
        return predicate(self.lines)

    def stop(self, timeout_s: float = 20.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self._thread.join(5.0)
        return rc


@pytest.mark.multiprocess
def test_misspelled_keys_and_a_node_key_matching_no_node_are_warned_about(tmp_path):
    path = tmp_path / 'typos.yaml'
    path.write_text(
        '/**/safety_node:\n  ros__parameters:\n    stagez: 50\n    vehicle:\n      mas: 1400.0\n'
        '/**/safety_nod:\n  ros__parameters:\n    rate_hz: 10.0\n'
    )
    proc = start_in_fresh_shell(f'safety_node --ros-args --params-file {path} -p rate_hzz:=5.0', fresh_domain_id())
    lines = _Lines(proc)
    expected = (
        ("'stagez'", "did you mean 'stages'"),
        ("'vehicle.mas'", "did you mean 'vehicle.mass'"),
        ("'/**/safety_nod' matches no node", "did you mean '/**/safety_node'"),
        ("-p rate_hzz:=5.0: 'rate_hzz'", "did you mean 'rate_hz'"),
    )

    def all_warned(out):
        warnings = [line for line in out if '[WARN]' in line]
        return all(any(a in w and b in w for w in warnings) for a, b in expected)

    try:
        ok = lines.wait_for(all_warned, EXIT_TIMEOUT_S)
    finally:
        rc = lines.stop()
    out = '\n'.join(lines.lines)
    assert ok, out
    assert str(path) in out
    assert rc == 0, out  # the node started and stopped normally: an unused key changes nothing


SHIPPED = [
    ('nonplanar_safety.nodes.safety_node', 'SafetyNode', CONFIG / 'safety_node.yaml'),
    ('nonplanar_safety.nodes.ebd_node', 'EbdNode', CONFIG / 'ebd.yaml'),
    ('nonplanar_safety.nodes.road_map_node', 'RoadMapNode', CONFIG / 'road_map_node.yaml'),
    ('nonplanar_sim_bridge.nodes.driver_node', 'DriverNode', SIM_CONFIG / 'driver_node.yaml'),
    ('nonplanar_sim_bridge.nodes.sim_node', 'SimNode', SIM_CONFIG / 'sim_node.yaml'),
]


@pytest.mark.parametrize(('module', 'cls', 'config'), SHIPPED, ids=[s[1] for s in SHIPPED])
def test_shipped_params_files_give_no_warning(module, cls, config):
    """Every key of each shipped file is a declared parameter of its node (in-process, same check as start-up)."""
    import importlib

    import rclpy

    from nonplanar_safety.nodes.startup import parameter_overrides, warn_unused_overrides

    args = ['--ros-args', '--params-file', str(config)]
    overrides = parameter_overrides(args)
    assert overrides, 'the file was not read'
    context = rclpy.context.Context()
    rclpy.init(args=args, context=context)
    try:
        node = getattr(importlib.import_module(module), cls)(context=context, namespace='/shipped')
        try:
            assert warn_unused_overrides([node], overrides) == []
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.parametrize(
    ('key', 'fqn', 'matches'),
    [
        ('/**/safety_node', '/safety_node', True),
        ('/**/safety_node', '/ego/a/safety_node', True),
        ('/**', '/ego/safety_node', True),
        ('/ego/*', '/ego/ebd_node', True),
        ('/ego/*', '/ego/a/ebd_node', False),
        ('/safety_node', '/ego/safety_node', False),
        ('/**/safety_*', '/ego/safety_node', True),
        ('/**/safety_nod', '/ego/safety_node', False),
    ],
)
def test_node_keys_follow_rcl_wildcards(key, fqn, matches):
    from nonplanar_safety.nodes.startup import node_key_pattern

    assert (node_key_pattern(key).fullmatch(fqn) is not None) is matches
