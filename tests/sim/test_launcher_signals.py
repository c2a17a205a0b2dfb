"""SIGINT and SIGTERM stop nonplanar-launch cleanly in every layout, at any instant (issue 17).

Each run starts the launcher in a session of its own (its process group holds the whole graph), waits for a line
of its output that marks an instant of the start-up or of the run, sends the signal and asserts: exit code 0, no
traceback in the output, and no process of the group left. The instants, by the line waited for:

* ``starting the graph``: the launcher has parsed its arguments; it (one process) or its children are importing
  rclpy, numpy and scipy, before any ``rclpy.init``;
* the first node's log line (``[ego.``): the nodes are being created, DDS discovery is under way;
* ``configured:`` (safety_node, the last node up): the graph runs.

A run takes 2-10 s of wall time, so each layout has five runs (the issue's 20 runs per layout were measured by
hand with the same plan, see the report of this change); the road is 3 km long, so no run ends by itself first.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading

import pytest
from rostest_util import SETUP, fresh_domain_id, process_group_members

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

#: Wall time for the line that marks an instant (up to 5 cold processes on 2 busy cores, DDS discovery) [s].
LINE_TIMEOUT_S = 120.0
#: Wall time for the launcher to stop once signalled: its children may still be importing (they are stopped
#: once started, launcher.START_TIMEOUT_S) and then stop within launcher.stop_processes' bounds [s].
STOP_TIMEOUT_S = 120.0
#: The graph: a long road (no run ends before it is signalled), until its end.
GRAPH = '--road straight --road-param length=3000 --duration 0'

STARTING, CREATING, RUNNING = 'starting the graph', '[ego.', 'configured:'


class _Launch:
    """``nonplanar-launch ARGS`` in a session of its own; its merged output read by a thread."""

    def __init__(self, args: str):
        env = {
            'HOME': os.environ.get('HOME', '/tmp'),
            'PATH': '/usr/local/bin:/usr/bin:/bin',
            'ROS_DOMAIN_ID': str(fresh_domain_id()),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        }
        self.proc = subprocess.Popen(
            ['bash', '--norc', '--noprofile', '-c', f'source {SETUP} && exec nonplanar-launch {args}'],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def text(self) -> str:
        with self._cond:
            return ''.join(self.lines)

    def wait_line(self, token: str, timeout_s: float) -> bool:
        with self._cond:
            return self._cond.wait_for(
                lambda: any(token in line for line in self.lines) or self.proc.poll() is not None, timeout_s
            ) and any(token in line for line in self.lines)

    def stop(self, sig: signal.Signals) -> tuple[int, list[int]]:
        """Send ``sig``; (exit code, pids of the group still alive afterwards)."""
        self.proc.send_signal(sig)
        code = self.proc.wait(timeout=STOP_TIMEOUT_S)
        self._reader.join(timeout=10.0)
        return code, process_group_members(self.proc.pid)

    def kill_group(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()


def _stop_cleanly_at(layout: str, plan) -> None:
    for instant, sig in plan:
        launch = _Launch(f'{layout} {GRAPH}')
        try:
            assert launch.wait_line(instant, LINE_TIMEOUT_S), f'no {instant!r} line:\n{launch.text()}'
            code, left = launch.stop(sig)
        finally:
            if launch.proc.poll() is None or process_group_members(launch.proc.pid):
                launch.kill_group()
        what = f'{layout or "one process"}, {sig.name} at {instant!r}'
        text = launch.text()
        assert code == 0, f'{what}: exit code {code}\n{text}'
        assert 'Traceback' not in text, f'{what}: a traceback\n{text}'
        assert left == [], f'{what}: processes left {left}\n{text}'


def test_one_process_layout_stops_cleanly_on_sigint_and_sigterm_at_any_instant():
    plan = [
        (STARTING, signal.SIGINT),
        (STARTING, signal.SIGTERM),
        (CREATING, signal.SIGINT),
        (RUNNING, signal.SIGTERM),
        (RUNNING, signal.SIGINT),
    ]
    _stop_cleanly_at('', plan)


def test_processes_layout_stops_cleanly_on_sigint_and_sigterm_at_any_instant():
    plan = [
        (STARTING, signal.SIGTERM),
        (STARTING, signal.SIGINT),
        (CREATING, signal.SIGINT),
        (RUNNING, signal.SIGTERM),
        (RUNNING, signal.SIGINT),
    ]
    _stop_cleanly_at('--processes', plan)


def test_composed_layout_stops_cleanly_on_sigint_and_sigterm_at_any_instant():
    plan = [
        (STARTING, signal.SIGINT),
        (STARTING, signal.SIGTERM),
        (CREATING, signal.SIGTERM),
        (RUNNING, signal.SIGINT),
        (RUNNING, signal.SIGTERM),
    ]
    _stop_cleanly_at('--compose', plan)
