"""The command lines (issue 17): one-line usage errors, one option name, quiet broken pipes, node --help,
nonplanar-launch's outcome and ``--duration 0`` (the road's end).

Every program runs as its installed executable in a fresh shell (tests/rostest_util.py), as a user runs it.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest
from rostest_util import SETUP

pytestmark = pytest.mark.multiprocess

TOWN01 = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'CARLA__Town01.xodr'

#: Wall time for a program that fails on its arguments or prints its help (a cold Python with numpy, scipy) [s].
QUICK_TIMEOUT_S = 60.0
#: Wall time for a short in-process run of the graph (about 2 s of sim time; cold start included) [s].
RUN_TIMEOUT_S = 180.0


def _env() -> dict[str, str]:
    return {
        'HOME': os.environ.get('HOME', '/tmp'),
        'PATH': '/usr/local/bin:/usr/bin:/bin',
        'ROS_DOMAIN_ID': str(os.getpid() % 90 + 5),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
    }


def _run(cmd: str, timeout_s: float = QUICK_TIMEOUT_S, **kwargs) -> subprocess.CompletedProcess:
    """``cmd`` in a shell that only sources the overlay; stdout and stderr apart (text)."""
    return subprocess.run(
        ['bash', '--norc', '--noprofile', '-c', f'source {SETUP} && exec {cmd}'],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=timeout_s,
        **kwargs,
    )


def _one_error_line(result: subprocess.CompletedProcess, prog: str) -> str:
    """The stderr of a usage error: exactly one ``<prog>: error: ...`` line (besides warnings), no traceback."""
    assert 'Traceback' not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip() and ': warning: ' not in line]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f'{prog}: error: '), result.stderr
    return lines[0]


@pytest.mark.parametrize(
    ('args', 'needle'),
    [
        ('--road nosuch', "unknown road 'nosuch'"),
        ('--road-param radius:40', "road parameter 'radius:40': expected key=value"),
        ('--road-param nosuch=1', 'road parameter nosuch: unknown for road'),
        ('--road-param radius=abc', 'road parameter radius: expected a number'),
        ('--speed nan', 'argument --speed: expected a finite number >= 0'),
        ('--duration -1', 'argument --duration: expected a finite number >= 0'),
        ('--respawn nosuch_node', "respawn: not nodes of the graph: ['nosuch_node']"),
    ],
)
def test_launcher_bad_input_is_one_line_and_exit_2(args, needle):
    result = _run(f'nonplanar-launch {args}')
    assert result.returncode == 2, result.stderr
    assert needle in _one_error_line(result, 'nonplanar-launch')
    assert result.stdout == ''


def test_launcher_old_road_params_spelling_is_deprecated_but_still_checked():
    result = _run("nonplanar-launch --road-params 'radius: 40'")
    assert result.returncode == 2, result.stderr
    assert 'nonplanar-launch: warning: --road-params is deprecated, use --road-param K=V' in result.stderr
    assert "road parameter 'radius:': expected key=value" in _one_error_line(result, 'nonplanar-launch')


@pytest.mark.parametrize(
    ('cmd', 'prog', 'needle'),
    [
        ('graph_container sim_node --road nosuch', 'graph_container', "unknown road 'nosuch'"),
        ('graph_container sim_node --road-param radius:3', 'graph_container', "'radius:3': expected key=value"),
        ('graph_container nosuch_node', 'graph_container', 'nodes must be distinct names of the graph'),
        ('nonplanar-road show nosuch --png x.png', 'nonplanar-road', "unknown road 'nosuch'"),
        ('nonplanar-road show uturn --road-param radius:3 --png x.png', 'nonplanar-road', 'expected key=value'),
        ('nonplanar-envelope --road nosuch', 'nonplanar-envelope', "unknown road 'nosuch'"),
        ('nonplanar-envelope --road uturn --mu abc', 'nonplanar-envelope', "argument --mu: invalid float value: 'abc'"),
        ('nonplanar-record --depth 0', 'nonplanar-record', 'depth must be >= 1'),
        ('nonplanar-demo --road nosuch', 'nonplanar-demo', "unknown road 'nosuch'"),
        ('nonplanar-demo --duration inf', 'nonplanar-demo', 'argument --duration: expected a finite number > 0'),
        (
            'nonplanar-record --ros-args --params-file /nonexistent/p.yaml',
            'nonplanar-record',
            "Couldn't parse params file",
        ),
    ],
)
def test_every_cli_bad_input_is_one_line_and_exit_2(cmd, prog, needle, tmp_path):
    result = _run(cmd, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert needle in _one_error_line(result, prog)


def _closed_stdout(cmd: str) -> subprocess.CompletedProcess:
    """``cmd`` with a stdout pipe whose reading end is closed before the program starts: its first write fails
    with EPIPE (``| head -1`` that has already exited), whatever the amount of output."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        return subprocess.run(
            ['bash', '--norc', '--noprofile', '-c', f'source {SETUP} && exec {cmd}'],
            env=_env(),
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=QUICK_TIMEOUT_S,
        )
    finally:
        os.close(write_end)


@pytest.mark.parametrize(
    'cmd',
    [
        'nonplanar-envelope --road uturn --json',
        'nonplanar-envelope --road uturn',
        'nonplanar-road list',
        # unbuffered, the write fails inside the command's error handling, which must let a broken pipe through
        f'env PYTHONUNBUFFERED=1 nonplanar-road route {TOWN01} --from 1:-1 --to 5:-1',
        'ebd_node -h',
    ],
)
def test_output_into_a_closed_pipe_ends_quietly_with_exit_1(cmd):
    """cliutil.quiet_broken_pipe: exit code 1 (the output was cut short), nothing on stderr but the program's own
    lines, in particular no BrokenPipeError traceback."""
    result = _closed_stdout(cmd)
    assert result.returncode == 1, result.stderr
    assert 'Traceback' not in result.stderr and 'BrokenPipeError' not in result.stderr, result.stderr


@pytest.mark.parametrize(
    ('exe', 'parameter'),
    [
        ('safety_node', 'rate_hz'),
        ('safety_node', 'vehicle.mass'),
        ('ebd_node', 'ebd.wheel_inertia'),
        ('ebd_node', 'tracking.integral_time'),
        ('sim_node', 'lockstep_correction_period'),
        ('driver_node', 'brake_profile'),
    ],
)
def test_node_help_prints_usage_and_parameters_without_starting_the_node(exe, parameter):
    result = _run(f'{exe} --help')
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: {exe} [-h] [--ros-args'), result.stdout
    assert re.search(rf'^  {parameter} \(', result.stdout, re.MULTILINE), result.stdout
    # the node never started: no rclpy logging (every node logs its configuration once created)
    assert '[INFO]' not in result.stdout + result.stderr, result.stdout + result.stderr


#: The outcome line of nonplanar-launch (demo.outcome_line).
_OUTCOME = re.compile(
    r'^(kept control|LOSS OF CONTROL \(.*\)): max \|y\| (?P<y>[\d.]+) m, min speed (?P<v>[\d.]+) m/s, '
    r'max intervention (?P<f>[\d.]+) N, final s (?P<s>[\d.]+) m at sim time (?P<t>[\d.]+) s$',
    re.MULTILINE,
)


@pytest.mark.slow
def test_launcher_duration_0_stops_at_the_road_end_and_prints_the_outcome():
    """``--duration 0`` on a 30 m straight at 20 m/s, without the safety system (nothing brakes): the run ends at
    the road's end and the outcome is printed. Tolerance on the final s: the launcher checks the end between
    callbacks, once per output period (0.01 s, 0.2 m at 20 m/s); 1 m allows a few periods. The old spelling of
    the road parameters is accepted (with its deprecation note)."""
    result = _run(
        "nonplanar-launch --no-safety --road straight --road-params 'length=30' --speed 20 --duration 0",
        timeout_s=RUN_TIMEOUT_S,
    )
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr
    assert '--road-params is deprecated' in result.stderr
    m = _OUTCOME.search(result.stdout)
    assert m is not None, result.stdout
    assert m.group(1) == 'kept control', result.stdout
    assert 30.0 <= float(m['s']) <= 31.0, result.stdout
    assert float(m['t']) == pytest.approx(30.0 / 20.0, abs=0.1), result.stdout  # no braking: s = v t
    assert float(m['f']) == 0.0  # no planner in the graph, so no intervention
