"""Helpers for ROS tests: bounded spinning, per-run domain ids, processes from a fresh shell. No fixed sleeps."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUP = ROOT / 'ros2_ws' / 'install' / 'setup.bash'


def spin_until(executor, predicate, timeout_s: float = 10.0, step_s: float = 0.02) -> bool:
    """``executor.spin_once`` in bounded steps until ``predicate()`` holds or ``timeout_s`` (wall) passes."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=step_s)
    return True


def statuses_named(reports, name: str) -> list:
    """Every status named ``name`` in ``reports`` (DiagnosticReport values), oldest first. The project's nodes name
    a status ``'<fully qualified node name>: <component>'``, e.g. ``'/ego/safety_node: planner'``."""
    return [st for report in reports for st in report.statuses if st.name == name]


def last_status(reports, name: str):
    """The latest status named ``name`` in ``reports`` (see :func:`statuses_named`), or None."""
    found = statuses_named(reports, name)
    return found[-1] if found else None


def fault_test_args(config, rate_hz: float) -> list[str]:
    """``--ros-args`` for a node under the per-message fault tests: the shipped parameter file, sim time, its rate,
    and ``sample_window`` 0 so that every input message is decoded as it arrives (the sampled reading of the
    streams, SampledInputs, is tested in tests/nodes/test_safety_node.py)."""
    args = ['--ros-args', '--params-file', str(config), '-p', 'use_sim_time:=true', '-p', f'rate_hz:={rate_hz}']
    return args + ['-p', 'sample_window:=0.0']


def fresh_domain_id() -> int:
    """A ROS domain id for one multi-process test run (0-101 are valid with Fast DDS; keep 5-94)."""
    return 5 + (os.getpid() * 7 + time.monotonic_ns() // 1_000_000) % 90


def start_in_fresh_shell(cmd: str, domain: int, extra_env: dict[str, str] | None = None) -> subprocess.Popen:
    """``exec CMD`` in a shell with a minimal environment that only sources the overlay, on ``domain``, loopback
    only; stdout and stderr together in ``proc.stdout`` (text). The process leads a session of its own (its process
    group id is its pid), so :func:`wait_exit` finds and kills whatever of it is left."""
    env = {
        'HOME': os.environ.get('HOME', '/tmp'),
        'PATH': '/usr/local/bin:/usr/bin:/bin',
        'ROS_DOMAIN_ID': str(domain),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        **(extra_env or {}),
    }
    return subprocess.Popen(
        ['bash', '--norc', '--noprofile', '-c', f'source {SETUP} && exec {cmd}'],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def stop_process(proc: subprocess.Popen, sig=signal.SIGINT, timeout_s: float = 20.0) -> tuple[int, str]:
    """Send ``sig``, wait (bounded) for exit; returns (exit code, output). Kills on timeout."""
    if proc.poll() is None:
        proc.send_signal(sig)
    return wait_exit(proc, timeout_s, f' after {sig!r}')


#: Wall time to collect the output of a killed process group [s].
KILL_DRAIN_TIMEOUT_S = 10.0


#: Step of the bounded wait for killed processes to end [s] (polling /proc: no event tells when they are gone).
KILL_POLL_S = 0.02


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL to the process group ``proc`` leads (or to ``proc`` alone if it leads none), then wait, at most
    :data:`KILL_DRAIN_TIMEOUT_S`, until no live process of the group is left: a killed process runs on until the
    kernel has torn it down, which on a loaded machine is not at once."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        if proc.poll() is None:
            proc.kill()
        return
    deadline = time.monotonic() + KILL_DRAIN_TIMEOUT_S
    while process_group_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(KILL_POLL_S)


def _drain(proc: subprocess.Popen) -> str:
    """The rest of ``proc``'s output after a kill, bounded: a process outside its group may still hold the pipe."""
    try:
        out, _ = proc.communicate(timeout=KILL_DRAIN_TIMEOUT_S)
        return out or ''
    except subprocess.TimeoutExpired:
        if proc.stdout is not None:
            proc.stdout.close()
        proc.wait(timeout=KILL_DRAIN_TIMEOUT_S)
        return '(output not collected: a process outside its group holds the pipe)'


def wait_exit(proc: subprocess.Popen, timeout_s: float = 30.0, after: str = '') -> tuple[int, str]:
    """Wait (bounded) for the process to exit and its output to end; returns (exit code, output).

    Fails, after killing them, when the process has not exited within ``timeout_s`` or when processes of the group
    it leads outlive it (they would keep its output pipe open and run on after the test)."""
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        running = proc.poll() is None
        _kill_group(proc)
        out = _drain(proc)
        what = 'did not exit' if running else 'exited, but processes of its group kept its output open,'
        raise AssertionError(f'process {what} within {timeout_s} s{after}:\n{out}') from None
    left = process_group_members(proc.pid)  # a group with the id of an exited process: it led it
    if left:
        _kill_group(proc)
        raise AssertionError(f'processes {left} of its group outlived it{after}:\n{out}')
    return proc.returncode, out


class NodeHarness:
    """A node under test plus a peer node that publishes every contract topic and records outputs.

    ``outputs``: contract keys whose messages the peer collects (decoded with ``codecs[key]``).
    Time is driven through /clock when the node uses sim time (``advance``).
    """

    def __init__(self, context, node, outputs: dict, inputs=(), namespace='/ego', timeout_s=10.0):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from nonplanar_msgs_py import TOPICS, ClockTime

        self._clock_codec = ClockTime
        self.node = node
        self.peer = rclpy.create_node('test_peer', namespace=namespace, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(self.peer)
        # Publishers for every contract topic the node under test does not publish itself: a peer publisher on
        # an output topic would also "match" the peer's own subscription and hide a missing match with the node.
        self.pubs = {
            k: self.peer.create_publisher(s.msg_type, s.name, s.qos) for k, s in TOPICS.items() if k not in outputs
        }
        self.received = {k: [] for k in outputs}
        subs = []
        for key, codec in outputs.items():
            spec = TOPICS[key]
            subs.append(
                self.peer.create_subscription(
                    spec.msg_type, spec.name, lambda m, k=key, c=codec: self.received[k].append(c.from_msg(m)), spec.qos
                )
            )
        self.t_ns = 1_000_000_000
        ok = spin_until(
            self.executor,
            lambda: (
                all(self.pubs[k].get_subscription_count() > 0 for k in inputs)
                # the peer's readers matched the node's writers (what delivery needs), both directions
                and all(sub.get_publisher_count() > 0 for sub in subs)
            ),
            timeout_s,
        )
        assert ok, 'node under test did not match the test peer'

    def publish(self, key, value):
        self.pubs[key].publish(value.to_msg() if hasattr(value, 'to_msg') else value)

    def drain(self, n=25):
        """spin_once runs one callback at a time: run up to ``n`` pending callbacks."""
        for _ in range(n):
            self.executor.spin_once(timeout_sec=0.0)

    def advance(self, seconds, step=0.01, each_step=None):
        """Advance /clock in ``step`` increments; ``each_step(t_ns)`` publishes inputs; drains each step."""
        for _ in range(round(seconds / step)):
            self.t_ns += round(step * 1e9)
            self.pubs['clock'].publish(self._clock_codec(self.t_ns).to_msg())
            if each_step is not None:
                each_step(self.t_ns)
            target = self.t_ns
            spin_until(self.executor, lambda target=target: self.node.get_clock().now().nanoseconds >= target, 5.0)
            self.drain()

    def replace_node(self, factory, idle_steps: int, step_s: float, each_step):
        """Destroy the node under test, keep /clock and ``each_step(t_ns)`` going for ``idle_steps`` steps with
        no node there (a crash / restart mid-run), then create ``factory()`` and spin it; returns it."""
        context = self.node.context
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        for _ in range(idle_steps):
            self.t_ns += round(step_s * 1e9)
            self.pubs['clock'].publish(self._clock_codec(self.t_ns).to_msg())
            each_step(self.t_ns)
            self.drain(5)
        self.node = factory(context)
        self.executor.add_node(self.node)
        return self.node

    def last_status(self, name):
        for report in reversed(self.received.get('diagnostics', [])):
            for st in report.statuses:
                if st.name == name:
                    return st
        return None

    def close(self):
        self.executor.shutdown()
        self.peer.destroy_node()
        self.node.destroy_node()


def ebd_node_harness(context, namespace: str = '/ego') -> NodeHarness:
    """An ebd_node in ``context`` under ``namespace`` with a peer that plays its inputs (IMU, pedal, correction,
    odometry, /clock) and records its outputs (wheel brake command, diagnostics)."""
    from nonplanar_msgs_py import DiagnosticReport, WheelBrakeCommand
    from nonplanar_safety.nodes.ebd_node import EbdNode

    return NodeHarness(
        context,
        EbdNode(context=context, namespace=namespace),
        outputs={'wheel_brake_command': WheelBrakeCommand, 'diagnostics': DiagnosticReport},
        inputs=('imu', 'brake_pedal', 'brake_correction', 'odom', 'clock'),
        namespace=namespace,
    )


def process_group_members(pgid: int) -> list[int]:
    """The pids of the live processes of process group ``pgid`` (a /proc scan; zombies do not count)."""
    members = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat', encoding='ascii', errors='replace') as f:
                fields = f.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if fields[0] != 'Z' and int(fields[2]) == pgid:  # state, ppid, pgrp
            members.append(int(entry))
    return members
