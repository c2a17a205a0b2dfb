"""Launch supervision (launcher.supervise, nonplanar-launch --processes / --compose) as with ros2 launch.

A process that ends is reported and the others keep running; one with respawn is started again after its delay
(a crash loop is given up); the simulator ending its run (exit code 0) stops the graph; SIGINT and SIGTERM to the
launcher stop every process, none left behind. First with stub processes (no ROS, fast), then the real graph.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from rostest_util import spin_until, start_in_fresh_shell

from nonplanar_msgs_py import TOPICS, BrakeCorrection

pytestmark = pytest.mark.multiprocess
NS = '/ego'


# ----------------------------------------------------------------------------- processes, from /proc


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of ``pid`` from /proc, or None when there is no such process."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except (OSError, IndexError):
        return None
    return fields[0], int(fields[1])


def _alive(pid: int) -> bool:
    """A process that runs (a zombie, ended but not yet reaped, does not)."""
    stat = _stat(pid)
    return stat is not None and stat[0] != 'Z'


def _children(pid: int) -> dict[int, list[str]]:
    """The live child processes of ``pid`` and their command lines."""
    found = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        stat = _stat(int(entry))
        if stat is None or stat[1] != pid or stat[0] == 'Z':
            continue
        try:
            found[int(entry)] = Path(f'/proc/{entry}/cmdline').read_bytes().decode().split('\0')
        except OSError:
            continue
    return found


class _Output:
    """Collects a process's (text) stdout in a thread, so that it never blocks on a full pipe."""

    def __init__(self, proc: subprocess.Popen):
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(proc.stdout,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line)

    def text(self) -> str:
        return ''.join(list(self.lines))

    def close(self, timeout_s: float = 5.0) -> str:
        self._thread.join(timeout_s)
        return self.text()


def _stop(proc: subprocess.Popen, sig: int | None, seen_pids, timeout_s: float = 40.0) -> tuple[int, list[int]]:
    """Send ``sig`` (if not None) to the launcher and wait for it to exit (bounded); returns its exit code and the
    processes of ``seen_pids`` still running once it has exited (left behind). Those are then killed, and so is
    the launcher if it does not exit in time (the test fails): nothing leaks into the next test."""
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    try:
        code = proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        code = None
    left = [pid for pid in seen_pids if _alive(pid)]
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    if code is None:
        raise AssertionError(f'the launcher did not exit within {timeout_s} s (signal {sig!r})')
    return code, left


# ----------------------------------------------------------------------------- stub processes

# A stub node: writes its pid to DIR/NAME.pid, exits 0 on SIGINT / SIGTERM (as a node does), else waits.
_STUB = textwrap.dedent(
    """
    import os, signal, sys, time
    directory, name, mode = sys.argv[1:4]
    marker = os.path.join(directory, name + '.started')
    if mode == 'crash':
        raise SystemExit(3)
    if mode == 'crash-once' and not os.path.exists(marker):
        open(marker, 'w').close()
        raise SystemExit(4)
    if mode == 'end-run':  # the simulator: ends the run with exit code 0 once the keeper is up
        while not os.path.exists(os.path.join(directory, 'keeper.pid')):
            time.sleep(0.02)
        raise SystemExit(0)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: sys.exit(0))
    with open(os.path.join(directory, name + '.pid.tmp'), 'w') as f:
        f.write(str(os.getpid()))
    os.replace(os.path.join(directory, name + '.pid.tmp'), os.path.join(directory, name + '.pid'))
    while True:
        signal.pause()
    """
)

# The supervisor on the children described in argv[1] (JSON), its log on stdout; after it returns: whether the
# default SIGINT / SIGTERM handling is back.
_SUPERVISOR = textwrap.dedent(
    """
    import json, logging, signal, sys
    from nonplanar_bringup.launcher import Child, supervise
    logging.basicConfig(level=logging.INFO, stream=sys.stdout, format='%(levelname)s %(message)s')
    conf = json.loads(sys.argv[1])
    children = [Child(c['name'], tuple(c['argv']), c['respawn'], c['delay'], c['ends_run']) for c in conf['children']]
    rc = supervise(children, respawn_limit=conf['limit'], respawn_window_s=60.0)
    restored = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    restored = restored and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    print('handlers restored', restored, flush=True)
    raise SystemExit(rc)
    """
)


def _stub(tmp_path, name, mode='keep', respawn=False, delay=0.0, ends_run=False) -> dict:
    argv = [sys.executable, '-c', _STUB, str(tmp_path), name, mode]
    return {'name': name, 'argv': argv, 'respawn': respawn, 'delay': delay, 'ends_run': ends_run}


def _supervisor(children, limit=5) -> tuple[subprocess.Popen, _Output]:
    conf = json.dumps({'children': children, 'limit': limit})
    proc = subprocess.Popen(
        [sys.executable, '-c', _SUPERVISOR, conf], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    return proc, _Output(proc)


def _wait(predicate, timeout_s: float) -> bool:
    """Poll ``predicate`` (a file, a log line) every 20 ms until it holds or ``timeout_s`` has passed."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _pid(tmp_path, name, supervisor: subprocess.Popen, timeout_s=20.0) -> int:
    """The pid of stub ``name`` once it is up (it writes it); fails if the supervisor ends first."""
    path = tmp_path / f'{name}.pid'
    assert _wait(lambda: path.exists() or supervisor.poll() is not None, timeout_s), f'{name} did not start'
    assert path.exists(), f'the supervisor ended (exit code {supervisor.returncode}) before {name} was up'
    return int(path.read_text())


def test_a_process_that_ends_abnormally_is_reported_and_the_others_keep_running(tmp_path):
    """The 'simulator' (ends_run) crashes with exit code 3: reported, not restarted (no respawn), and the run
    is not over (only its exit code 0 ends it): the keeper keeps running until SIGTERM; exit code 1, naming it."""
    proc, out = _supervisor([_stub(tmp_path, 'keeper'), _stub(tmp_path, 'sim', 'crash', ends_run=True)])
    keeper = _pid(tmp_path, 'keeper', proc)
    try:
        assert _wait(lambda: 'sim (pid' in out.text(), 20.0), out.text()
        assert _wait(lambda: 'not restarted (no respawn); the other processes keep running' in out.text(), 20.0)
        assert _alive(keeper) and proc.poll() is None  # after the report: the supervisor and the keeper go on
    finally:
        code, left = _stop(proc, signal.SIGTERM, [keeper])
    text = out.close()
    assert code == 1, text
    assert 'ended (exit code 3)' in text
    assert 'sim ended abnormally and was not restarted: exit code 3' in text
    assert 'SIGTERM: stopping the graph' in text and 'handlers restored True' in text
    assert left == []  # the keeper stopped by the supervisor


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_sigint_and_sigterm_stop_every_process_and_restore_the_handlers(tmp_path, sig):
    proc, out = _supervisor([_stub(tmp_path, 'a'), _stub(tmp_path, 'b', respawn=True)])
    pids = [_pid(tmp_path, 'a', proc), _pid(tmp_path, 'b', proc)]
    code, left = _stop(proc, sig, pids)
    text = out.close()
    assert code == 0, text  # both stopped cleanly (exit 0 on SIGINT); b's respawn does not restart it
    assert f'{sig.name}: stopping the graph' in text and 'handlers restored True' in text
    assert 'restarted' not in text
    assert left == []


def test_a_respawn_process_is_started_again_after_its_delay(tmp_path):
    """Exit code 4 the first time, then up: one restart, a new pid; a restarted process is no failure."""
    proc, out = _supervisor([_stub(tmp_path, 'keeper'), _stub(tmp_path, 'node', 'crash-once', True, 0.2)])
    pids = [_pid(tmp_path, 'keeper', proc)]
    try:
        pids.append(_pid(tmp_path, 'node', proc))  # the second process: the first one exited without a pid file
        assert _wait(lambda: 'node restarted (pid' in out.text(), 20.0), out.text()
        assert all(_alive(pid) for pid in pids)
    finally:
        code, left = _stop(proc, signal.SIGINT, pids)
    text = out.close()
    assert code == 0, text
    assert 'node (pid' in text and 'ended (exit code 4); respawning in 0.2 s' in text
    assert f'node restarted (pid {pids[1]}; restart 1 in 60 s)' in text


def test_a_crash_loop_is_given_up_and_the_launcher_exits_when_nothing_runs(tmp_path):
    """Exit code 3 at once, every time, respawn without delay, at most 3 restarts: 4 runs, then an error; with
    no process left the launcher ends by itself (within the bound), exit code 1."""
    proc, out = _supervisor([_stub(tmp_path, 'crasher', 'crash', respawn=True)], limit=3)
    code, _ = _stop(proc, None, [], timeout_s=30.0)
    text = out.close()
    assert code == 1, text
    assert text.count('ended (exit code 3); respawning') == 3
    assert 'restart 3 in 60 s' in text and 'restart 4' not in text
    assert 'after 3 restarts in 60 s: a crash loop, not restarted again' in text
    assert 'every process of the graph has ended' in text


def test_the_simulator_ending_its_run_stops_the_graph(tmp_path):
    proc, out = _supervisor([_stub(tmp_path, 'keeper'), _stub(tmp_path, 'sim', 'end-run', ends_run=True)])
    keeper = _pid(tmp_path, 'keeper', proc)
    code, left = _stop(proc, None, [keeper], timeout_s=30.0)
    text = out.close()
    assert code == 0, text
    assert 'ended the run (exit code 0): stopping the graph' in text
    assert left == []  # the keeper stopped by the supervisor


# ----------------------------------------------------------------------------- the real graph


class _Probe:
    """Counts odometry and records the brake corrections' stamps, in this process (private Context)."""

    def __init__(self, context):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node('supervise_probe', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.odom = 0
        self.stamps: list[int] = []
        odom, corr = TOPICS['odom'], TOPICS['brake_correction']
        self.node.create_subscription(odom.msg_type, f'{NS}/{odom.name}', self._on_odom, odom.qos)
        self.node.create_subscription(
            corr.msg_type,
            f'{NS}/{corr.name}',
            lambda m: self.stamps.append(BrakeCorrection.from_msg(m).stamp_ns),
            corr.qos,
        )

    def _on_odom(self, _msg) -> None:
        self.odom += 1

    def until(self, predicate, timeout_s: float) -> bool:
        return spin_until(self.executor, predicate, timeout_s)

    def correction_after(self, stamp_ns: int, timeout_s: float) -> bool:
        """A brake correction stamped after ``stamp_ns`` arrives: the planner is back in the loop."""
        return self.until(lambda: bool(self.stamps) and self.stamps[-1] > stamp_ns, timeout_s)

    def odometry_goes_on(self, count: int, timeout_s: float) -> bool:
        """``count`` more odometry messages arrive: the simulator and its lockstep partners keep running."""
        target = self.odom + count
        return self.until(lambda: self.odom >= target, timeout_s)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def _pid_of(launcher: subprocess.Popen, node: str) -> int | None:
    """The launcher's child that runs ``node``: its executable (--processes) or a container hosting it."""
    for pid, argv in _children(launcher.pid).items():
        if any(os.path.basename(a) == node for a in argv[:2]) or node in argv[2:]:
            return pid
    return None


#: Wall time allowed for the graph to start (5 cold processes on 2 busy cores, DDS discovery) [s].
START_TIMEOUT_S = 90.0
#: Wall time allowed for a killed process to be reported, restarted and back in the graph [s].
RESPAWN_TIMEOUT_S = 60.0


@pytest.mark.slow
def test_processes_layout_restarts_a_killed_respawn_node_keeps_the_others_and_stops_on_sigterm(
    ros_context_on_fresh_domain,
):
    """nonplanar-launch --processes, run without end: safety_node (respawn) SIGKILLed is restarted (a new pid,
    its corrections come back); road_map_node (no respawn) SIGKILLed is reported and left; the other processes
    keep their pids and the lockstep goes on throughout. SIGTERM then stops everything (none left behind),
    exit code 1 for the road map that ended abnormally and was not restarted."""
    context, domain = ros_context_on_fresh_domain
    probe = _Probe(context)
    proc = start_in_fresh_shell('nonplanar-launch --processes --duration 0', domain)
    out = _Output(proc)
    names = ('sim_node', 'driver_node', 'ebd_node', 'road_map_node', 'safety_node')
    seen: set[int] = set()
    try:
        assert probe.until(lambda: len(probe.stamps) >= 5, START_TIMEOUT_S), out.text()
        pids = {name: _pid_of(proc, name) for name in names}
        assert None not in pids.values(), (pids, out.text())
        seen |= set(pids.values())

        os.kill(pids['safety_node'], signal.SIGKILL)
        assert probe.until(lambda: 'safety_node restarted (pid' in out.text(), RESPAWN_TIMEOUT_S), out.text()
        new_safety = _pid_of(proc, 'safety_node')
        assert new_safety not in (None, pids['safety_node'])
        seen.add(new_safety)
        last = probe.stamps[-1]
        assert probe.correction_after(last, RESPAWN_TIMEOUT_S), 'the restarted planner published no correction'
        assert f'safety_node (pid {pids["safety_node"]}) ended (killed by SIGKILL); respawning in 0.5 s' in out.text()

        os.kill(pids['road_map_node'], signal.SIGKILL)
        report = f'road_map_node (pid {pids["road_map_node"]}) ended (killed by SIGKILL); not restarted (no respawn)'
        assert probe.until(lambda: report in out.text(), RESPAWN_TIMEOUT_S), out.text()
        assert probe.odometry_goes_on(20, RESPAWN_TIMEOUT_S), 'the simulator stopped after the road map ended'
        assert _pid_of(proc, 'road_map_node') is None
        for name in ('sim_node', 'driver_node', 'ebd_node'):
            assert _alive(pids[name]) and _pid_of(proc, name) == pids[name], name
        assert _alive(new_safety) and proc.poll() is None
    finally:
        seen |= set(_children(proc.pid))
        code, left = _stop(proc, signal.SIGTERM, seen)
        probe.close()
    text = out.close()
    assert 'SIGTERM: stopping the graph' in text
    assert 'road_map_node ended abnormally and was not restarted: killed by SIGKILL' in text
    assert code == 1, text
    assert left == [], 'processes left behind'


@pytest.mark.slow
def test_composed_layout_restarts_the_planner_container_and_stops_on_sigint(ros_context_on_fresh_domain):
    """nonplanar-launch --compose: the planner's container (safety_node has respawn) SIGKILLed is restarted and
    its corrections come back while the lockstep loop's container keeps running; SIGINT stops both, exit 0."""
    context, domain = ros_context_on_fresh_domain
    probe = _Probe(context)
    proc = start_in_fresh_shell('nonplanar-launch --compose --duration 0', domain)
    out = _Output(proc)
    seen: set[int] = set()
    try:
        assert probe.until(lambda: len(probe.stamps) >= 5, START_TIMEOUT_S), out.text()
        loop, planner = _pid_of(proc, 'sim_node'), _pid_of(proc, 'safety_node')
        assert None not in (loop, planner) and loop != planner, out.text()
        seen |= {loop, planner}
        os.kill(planner, signal.SIGKILL)
        restarted = 'graph_container(road_map_node, safety_node) restarted (pid'
        assert probe.until(lambda: restarted in out.text(), RESPAWN_TIMEOUT_S), out.text()
        new_planner = _pid_of(proc, 'safety_node')
        assert new_planner not in (None, planner)
        seen.add(new_planner)
        assert probe.correction_after(probe.stamps[-1], RESPAWN_TIMEOUT_S), 'the restarted planner is not back'
        assert probe.odometry_goes_on(20, RESPAWN_TIMEOUT_S)
        assert _pid_of(proc, 'sim_node') == loop and _alive(loop)
    finally:
        seen |= set(_children(proc.pid))
        code, left = _stop(proc, signal.SIGINT, seen)
        probe.close()
    text = out.close()
    assert f'graph_container(road_map_node, safety_node) (pid {planner}) ended (killed by SIGKILL)' in text
    assert 'SIGINT: stopping the graph' in text
    assert code == 0, text  # the restarted container is no failure, and both stopped cleanly
    assert left == [], 'processes left behind'
