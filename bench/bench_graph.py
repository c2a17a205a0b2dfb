"""Benchmark of the full ROS graph in lockstep: real-time factor = sim time / wall time, in two layouts.

Both layouts run the same five nodes on a domain of their own (loopback only), from a fresh shell with the
overlay sourced: sim_node in lockstep for ``--seconds`` of sim time (``exit_on_done``), driver_node,
road_map_node, safety_node and ebd_node on sim time. They run one after the other in the same invocation,
``--repeat`` rounds (default 3) with the layouts alternating, and each layout reports its median run, so
their ratio is measured on the same machine state and one slow minute does not decide it:

* ``processes``: one process per node (the installed executables), the baseline;
* ``composed``: two ``graph_container`` processes, as ``nonplanar-launch --compose`` starts them: the lockstep
  loop (sim_node, driver_node, ebd_node) in one, on rclpy's EventsExecutor, the planner side (road_map_node,
  safety_node) in the other, on the SingleThreadedExecutor (``--executor single|events``: one executor for
  both, to separate the gain of composition from the executor's).

With the EBD in the graph the simulator also waits for its brake command every period
(``lockstep_wait_for_brake``), and with the planner for its correction every planner period
(``lockstep_correction_period``; ``--planner-outside-lockstep``: not). The wall
time is the simulator's own, from its first step to the end (discovery excluded), parsed from its final
log line. Target: >= 2x real time, with the graph doing its job: no loss of control, and
bench/graph_monitor.py (started beside the nodes) checks that the safety node publishes its correction
at 20 Hz of sim time to the end (no gap over 100 ms) and collects every diagnostic above OK. Writes
``out/bench/graph.json`` and prints two lines per layout.

    python bench/bench_graph.py [--layout both|processes|composed] [--seconds S] [--speed V] [--road NAME]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUP = ROOT / 'ros2_ws' / 'install' / 'setup.bash'
SIM_CONFIG = ROOT / 'ros2_ws/src/nonplanar_sim_bridge/config'
SAFETY_CONFIG = ROOT / 'ros2_ws/src/nonplanar_safety/config'
SAFETY_NODES = ROOT / 'ros2_ws/src/nonplanar_safety/nonplanar_safety/nodes'
TARGET = 2.0
_DONE = re.compile(
    r'duration reached at sim time ([0-9.]+) s after ([0-9.]+) s wall: real-time factor ([0-9.]+) '
    r'\((\d+) lockstep timeouts\)'
)


def _start(cmd: str, domain: int, log: Path) -> subprocess.Popen:
    env = {
        'HOME': os.environ.get('HOME', '/tmp'),
        'PATH': '/usr/local/bin:/usr/bin:/bin',
        'ROS_DOMAIN_ID': str(domain),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        # The project's Fast DDS profile (16 MiB shared memory for the road patches), as make and the launcher use.
        'FASTRTPS_DEFAULT_PROFILES_FILE': os.environ.get(
            'FASTRTPS_DEFAULT_PROFILES_FILE', str(ROOT / 'ros2_ws/src/nonplanar_msgs_py/config/fastdds_localhost.xml')
        ),
    }
    for key in ('RMW_FASTRTPS_PUBLICATION_MODE',):  # pass through experiments with the middleware
        if key in os.environ:
            env[key] = os.environ[key]
    fh = log.open('w')
    return subprocess.Popen(
        ['bash', '--norc', '--noprofile', '-c', f'source {SETUP} && exec {cmd}'],
        env=env,
        stdout=fh,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _reap(proc: subprocess.Popen, timeout: float) -> tuple[int | None, float]:
    """Wait for ``proc``; (exit code, CPU seconds user + system) or (None, 0) on timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, usage.ru_utime + usage.ru_stime
        time.sleep(0.01)
    return None, 0.0


def _stop(proc: subprocess.Popen) -> tuple[int | None, float]:
    """SIGINT, then (exit code, CPU seconds); kill after 15 s.

    ``os.kill``, not ``Popen.send_signal``: that polls first and so reaps a process that already exited (a
    node that failed at start-up), and ``_reap`` would then find no child and lose its CPU time and code.
    """
    if proc.returncode is None:
        os.kill(proc.pid, signal.SIGINT)  # an exited, unreaped child is a zombie: the signal is harmless
    rc, cpu = _reap(proc, 15.0)
    if rc is None:
        os.kill(proc.pid, signal.SIGKILL)
        rc, cpu = _reap(proc, 5.0)
    return rc, cpu


def _wait_for_line(log: Path, text: str, timeout_s: float) -> bool:
    """Poll ``log`` until it contains ``text`` (True) or ``timeout_s`` passes (False, and a note)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if log.is_file() and text in log.read_text():
            return True
        time.sleep(0.05)  # a file poll with a deadline, not a wait for the graph: the line is what we wait for
    print(f'bench_graph: no {text!r} in {log} within {timeout_s:g} s; starting anyway')
    return False


def _niceness(spec: list[str]) -> dict[str, int]:
    """Niceness per executable from ``NODE=N`` pairs (default: none, every node at 0)."""
    return {k: int(v) for k, v in (item.split('=', 1) for item in spec)}


def _planner_kept_rate(health: dict, have_safety: bool, sim_s: float) -> bool:
    """The safety node kept its 20 Hz of sim time to the end: no gap over 2 periods, last stamp at the end.

    The monitor may match after the simulator's first steps, so its first stamp, not t = 0, starts the count.
    """
    if not have_safety:
        return True
    gap, last = health.get('correction_max_gap_s'), health.get('correction_last_s')
    return gap is not None and last is not None and gap <= 0.1 + 1e-6 and last >= sim_s - 0.1


def _processes_layout(args) -> tuple[dict[str, str], str, bool]:
    """(commands of the nodes but the simulator, the simulator's command, wait for the EBD) of one process per
    node: demo_graph's nodes with the commands of ``nonplanar-launch --processes`` (launcher.process_arguments),
    less ``--without``, each under ``nice`` if ``--nice`` says so."""
    from nonplanar_bringup.graph import demo_graph
    from nonplanar_bringup.launcher import process_arguments

    sim = {'exit_on_done': True, 'lockstep_startup_timeout': 30.0}
    if args.planner_outside_lockstep:
        sim['lockstep_correction_period'] = 0.0
    specs = demo_graph(
        road=args.road,
        speed=args.speed,
        duration=args.seconds,
        safety='safety_node' not in args.without,
        overrides={'sim_node': sim},
    )
    specs = [spec for spec in specs if spec.name not in args.without]
    names = {spec.name for spec in specs}
    wait_for_brake = 'ebd_node' in names and not args.no_wait_for_brake
    nice = _niceness(args.nice)
    commands = {}
    for spec in specs:
        if spec.name == 'sim_node':
            # every other node subscribes odom: start once all are matched, so that none misses t = 0
            spec = spec.with_parameters(
                lockstep_start_subscribers=len(specs) - 1, lockstep_wait_for_brake=wait_for_brake
            )
        cmd = shlex.join([spec.executable, *process_arguments(spec)])
        commands[spec.name] = f'nice -n {nice[spec.name]} {cmd}' if nice.get(spec.name) else cmd
    return {k: v for k, v in commands.items() if k != 'sim_node'}, commands['sim_node'], wait_for_brake


def _composed_layout(args) -> tuple[dict[str, str], str, bool]:
    """The same graph in the graph_container processes of ``--compose`` (the simulator's container ends the run),
    each on its group's executor unless ``--executor`` names one for all."""
    from nonplanar_bringup.graph import GRAPH_NODES
    from nonplanar_bringup.launcher import composed_groups, container_arguments, graph_options

    options = graph_options(road=args.road, speed=args.speed, duration=args.seconds)
    commands = {}
    for group in composed_groups({spec.name for spec in GRAPH_NODES.values()}, args.executor):
        name = 'loop_container' if 'sim_node' in group.nodes else 'planner_container'
        commands[name] = shlex.join(['graph_container', *container_arguments(group, options)])
    # only the simulator declares these two (demo_graph put the planner in the lockstep)
    loop = commands.pop('loop_container') + ' --ros-args -p lockstep_startup_timeout:=30.0'
    if args.planner_outside_lockstep:
        loop += ' -p lockstep_correction_period:=0.0'
    return commands, loop, True


def run_layout(layout: str, args, out_dir: Path) -> dict | None:
    """Run the graph once in ``layout``; its result, or None (after printing why) if the simulator failed."""
    domain = args.domain if args.domain is not None else 5 + (os.getpid() * 7 + time.monotonic_ns() // 10**6) % 90
    logs = out_dir / f'graph_logs_{layout}'
    logs.mkdir(exist_ok=True)
    if layout == 'processes':
        others, sim_cmd, wait_for_brake = _processes_layout(args)
        sim_name, nodes = 'sim_node', ['sim_node', *others]
    else:
        others, sim_cmd, wait_for_brake = _composed_layout(args)
        sim_name = 'loop_container'
        nodes = ['sim_node', 'driver_node', 'ebd_node', 'road_map_node', 'safety_node']
    have_safety = 'safety_node' in nodes
    monitor_json = out_dir / f'graph_monitor_{layout}.json'
    monitor_json.unlink(missing_ok=True)
    monitor_cmd = f'python {ROOT / "bench" / "graph_monitor.py"} {monitor_json}'  # the overlay's python
    monitor = _start(monitor_cmd, domain, logs / 'monitor.log')
    procs = {name: _start(cmd, domain, logs / f'{name}.log') for name, cmd in others.items()}
    if have_safety:  # so that the health check sees the planner from the simulator's first step
        _wait_for_line(logs / 'monitor.log', 'monitor matched the safety correction', 30.0)
    wall0 = time.monotonic()
    sim = _start(sim_cmd, domain, logs / f'{sim_name}.log')
    sim_rc, sim_cpu = _reap(sim, 60.0 + 20.0 * args.seconds)
    if sim_rc is None:
        _stop(sim)
    total_wall = time.monotonic() - wall0
    stopped = {name: _stop(p) for name, p in procs.items()}
    _stop(monitor)
    health = json.loads(monitor_json.read_text()) if monitor_json.is_file() else {}
    sim_log = (logs / f'{sim_name}.log').read_text()
    m = _DONE.search(sim_log)
    if sim_rc != 0 or m is None:
        print(f'bench_graph: {sim_name} failed (rc {sim_rc}); see {logs / (sim_name + ".log")}:\n{sim_log[-2000:]}')
        return None
    sim_s, wall_s, rtf, timeouts = float(m.group(1)), float(m.group(2)), float(m.group(3)), int(m.group(4))
    events = re.findall(r'loss of control: (\w+) at t = ([0-9.]+) s', sim_log)
    healthy = _planner_kept_rate(health, have_safety, sim_s) and not events
    cpu = {sim_name: sim_cpu, **{name: c for name, (_, c) in stopped.items()}}
    return {
        'layout': layout,
        'nodes': nodes,
        'processes': list(cpu),
        'sim_seconds': sim_s,
        'wall_seconds': wall_s,
        'wall_seconds_with_startup': total_wall,
        'real_time_factor': rtf,
        'lockstep_timeouts': timeouts,
        'lockstep_wait_for_brake': wait_for_brake,
        'planner_in_lockstep': have_safety and not args.planner_outside_lockstep,
        'loss_of_control': [f'{k}@{t}s' for k, t in events],
        'exit_codes': {name: rc for name, (rc, _) in stopped.items()},
        'cpu_seconds_per_process': cpu,
        # the planner keeps its rate (20 Hz of sim time: gaps of 50 ms) while the loop runs faster than real time
        'safety_corrections': health.get('corrections'),
        'safety_correction_max_gap_s': health.get('correction_max_gap_s'),
        'diagnostics_above_ok': health.get('diagnostics_above_ok'),
        'diagnostics_examples': health.get('diagnostics_examples'),
        'first_braking_correction_s': health.get('first_braking_correction_s'),
        # the graph did its job: the planner kept its rate to the end and nothing lost control
        'healthy': healthy,
        'meets_target': rtf >= TARGET and healthy,
    }


def median_run(layout_runs: list[dict]) -> dict:
    """The run with the median real-time factor (the lower middle one of an even count), with every run's factor
    and health. The layout meets the target if that median does and no run lost control or the planner's rate."""
    ordered = sorted(layout_runs, key=lambda r: r['real_time_factor'])
    median = dict(ordered[(len(ordered) - 1) // 2])
    healthy = [r['healthy'] for r in layout_runs]
    median['runs_real_time_factor'] = [r['real_time_factor'] for r in layout_runs]
    median['all_runs_healthy'] = all(healthy)
    median['meets_target'] = median['real_time_factor'] >= TARGET and all(healthy)
    return median


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--layout', choices=('both', 'processes', 'composed'), default='both')
    parser.add_argument('--seconds', type=float, default=10.0, help='simulated seconds')
    parser.add_argument('--speed', type=float, default=20.0, help='initial speed [m/s]')
    parser.add_argument('--road', default='uturn')
    parser.add_argument('--domain', type=int, default=None, help='ROS_DOMAIN_ID (default: derived from the pid)')
    parser.add_argument(
        '--planner-outside-lockstep',
        action='store_true',
        help='the simulator does not wait for the safety correction (lockstep_correction_period 0)',
    )
    parser.add_argument(
        '--no-wait-for-brake',
        action='store_true',
        help='processes layout: do not wait for the EBD each period (it still brakes)',
    )
    parser.add_argument(
        '--without', nargs='*', default=[], help='processes layout: leave these nodes out (e.g. to profile)'
    )
    parser.add_argument(
        '--executor',
        choices=('events', 'single'),
        default=None,
        help="composed layout: every container's rclpy executor (default: each group's own, as "
        'nonplanar-launch --compose)',
    )
    parser.add_argument('--out', default=str(ROOT / 'out' / 'bench' / 'graph.json'))
    parser.add_argument(
        '--repeat',
        type=int,
        default=3,
        help='runs per layout, the layouts alternating; each layout reports its median run (the machine is noisy)',
    )
    parser.add_argument(
        '--nice',
        nargs='*',
        default=[],
        metavar='NODE=N',
        help='processes layout: niceness per node, an experiment (e.g. road_map_node=10 safety_node=10): lower '
        'priority for the 10-20 Hz nodes speeds the lockstep up but made the planner miss its rate here',
    )
    args = parser.parse_args(argv)
    if args.layout == 'composed' and (args.without or args.no_wait_for_brake or args.nice):
        parser.error('--without, --no-wait-for-brake and --nice apply to the processes layout only')
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    layouts = ('processes', 'composed') if args.layout == 'both' else (args.layout,)
    runs: dict[str, list[dict]] = {layout: [] for layout in layouts}
    for round_ in range(1, max(1, args.repeat) + 1):
        for layout in layouts:
            r = run_layout(layout, args, out.parent)
            if r is None:
                return 1
            runs[layout].append(r)
            gap = r['safety_correction_max_gap_s']
            print(
                f'[{layout} {round_}] safety corrections: {r["safety_corrections"]}, largest gap '
                f'{gap if gap is None else round(gap, 3)} s of sim time; diagnostics above OK: '
                f'{r["diagnostics_above_ok"]}'
            )
            print(
                f'[{layout} {round_}] graph lockstep in {len(r["processes"])} processes ({", ".join(r["processes"])}):'
                f' {r["sim_seconds"]:.1f} s sim in {r["wall_seconds"]:.2f} s wall = {r["real_time_factor"]:.2f}x '
                f'real time, {r["lockstep_timeouts"]} lockstep timeouts, CPU '
                f'{sum(r["cpu_seconds_per_process"].values()):.1f} s on {os.cpu_count()} cores'
            )
    results = {layout: median_run(layout_runs) for layout, layout_runs in runs.items()}
    for layout, r in results.items():
        print(
            f'[{layout}] median of {len(runs[layout])} runs: {r["real_time_factor"]:.2f}x real time (runs '
            f'{", ".join(f"{x:.2f}" for x in r["runs_real_time_factor"])}x; all healthy: {r["all_runs_healthy"]}); '
            f'target {TARGET:g}x -> {"OK" if r["meets_target"] else "MISSED"}'
        )
    summary = {
        'benchmark': 'graph_lockstep',
        'road': args.road,
        'initial_speed': args.speed,
        'target_real_time_factor': TARGET,
        'cpu_cores': os.cpu_count(),
        'python': platform.python_version(),
        'machine': platform.machine(),
        'niceness': _niceness(args.nice),
        'composed_executor': args.executor or 'per group (launcher.COMPOSED_GROUPS)',
        'layouts': results,
        'target_met_by': [name for name, r in results.items() if r['meets_target']],
    }
    if len(results) == 2:
        summary['composed_over_processes'] = round(
            results['composed']['real_time_factor'] / results['processes']['real_time_factor'], 2
        )
        print(f'composed / processes real-time factor: {summary["composed_over_processes"]:.2f}x ({out})')
    sim_json = out.parent / 'sim.json'  # bench_sim.py: the physics alone, for comparison
    if sim_json.is_file():
        try:
            summary['physics_only_real_time_factor'] = json.loads(sim_json.read_text())['uturn_20mps'][
                'real_time_factor_1khz'
            ]
        except (KeyError, ValueError):
            pass
    out.write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
