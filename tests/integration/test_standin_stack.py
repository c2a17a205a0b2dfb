"""A user's own stack drives the installed nodes: two vehicles, namespaces, remapping, sim time, ordinary jitter.

``standin_stack.py`` (beside this file) is a localization / IMU / driver-input stack written from README's topic
contract only (it imports nothing from this project). It publishes /clock and, for /ego and /ego2, odometry, IMU
and the brake pedal at 100 Hz with the jitter of a Python publisher (+-5 ms, a 30-40 ms stall about twice a second
per stream; seeded). road_map_node, safety_node and ebd_node run per vehicle as separate processes, the installed
executables with the shipped parameter files, ``__ns`` and ``use_sim_time``; /ego2's odometry and IMU are remapped
(the stand-in publishes ``localization/kinematic_state`` and ``sensing/imu/imu_data``). A monitor in this process
records /diagnostics, the corrections and the EBD's commands; it starts the drive (a latched message the stand-in
waits for) once every node reports OK with the vehicles parked. Sim time runs at half real time (``RTF``).

The scenario on the built-in U-turn (25 m radius, turn limit 11.5 m/s): /ego accelerates to 9 m/s and from
s = 58 m (2 m before the arc) the driver brakes with 3 kN into the turn to a stop, where the pedal stays pressed
(the friction cone allows far more: no release is justified); /ego2 accelerates to 8 m/s (0.7 of the limit) and
drives into the turn without braking (no intervention needed).
"""

from __future__ import annotations

import ast
import json
import math
import os
import shutil
import signal
import subprocess
import sys
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from rostest_util import fresh_domain_id, spin_until

HERE = Path(__file__).resolve().parent
STANDIN = HERE / 'standin_stack.py'
sys.path.insert(0, str(HERE))
import standin_stack  # noqa: E402  (its speed profile, to know each vehicle's state at a stamp)

pytestmark = [pytest.mark.multiprocess, pytest.mark.ros, pytest.mark.slow]

NAMESPACES = ('/ego', '/ego2')
#: /ego2's inputs under the names a localization / sensing stack of its own publishes (relative: under /ego2)
REMAPS = {'/ego': {}, '/ego2': {'odom': 'localization/kinematic_state', 'imu': 'sensing/imu/imu_data'}}
NODES = ('road_map_node', 'safety_node', 'ebd_node')
PARAM_FILES = {'road_map_node': 'road_map_node.yaml', 'safety_node': 'safety_node.yaml', 'ebd_node': 'ebd.yaml'}
BRAKE = -3000.0  # [N] the driver's force into the turn
ARC_START = 60.0  # [m] the U-turn's arc starts after its 60 m straight
VEHICLES = {
    '/ego': {'s0': 44.5, 'v': 9.0, 'accel': 3.0, 'brake': BRAKE, 'brake_at': 58.0},
    '/ego2': {'s0': 44.5, 'v': 8.0, 'accel': 3.0},
}
DURATION = 8.5  # [s] of sim time from the start: /ego stops at 7.5 s (s = 78 m), /ego2 is 40 m into the arc
#: sim seconds per wall second. The jitter is seeded in sim time; what the load of the machine adds is the nodes'
#: own processing delay, in sim time that delay times RTF: at 1.0 and load 8 on two cores the planner answered
#: 0.25 s of sim time late once (correction_timeout 0.2 s: stale); half real time halves that. Not lower: safety_node's
#: wall-clock heartbeat (1 s without a cycle is an ERROR) then has fewer planner periods of margin.
RTF = 0.5
#: [s] the EBD brakes with the latest pedal it has received when an IMU sample arrives: stamped up to the pedal
#: stream's largest gap (55 ms) and its delivery before the sample, or after it when the EBD serves its queue of
#: pedal messages first; at the driver's step onto the pedal the command follows either side of the step
PEDAL_LAG = 0.1
SEED = 17
#: the last statuses of every name must be OK before the start (with a name shared by both vehicles, as in the
#: legacy scheme, 10 in a row cover both)
SETTLE_OK = 10
#: the analysed window ends this long before the stand-in's last /clock: once /clock stops, safety_node's
#: wall-clock heartbeat rightly reports it, stamped at the last sim time it saw
END_MARGIN = 0.1  # [s]
#: the driver's brake always passes through the EBD: 1 N as in tests/nodes/test_ebd_node.py (OSQP 1e-9, rounding)
FORCE_TOL = 1.0  # [N]
#: "no release": a correction above this would release the driver's brake (1 N: the replay check's tolerance)
RELEASE_TOL = 1.0  # [N]
STARTUP_TIMEOUT = 120.0  # [s] wall: 7 cold processes on a loaded two-core machine
QOS_DEPTH = 5000  # the monitor's readers keep everything (DDS fills them off the Python thread)


def _shipped_config(name: str) -> Path:
    """A parameter file as nonplanar_safety ships it (installed to share/nonplanar_safety/config)."""
    import nonplanar_safety

    return Path(nonplanar_safety.__file__).resolve().parents[1] / 'config' / name


@dataclass(frozen=True)
class Status:
    stamp: float  # [s] of sim time (the array's header stamp)
    name: str
    hardware_id: str
    level: int
    message: str
    imu_age: float  # [s] ebd_node: the array's stamp minus the IMU stamp it answers (nan otherwise)


@dataclass
class Run:
    report: dict
    statuses: list  # Status in the analysed window
    corrections: dict  # ns -> list of (stamp [s], f1_minus_b, b_nominal)
    commands: dict  # ns -> list of (stamp [s], torque (4,))
    profiles: dict  # ns -> standin_stack.Profile
    logs: str

    def state(self, ns: str, stamp: float):
        """(s, v, a, B) of vehicle ``ns`` at sim time ``stamp``."""
        return self.profiles[ns].at(stamp - self.report['t_go'])


def _stop(proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    """SIGINT, wait (bounded), then SIGKILL."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)


def _tails(logs: dict, n: int = 15) -> str:
    tails = {k: p.read_text(errors='replace').splitlines()[-n:] for k, p in logs.items()}
    return '\n'.join(f'--- {k}:\n' + '\n'.join(lines) for k, lines in tails.items())


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Empty

    from nonplanar_msgs_py import BrakeCorrection, WheelBrakeCommand

    tmp = tmp_path_factory.mktemp('standin')
    domain = int(os.environ.get('ROS_DOMAIN_ID') or fresh_domain_id())
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    deep = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QOS_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    latched = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    statuses, corrections, commands = [], {ns: [] for ns in NAMESPACES}, {ns: [] for ns in NAMESPACES}
    recent = {}  # status name -> its last SETTLE_OK (level, message)

    def on_diag(msg):
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            age = stamp - int(values['imu_stamp_ns']) * 1e-9 if 'imu_stamp_ns' in values else math.nan
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            statuses.append(Status(stamp, st.name, st.hardware_id, level, st.message, age))
            recent.setdefault(st.name, deque(maxlen=SETTLE_OK)).append((level, st.message))

    def on_correction(ns, msg):
        c = BrakeCorrection.from_msg(msg)
        corrections[ns].append((c.stamp_ns * 1e-9, c.f1_minus_b, c.b_nominal))

    def on_command(ns, msg):
        c = WheelBrakeCommand.from_msg(msg)
        commands[ns].append((c.stamp_ns * 1e-9, np.asarray(c.torque, float)))

    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('standin_monitor', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, deep)
    for ns in NAMESPACES:
        for topic, callback in (('safety/brake_correction', on_correction), ('ebd/brake_command', on_command)):
            node.create_subscription(JointState, f'{ns}/{topic}', lambda m, ns=ns, cb=callback: cb(ns, m), deep)
    start_pub = node.create_publisher(Empty, standin_stack.START_TOPIC, latched)

    procs, logs = {}, {}

    def start(key, cmd):
        logs[key] = tmp / f'{key.strip("/").replace("/", "_")}.log'
        with open(logs[key], 'w') as out:
            procs[key] = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)

    def alive(standin_too=False):
        dead = {k: p.returncode for k, p in procs.items() if (standin_too or k != 'standin') and p.poll() is not None}
        assert not dead, f'processes ended: {dead}\n{_tails(logs)}'

    try:
        for ns in NAMESPACES:
            for exe in NODES:
                remap = [a for k, v in REMAPS[ns].items() for a in ('-r', f'{k}:={v}')]
                args = ['-r', f'__ns:={ns}', *remap, '-p', 'use_sim_time:=true']
                path = shutil.which(exe, path=env['PATH'])
                assert path, f'{exe} is not on PATH (source ros2_ws/install/setup.bash)'
                config = str(_shipped_config(PARAM_FILES[exe]))
                start(f'{ns}/{exe}', [path, '--ros-args', *args, '--params-file', config])
        vehicles = []
        for ns, kw in VEHICLES.items():
            topics = {'odom': REMAPS[ns].get('odom', 'odom'), 'imu': REMAPS[ns].get('imu', 'imu')}
            vehicles += ['--vehicle', ':'.join([ns, *(f'{k}={v}' for k, v in {**kw, **topics}.items())])]
        options = ['--duration', str(DURATION), '--seed', str(SEED), '--rtf', str(RTF)]
        options += ['--wait-timeout', str(STARTUP_TIMEOUT + 30.0)]  # this test gives up first, with its reason
        start('standin', [sys.executable, str(STANDIN), *vehicles, *options])

        def settled():
            alive(standin_too=True)
            kinds = {n for n in NODES if any(name.split(': ')[0].endswith(n) for name in recent)}
            return (
                kinds == set(NODES)
                and all(len(v) == SETTLE_OK and not any(level for level, _m in v) for v in recent.values())
                and all(corrections[ns] and commands[ns] for ns in NAMESPACES)
            )

        ok = spin_until(executor, settled, STARTUP_TIMEOUT, step_s=0.01)
        assert ok, (
            'the graphs did not all report OK with the vehicles parked:\n'
            + '\n'.join(f'{n}: {len(v)} recent, last level {v[-1][0]}: {v[-1][1]}' for n, v in sorted(recent.items()))
            + '\n'
            + _tails(logs)
        )
        start_pub.publish(Empty())
        standin = procs['standin']
        done = spin_until(executor, lambda: standin.poll() is not None or alive(), DURATION / RTF * 5 + 60, step_s=0.01)
        assert done and standin.returncode == 0, f'stand-in: exit {standin.returncode}\n{_tails(logs)}'
        lines = [ln for ln in logs['standin'].read_text().splitlines() if ln.startswith('{')]
        report = json.loads(lines[-1])
    finally:
        for key in ['standin', *(k for k in procs if k != 'standin')]:
            if key in procs:
                _stop(procs[key])
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    t0, t1 = report['t_go'], report['t_end'] - END_MARGIN
    window = [s for s in statuses if t0 <= s.stamp <= t1]
    yield Run(
        report=report,
        statuses=window,
        corrections={ns: [c for c in v if t0 <= c[0] <= t1] for ns, v in corrections.items()},
        commands={ns: [c for c in v if t0 <= c[0] <= t1] for ns, v in commands.items()},
        profiles={
            ns: standin_stack.Profile(standin_stack.VehicleSpec(ns, **kw), standin_stack.DEFAULT_MASS, DURATION)
            for ns, kw in VEHICLES.items()
        },
        logs=_tails(logs),
    )


def test_no_error_and_no_stale_input_at_ordinary_jitter(run):
    """Every status of the six nodes over the drive: no ERROR, and no WARN that an input is stale, with the
    stand-in's 100 Hz streams stalling 30-40 ms about twice a second (the shipped timeouts: several periods plus
    that jitter)."""
    assert len(run.statuses) > 100, run.logs  # the monitor heard the drive (ebd_node alone reports at 100 Hz)
    errors = [s for s in run.statuses if s.level >= 2]
    stale = [s for s in run.statuses if s.level == 1 and 'stale' in s.message]
    gaps = {ns: v['max_imu_gap_s'] for ns, v in run.report['vehicles'].items()}
    ages = [s.imu_age for s in run.statuses if not math.isnan(s.imu_age)]
    gap = {ns: max(np.diff([c[0] for c in v]), default=math.nan) for ns, v in run.corrections.items()}
    figures = (
        f'largest IMU stamp gap {gaps}, largest IMU age at the EBD {max(ages, default=math.nan):.3f} s, largest gap '
        f'between corrections {gap}, stand-in stalls {run.report["stalls"]} '
        f'(longest {run.report["longest_stall_s"]:.2f} s of wall time)'
    )
    print(f'\nstand-in: {figures}; hiccups {[v["hiccups"] for v in run.report["vehicles"].values()]}')
    assert not errors, f'{len(errors)} ERROR statuses ({figures}), e.g. ' + '; '.join(
        sorted({f'{s.name}: {s.message}' for s in errors})[:5]
    )
    assert not stale, f'{len(stale)} stale-input WARNs ({figures}), e.g. ' + '; '.join(
        sorted({f'{s.name}: {s.message}' for s in stale})[:5]
    )
    # the jitter was there: each IMU stream had stalls and gaps of 40-55 ms (10 ms period + a stall + jitter)
    assert all(0.040 <= g <= 0.060 for g in gaps.values()), gaps


def test_each_instance_reports_under_its_own_name_and_hardware_id(run):
    """Status names carry the node's fully qualified name ('/ego/safety_node: planner') and hardware_id defaults to
    '<hostname>:<namespace>': the two vehicles' streams on the shared /diagnostics can be told apart."""
    names = {s.name for s in run.statuses}
    for ns in NAMESPACES:
        for exe in NODES:
            assert any(n.startswith(f'{ns}/{exe}: ') for n in names), (ns, exe, sorted(names))
    assert all(n.split(': ')[0].rsplit('/', 1)[0] in NAMESPACES for n in names), sorted(names)
    hw = {ns: {s.hardware_id for s in run.statuses if s.name.startswith(f'{ns}/')} for ns in NAMESPACES}
    for ns, ids in hw.items():
        assert ids and all(i.endswith(f':{ns}') for i in ids), (ns, ids)
    assert not hw['/ego'] & hw['/ego2'], hw


def test_the_driver_braking_into_the_turn_is_never_released(run):
    """/ego: 3 kN of driver braking from 9 m/s into the turn, to a stop: far inside the friction cone, so the
    correction never releases the brake (F1 - B <= +1 N) with the shipped brake_release (friction_limit)."""
    cors = run.corrections['/ego']
    states = [run.state('/ego', t) for t, *_ in cors]
    braking_in_turn = [c for c, (s, v, _a, b) in zip(cors, states, strict=True) if b < 0 and s >= ARC_START and v > 0]
    at_rest = [c for c, (_s, v, _a, b) in zip(cors, states, strict=True) if b < 0 and v == 0.0]
    # coverage, not a rate: the planner answered while braking in the turn and at rest with the pedal pressed
    assert len(braking_in_turn) >= 10 and len(at_rest) >= 5, (len(braking_in_turn), len(at_rest), run.logs)
    for _t, _c, b_nominal in braking_in_turn + at_rest:
        assert b_nominal == pytest.approx(BRAKE, abs=FORCE_TOL)  # the planner planned with the driver's force
    worst = max(cors, key=lambda c: c[1])
    assert worst[1] <= RELEASE_TOL, f'brake release of {worst[1]:.1f} N at t = {worst[0]:.3f} s'
    # no braking needed before the driver brakes either (9 m/s on the straight, 0.8 of the turn's limit)
    before = [c for c, st in zip(cors, states, strict=True) if st[3] == 0.0]
    assert before and max(abs(c[1]) for c in before) <= RELEASE_TOL, before[:5]


def test_no_intervention_below_the_limit(run):
    """/ego2 at 8 m/s (0.7 of the turn's 11.5 m/s limit) without braking: no correction at all (|F1 - B| <= 1 N),
    in the turn too."""
    cors = run.corrections['/ego2']
    in_turn = [c for c in cors if run.state('/ego2', c[0])[0] >= ARC_START]
    assert len(in_turn) >= 10, (len(in_turn), run.logs)
    worst = max(cors, key=lambda c: abs(c[1]))
    assert abs(worst[1]) <= RELEASE_TOL and all(c[2] == 0.0 for c in cors), worst


def test_the_ebd_commands_every_imu_sample_and_passes_the_drivers_brake(run):
    """Each EBD answers the IMU samples with a command stamped like the sample; the driver's brake passes through,
    never reduced, plus at most the wheels' spin inertia (ebd/allocation.py: T = |F| r + I_w a / r per wheel at the
    planned deceleration); /ego2 (no braking) gets zero torque."""
    ebd = yaml.safe_load(_shipped_config('ebd.yaml').read_text())['/**/ebd_node']['ros__parameters']['ebd']
    r, inertia = ebd['rolling_radius'], ebd['wheel_inertia']
    spin = 4 * inertia * abs(BRAKE / standin_stack.DEFAULT_MASS) / r**2  # [N] of force: 4 I_w a / r^2
    for ns in NAMESPACES:
        imu = run.report['vehicles'][ns]['messages']['imu']
        cmds = run.commands[ns]
        # reliable delivery; 10 % for the window's ends (END_MARGIN) and a loaded machine's writer history
        assert len(cmds) >= 0.9 * imu, (ns, len(cmds), imu)
    for t, torque in run.commands['/ego']:
        force = torque.sum() / r
        drivers = {run.state('/ego', t + dt)[3] for dt in (-PEDAL_LAG, 0.0, PEDAL_LAG)}  # B then, or across the step
        assert any(-b - FORCE_TOL <= force <= -b + spin + FORCE_TOL for b in drivers), (t, drivers, force)
    assert max(float(tq.max()) for _t, tq in run.commands['/ego2']) <= FORCE_TOL * r  # 1 N of force


def test_the_standin_imports_nothing_from_this_project():
    """The stand-in is what a user's own stack would be: rclpy, message packages, numpy and the standard library."""
    allowed = {'rclpy', 'numpy', 'builtin_interfaces', 'nav_msgs', 'rosgraph_msgs', 'sensor_msgs', 'std_msgs'}
    tree = ast.parse(STANDIN.read_text())
    roots = {a.name.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    roots |= {n.module.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 0}
    assert roots - allowed <= set(sys.stdlib_module_names) | {'__future__'}, sorted(roots - allowed)
