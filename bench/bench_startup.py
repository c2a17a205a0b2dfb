"""Start-up time: each console script's ``--help``, and each node's time to its first output from its inputs.

* ``--help``: every console script of the packages (read from their setup.py), run ``--runs`` times (default 5),
  a fresh process each, with this process's environment (``make bench`` sources the overlay): the median wall
  time from the process start to its exit (the fastest run beside it), and its CPU time (user + system). Target:
  the median under :data:`HELP_TARGET_S`. A run must exit 0 and print a usage line; a console script that is
  declared but not installed (``make setup`` not run since it was added) is reported as missing and misses the
  target.
* nodes: safety_node, road_map_node and ebd_node, the installed executables, each started with its shipped
  parameter file on a domain of the bench's own (``--domain``, default a fresh one; loopback only; the project's
  Fast DDS profile), on the system clock. The bench's own rclpy publishers (created before the node starts, in a
  context of their own) play the node's inputs the whole time, stamped with the current time. Three times are
  taken from the process start: ``match_s``, when every input publisher has matched the node's subscription and
  the bench's subscription has matched the node's output (the node can receive its inputs); ``first_any_s``, its
  first output message of any kind; ``first_s``, its first output computed from the inputs:

  - safety_node: the first ``safety/brake_correction`` that brakes (F1 - B < -100 N; 20 m/s at s = 20 m
    towards the U-turn, where the planner must brake; a zero correction is what it sends without inputs);
  - road_map_node: the first ``road/patch`` cut at the odometry (vehicle at s = 60 m: the patch starts past
    s = 40 m; before any odometry it starts at the road's start);
  - ebd_node: the first ``ebd/brake_command`` stamped with one of the bench's IMU stamps (the static-load
    watchdog's commands carry the node's own time).

  Target: ``first_s - match_s`` under :data:`NODE_TARGET_S` (the issue's "first output within 1 s of its
  inputs"). Waits are bounded (``--timeout``, default 30 s); no fixed sleeps.

Writes ``out/bench/startup.json`` (``meets_target`` per entry and overall) and prints a table against the targets.
Wall times depend on the load of the shared machine: the CPU time and the load average are printed beside them.

    python bench/bench_startup.py [--runs N] [--only NAME ...] [--no-help] [--no-nodes] [--domain ID]
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
CONFIG = SRC / 'nonplanar_safety' / 'config'
FASTDDS_PROFILE = SRC / 'nonplanar_msgs_py' / 'config' / 'fastdds_localhost.xml'
OUT = ROOT / 'out' / 'bench' / 'startup.json'

#: Target of a console script's ``--help``, process start to exit, idle machine [s] (issue 17).
HELP_TARGET_S = 0.3
#: Target of a node's first output from its inputs, after it can receive them [s] (issue 17).
NODE_TARGET_S = 1.0
#: Runs of each ``--help`` (median reported).
HELP_RUNS = 5
#: Bound on one ``--help`` run [s]: a help that starts the node instead never ends by itself.
HELP_TIMEOUT_S = 30.0
#: Bound on a node's stop after SIGINT before it is killed [s].
STOP_TIMEOUT_S = 15.0
#: Period of the bench's publishing loop [s] (IMU every period, the other inputs at multiples of it).
TICK_S = 0.01
#: A correction below this brakes (F1 - B [N]): planned from the inputs (a missing input gives exactly 0).
BRAKING_CORRECTION_N = -100.0


def console_scripts(src: Path = SRC) -> list[tuple[str, str]]:
    """(name, ``module:function``) of every console script declared in the setup.py files under ``src``."""
    found = []
    for setup in sorted(src.glob('*/setup.py')):
        for node in ast.walk(ast.parse(setup.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Dict):
                for key, value in zip(node.keys, node.values, strict=True):
                    if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                        for entry in ast.literal_eval(value):
                            name, _, target = entry.partition('=')
                            found.append((name.strip(), target.strip()))
    return found


def _env(domain: int | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(FASTDDS_PROFILE))
    if domain is not None:
        env['ROS_DOMAIN_ID'] = str(domain)
    return env


def _wait(proc: subprocess.Popen, timeout_s: float) -> tuple[int | None, float, float]:
    """Wait for ``proc`` (bounded); (exit code, wall time of the wait's end by perf_counter, CPU seconds) or
    (None, 0, 0) on timeout. ``os.wait4`` gives the child's own CPU time."""
    deadline = time.monotonic() + timeout_s
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            end = time.perf_counter()
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, end, usage.ru_utime + usage.ru_stime
        if time.monotonic() > deadline:
            return None, 0.0, 0.0
        time.sleep(0.002)  # polling a child's exit with a deadline (the wall time is resolved to 2 ms)


def time_help(name: str, runs: int = HELP_RUNS, target_s: float = HELP_TARGET_S) -> dict:
    """``name --help`` ``runs`` times, a fresh process each: median wall and CPU time, and whether it printed a
    usage line and exited 0 every time (``ok``). ``meets_target``: ok and the median under ``target_s``."""
    exe = shutil.which(name)
    if exe is None:
        return {'name': name, 'installed': False, 'ok': False, 'meets_target': False, 'problem': 'not installed'}
    walls, cpus, problem = [], [], ''
    for _ in range(runs):
        # stdout into a file, not a pipe: a program that starts instead of printing its help cannot block the read
        with open(os.devnull, 'w') as devnull, tempfile.TemporaryFile('w+') as stdout:
            t0 = time.perf_counter()
            proc = subprocess.Popen([exe, '--help'], env=_env(), stdout=stdout, stderr=devnull)
            rc, end, cpu = _wait(proc, HELP_TIMEOUT_S)
            if rc is None:
                proc.kill()
                proc.wait()
            stdout.seek(0)
            out = stdout.read()
        if rc is None:
            problem = f'did not exit within {HELP_TIMEOUT_S:g} s'
            break
        walls.append(end - t0)
        cpus.append(cpu)
        if rc != 0 or 'usage:' not in out:
            problem = f'exit code {rc}, {"a" if "usage:" in out else "no"} usage line'
            break
    ok = not problem
    median = statistics.median(walls) if walls else None
    return {
        'name': name,
        'installed': True,
        'ok': ok,
        'runs_s': [round(w, 4) for w in walls],
        'median_s': None if median is None else round(median, 4),
        'min_s': round(min(walls), 4) if walls else None,
        'cpu_median_s': round(statistics.median(cpus), 4) if cpus else None,
        'target_s': target_s,
        'meets_target': ok and median is not None and median < target_s,
        'problem': problem,
    }


# ----------------------------------------------------------------------------- nodes


@dataclass(frozen=True)
class NodeCase:
    """One node under the start-up bench: its executable, parameter file, inputs and the output it is timed by."""

    name: str
    params_file: Path
    inputs: tuple[str, ...]  #: contract keys the bench publishes
    output: str  #: contract key of the output
    criterion: str  #: what counts as the first output computed from the inputs (printed)


NODE_CASES = (
    NodeCase(
        'safety_node',
        CONFIG / 'safety_node.yaml',
        ('odom', 'imu', 'brake_pedal', 'road_patch'),
        'brake_correction',
        f'first brake_correction with F1 - B < {BRAKING_CORRECTION_N:g} N',
    ),
    NodeCase('road_map_node', CONFIG / 'road_map_node.yaml', ('odom',), 'road_patch', 'first road/patch cut at odom'),
    NodeCase(
        'ebd_node',
        CONFIG / 'ebd.yaml',
        ('imu', 'brake_pedal', 'brake_correction', 'odom'),
        'wheel_brake_command',
        'first ebd/brake_command stamped with a bench IMU stamp',
    ),
)


class _Inputs:
    """The bench's input streams (uturn road): odometry at ``s`` m with 20 m/s, a level IMU, no pedal, no
    correction, the patch over [0, 160] m. :meth:`tick` publishes what is due, stamped with the current time."""

    def __init__(self, node, keys: tuple[str, ...], s: float):
        import numpy as np
        from scipy.spatial.transform import Rotation

        from nonplanar_msgs_py import TOPICS, BrakeCorrection, BrakePedal, ImuSample, OdometryState
        from nonplanar_safety.nodes.road_map_node import patch_to_codec
        from nonplanar_safety.road import load_road, sample_patch

        self._codecs = {'odom': OdometryState, 'imu': ImuSample, 'pedal': BrakePedal, 'corr': BrakeCorrection}
        self.pubs = {k: node.create_publisher(TOPICS[k].msg_type, TOPICS[k].name, TOPICS[k].qos) for k in keys}
        road = load_road('uturn')
        g = road.geometry(np.array([s]), np.array([0.0]))
        self._position = g.p.x[0] + 0.55 * g.normal[0]  # CoM 0.55 m above the surface
        self._quat = Rotation.from_matrix(g.body_frame(np.array([0.0]))[0]).as_quat()
        self._patch = patch_to_codec(sample_patch(road, 0.0, 160.0, ds=1.0, half_width=3.0, dy=1.0), 0, 'map').to_msg()
        self.imu_stamps: set[int] = set()
        self._n = 0

    def tick(self) -> None:
        t = time.time_ns()  # the node runs on the system clock: inputs stamped now are fresh
        every = {'imu': 1, 'odom': 2, 'brake_pedal': 5, 'brake_correction': 5, 'road_patch': 20}
        due = [k for k in self.pubs if self._n % every[k] == 0]
        self._n += 1
        for key in due:
            if key == 'imu':
                self.imu_stamps.add(t)
                msg = self._codecs['imu'](t, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)).to_msg()
            elif key == 'odom':
                msg = self._codecs['odom'](
                    stamp_ns=t,
                    position=self._position,
                    orientation=self._quat,
                    linear_velocity=(20.0, 0.0, 0.0),
                    angular_velocity=(0.0, 0.0, 0.0),
                ).to_msg()
            elif key == 'brake_pedal':
                msg = self._codecs['pedal'](t, force=0.0).to_msg()
            elif key == 'brake_correction':
                msg = self._codecs['corr'](t, 0.0, 0.0, 0.0).to_msg()
            else:
                msg = self._patch
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            self.pubs[key].publish(msg)


def _from_inputs(case: NodeCase, value, inputs: _Inputs) -> bool:
    """Whether the decoded output ``value`` was computed from the bench's inputs (see the module docstring)."""
    if case.output == 'brake_correction':
        return value.f1_minus_b < BRAKING_CORRECTION_N
    if case.output == 'road_patch':
        return float(value.s[0]) > ROAD_MAP_ODOM_S - 20.0
    return value.stamp_ns in inputs.imu_stamps


#: Station of the vehicle in the road_map_node run [m] (the patch then starts 10 m behind it, past the road start).
ROAD_MAP_ODOM_S = 60.0
#: Station of the vehicle in the other runs [m]: 20 m/s there towards the U-turn needs braking.
ODOM_S = 20.0


def time_node(case: NodeCase, domain: int, timeout_s: float = 30.0, target_s: float = NODE_TARGET_S) -> dict:
    """Start ``case.name`` on ``domain`` with its inputs played; the times from the process start (module
    docstring). ``ok``: the node matched and produced an output from its inputs within ``timeout_s``;
    ``meets_target``: ok and ``first_s - match_s`` under ``target_s``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_msgs_py import TOPICS, BrakeCorrection, RoadPatch, WheelBrakeCommand

    codec = {'brake_correction': BrakeCorrection, 'road_patch': RoadPatch, 'wheel_brake_command': WheelBrakeCommand}
    exe = shutil.which(case.name)
    result = {'name': case.name, 'criterion': case.criterion, 'target_s': target_s, 'domain': domain}
    if exe is None:
        return result | {'ok': False, 'meets_target': False, 'problem': 'not installed'}
    context = rclpy.context.Context()
    rclpy.init(args=[], context=context, domain_id=domain)
    proc = None
    try:
        node = rclpy.create_node('startup_bench', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        inputs = _Inputs(node, case.inputs, ROAD_MAP_ODOM_S if case.name == 'road_map_node' else ODOM_S)
        seen: dict[str, float] = {}
        errors: list[str] = []

        def on_output(msg) -> None:
            now = time.perf_counter()
            seen.setdefault('first_any', now)
            try:
                value = codec[case.output].from_msg(msg)
            except ValueError as exc:
                errors.append(str(exc))
                return
            if 'first' not in seen and _from_inputs(case, value, inputs):
                seen['first'] = now

        spec = TOPICS[case.output]
        sub = node.create_subscription(spec.msg_type, spec.name, on_output, spec.qos)
        cmd = [exe, '--ros-args', '--params-file', str(case.params_file)]
        log = tempfile.TemporaryFile('w+')  # a file, not a pipe: a node that logs a lot never blocks on it
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=_env(domain), stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + timeout_s
        next_tick = time.perf_counter()
        while 'first' not in seen and time.monotonic() < deadline and proc.poll() is None:
            if time.perf_counter() >= next_tick:
                inputs.tick()
                next_tick += TICK_S
            executor.spin_once(timeout_sec=max(0.0, min(TICK_S, next_tick - time.perf_counter())))
            if 'match' not in seen and sub.get_publisher_count() > 0:
                if all(p.get_subscription_count() > 0 for p in inputs.pubs.values()):
                    seen['match'] = time.perf_counter()
        exited = proc.poll()
        rc = _stop(proc)
        proc = None
        log.seek(0)
        output = log.read()
        log.close()
        times = {f'{k}_s': round(v - t0, 4) for k, v in seen.items()}
        ok = 'first' in seen and 'match' in seen
        problem = ''
        if not ok:
            problem = (
                f'exited with code {exited} before its first output'
                if exited is not None
                else f'no {"match" if "match" not in seen else "output from the inputs"} within {timeout_s:g} s'
            )
            problem += '; last lines: ' + ' | '.join(output.strip().splitlines()[-3:])
        after_match = round(seen['first'] - seen['match'], 4) if ok else None
        return result | {
            **times,
            'after_match_s': after_match,
            'ok': ok,
            'meets_target': ok and after_match < target_s,
            'stop_returncode': rc,
            'rejected_outputs': len(errors),
            'problem': problem,
        }
    finally:
        if proc is not None:
            _stop(proc)
        context.try_shutdown()


def _stop(proc: subprocess.Popen) -> int:
    """SIGINT the node's process group (it was started in a session of its own), wait (bounded), then SIGKILL;
    the exit code."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        return proc.wait(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.wait()


def fresh_domain() -> int:
    """A ROS domain id for this run (5-94; Fast DDS accepts 0-101)."""
    return 5 + (os.getpid() * 7 + time.monotonic_ns() // 1_000_000) % 90


# ----------------------------------------------------------------------------- report


def table(help_results: list[dict], node_results: list[dict]) -> list[str]:
    """The printed summary lines."""
    lines = []
    if help_results:
        lines.append(f'--help, median of the runs, target < {HELP_TARGET_S:g} s:')
        lines.append(f'  {"console script":<20} {"wall [s]":>9} {"min [s]":>8} {"cpu [s]":>8}  verdict')
        for r in help_results:
            if not r['installed'] or r['median_s'] is None:
                lines.append(f'  {r["name"]:<20} {"-":>9} {"-":>8} {"-":>8}  MISSED ({r["problem"]})')
                continue
            verdict = 'OK' if r['meets_target'] else 'MISSED'
            note = f' ({r["problem"]})' if r['problem'] else ''
            lines.append(
                f'  {r["name"]:<20} {r["median_s"]:9.3f} {r["min_s"]:8.3f} {r["cpu_median_s"]:8.3f}  {verdict}{note}'
            )
    if node_results:
        lines.append(
            f'nodes, seconds from the process start (match: it can receive its inputs); target: its first output '
            f'from the inputs < {NODE_TARGET_S:g} s after the match:'
        )
        lines.append(f'  {"node":<14} {"match":>6} {"any out":>8} {"from inputs":>11} {"after match":>11}  verdict')
        for r in node_results:
            if not r['ok']:
                lines.append(f'  {r["name"]:<14} MISSED ({r["problem"]})')
                continue

            def f(key, r=r):
                return f'{r[key]:.3f}' if r.get(key) is not None else '-'

            verdict = 'OK' if r['meets_target'] else 'MISSED'
            lines.append(
                f'  {r["name"]:<14} {f("match_s"):>6} {f("first_any_s"):>8} {f("first_s"):>11} '
                f'{f("after_match_s"):>11}  {verdict}'
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--runs', type=int, default=HELP_RUNS, help=f'runs of each --help (default {HELP_RUNS})')
    p.add_argument('--only', nargs='+', default=None, metavar='NAME', help='only these console scripts / nodes')
    p.add_argument('--no-help', action='store_true', help='skip the --help timings')
    p.add_argument('--no-nodes', action='store_true', help='skip the node start-up timings')
    p.add_argument('--domain', type=int, default=None, help='ROS domain id of the node runs (default: a fresh one)')
    p.add_argument('--timeout', type=float, default=30.0, help='bound on one node run [s] (default 30)')
    p.add_argument('--out', type=Path, default=OUT, help=f'result file (default {OUT.relative_to(ROOT)})')
    args = p.parse_args(argv)
    if args.runs < 1:
        p.error('--runs must be >= 1')

    def chosen(name: str) -> bool:
        return args.only is None or name in args.only

    help_results = [] if args.no_help else [time_help(n, args.runs) for n, _ in console_scripts() if chosen(n)]
    domain = fresh_domain() if args.domain is None else args.domain
    node_results = [] if args.no_nodes else [time_node(c, domain, args.timeout) for c in NODE_CASES if chosen(c.name)]
    results = help_results + node_results
    load = [round(x, 2) for x in os.getloadavg()]
    summary = {
        'help_target_s': HELP_TARGET_S,
        'node_target_s': NODE_TARGET_S,
        'load_average': load,
        'cpu_count': os.cpu_count(),
        'help': help_results,
        'nodes': node_results,
        'meets_target': bool(results) and all(r['meets_target'] for r in results),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=2) + '\n')
    for line in table(help_results, node_results):
        print(line)
    print(f'load average {load[0]:g} {load[1]:g} {load[2]:g} on {os.cpu_count()} cores; wrote {args.out}')
    # The bench fails when its machinery does (a --help that starts something, a node with no output), not
    # when a target is missed: that is reported.
    return 0 if all(r['ok'] for r in results) else 1


if __name__ == '__main__':
    sys.exit(main())
