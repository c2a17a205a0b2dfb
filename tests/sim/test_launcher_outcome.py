"""nonplanar-launch --processes / --compose: the outcome line at the end, and ``--duration 0`` ends at the road's end
(issue 17), as the one-process layout does (tests/sim/test_launcher_cli.py).

Every run is the installed executable in a fresh shell that only sources the overlay, without the safety system
(nothing brakes: the car coasts at about 20 m/s), on a short straight, so a run takes a few seconds of sim time.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess

import pytest
from rostest_util import SETUP, fresh_domain_id

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

#: Wall time of a run: 3 or 2 cold processes on 2 busy cores, DDS discovery, 1.5 s of sim time [s].
RUN_TIMEOUT_S = 240.0
#: The speed and the simulator's output period: the simulator checks the road's end once per period, so the run
#: ends at the first state with s >= the road's length, at most one period (0.2 m at 20 m/s) beyond it.
SPEED, PERIOD_S = 20.0, 0.01

#: The outcome line (demo.outcome_line).
_OUTCOME = re.compile(
    r'^(kept control|LOSS OF CONTROL \(.*\)): max \|y\| (?P<y>[\d.]+) m, min speed (?P<v>[\d.]+) m/s, '
    r'max intervention (?P<f>[\d.]+) N, final s (?P<s>[\d.]+) m at sim time (?P<t>[\d.]+) s$',
    re.MULTILINE,
)


def _launch(args: str) -> subprocess.CompletedProcess:
    env = {
        'HOME': os.environ.get('HOME', '/tmp'),
        'PATH': '/usr/local/bin:/usr/bin:/bin',
        'ROS_DOMAIN_ID': str(fresh_domain_id()),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
    }
    proc = subprocess.Popen(
        ['bash', '--norc', '--noprofile', '-c', f'source {SETUP} && exec nonplanar-launch {args}'],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its process group is the whole graph
    )
    try:
        stdout, stderr = proc.communicate(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:  # a run that does not end: no process of it may outlive the test
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate()
        pytest.fail(f'nonplanar-launch {args}: not ended after {RUN_TIMEOUT_S} s\n{stdout}\n{stderr}')
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def _outcome(result: subprocess.CompletedProcess) -> re.Match:
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr
    matches = list(_OUTCOME.finditer(result.stdout))
    assert len(matches) == 1, result.stdout  # one outcome line, at the end
    assert result.stdout.rstrip().endswith(matches[0].group(0)), result.stdout
    return matches[0]


@pytest.mark.parametrize('layout', ['--processes', '--compose'])
def test_duration_0_ends_at_the_road_end_and_prints_the_outcome(layout):
    """A 30 m straight: the simulator stops at the road's end (stop_at_road_end), its process ends the run, and
    the launcher prints the outcome it recorded. Final s: in [30, 30 + one period's travel] (plus 0.05 m for the
    outcome line's rounding to 0.1 m); sim time: 30 m at 20 m/s less the coasting losses, 0.05 s (the drag and
    rolling resistance slow the car by less than 0.2 m/s over 1.5 s: under 0.01 s)."""
    m = _outcome(_launch(f'{layout} --no-safety --road straight --road-param length=30 --speed {SPEED} --duration 0'))
    assert m.group(1) == 'kept control'
    assert 30.0 - 0.05 <= float(m['s']) <= 30.0 + SPEED * PERIOD_S + 0.05, m.group(0)
    assert float(m['t']) == pytest.approx(30.0 / SPEED, abs=0.05), m.group(0)
    assert float(m['f']) == 0.0  # no planner in the graph
    assert float(m['v']) == pytest.approx(SPEED, abs=0.5), m.group(0)  # coasting: a little below 20 m/s


def test_processes_with_a_duration_prints_the_outcome_of_the_whole_run():
    """``--duration 1`` on a 200 m straight: the outcome covers the run up to the duration, as the one-process
    layout's does (sim time within one output period of 1 s; s = 20 m/s x 1 s less coasting losses, 0.3 m)."""
    args = f'--processes --no-safety --road straight --road-param length=200 --speed {SPEED} --duration 1'
    m = _outcome(_launch(args))
    assert m.group(1) == 'kept control'
    assert float(m['t']) == pytest.approx(1.0, abs=PERIOD_S + 1e-9), m.group(0)
    assert float(m['s']) == pytest.approx(SPEED * 1.0, abs=0.3), m.group(0)
