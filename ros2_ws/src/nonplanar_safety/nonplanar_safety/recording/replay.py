"""nonplanar-replay: replay a recorded bag for regression.

``nonplanar-replay BAG --check``: runs the safety core and the EBD core directly on the recorded
inputs and compares the recomputed outputs with the recorded ones:

* safety correction: for every planning cycle the bag holds (the ``<namespace>/safety_node: planner``
  diagnostic names the odometry and road-patch stamps and the B it used), re-plan from exactly
  those recorded messages and compare F1 - B with the recorded ``safety/brake_correction``. The
  re-plan has no wall-clock solver time limit (under CPU load a cut-short solve would report a
  fallback as a mismatch); cycles the node itself ended in a fallback (diagnostic value ``fallback``
  other than ``none``, or status ``time_limit`` / ``solver_failed`` in bags without it) are skipped
  and counted: that outcome depends on the machine and on the previous cycle's plan, not only on the
  recorded inputs (:func:`used_fallback`);
* per-wheel command: re-run the EBD over the recorded IMU samples, in the order the node
  processed them (``<namespace>/ebd_node: allocation`` diagnostics name the IMU stamp, target force and
  speed used), and compare the torques with the recorded ``ebd/brake_command``. The node's
  gyro-derivative filter state is not in the bag, so the recomputation starts it fresh at the
  first checked cycle: the cycles within :data:`SETTLE_TIME_CONSTANTS` filter time constants
  of it (20 at 100 Hz with the shipped 0.04 s) are compared and reported apart (their max
  error, how many beyond tolerance), not counted as mismatches.

The cycles' statuses are found by name: the node's fully qualified name under ``--namespace``
(``/ego/safety_node: planner``, what the nodes publish; the statuses another namespace's nodes publish on the
same ``/diagnostics`` are not this namespace's cycles), or the bare name of bags recorded before the nodes
qualified it (``safety_node: planner``; the golden bags hold these) (:func:`status_names`).

Bags that do not hold the whole run (a recorder started after the graph, a recording cut short):
a cycle whose odometry, road patch or IMU sample is older than the bag's first message of that
topic, or whose output predates the first recorded one, is skipped and counted (``before
start``); one whose input or output lies past the last recorded message of that topic is skipped
and counted (``after end``); the check starts at the first cycle whose inputs are all in the bag.
An input missing between a topic's first and last recorded message is an error naming the topic
and the stamp; a missing output there is counted (``not recorded``: a message the recorder lost).
A file without its footer (recorder killed with SIGKILL, file cut in the middle of a chunk) is
read up to its last complete record (:func:`.bag.read_unfinished`): the report says where the
file ends and the complete cycles are checked; a complete chunk failing its CRC is still exit 2.

The report is a table per output (safety correction, wheel torque): cycles checked, settling,
skipped before start / after end / as fallbacks / not recorded, max error, tolerance, verdict.
On a terminal a progress line goes to stderr every :data:`PROGRESS_EVERY` cycles.

Tolerances (``--force-tol``, ``--torque-tol``): 1 N on the correction, 0.5 N m on each wheel
torque. Both computations are deterministic, so an unchanged core reproduces the record to
within solver rounding (about 1e-3 N on the golden bags); the tolerance is what a code change may
move the output before the check fails.

Exit code 0 when everything is within tolerance, 1 with a report of the first mismatches
otherwise, 2 with one line on stderr for a bag that cannot be checked: no such file; a damaged
file (the summary or a chunk failing its CRC, a chunk that does not decompress, a message that
does not deserialize or decode: the line names the chunk's index and file offset, or the topic
and log time); a cycle whose input is missing inside the recording; nothing to check (no
planner/EBD cycle, e.g. a bag without the contract topics). Where checked topics hold no message,
the line lists them, and where the bag holds contract topics under another namespace it names
them and the ``--namespace`` to try.

``nonplanar-replay BAG [--rate R]`` (without ``--check``): republishes the recorded inputs
(odometry, IMU, pedal, road patch and /clock, exact bytes) into live nodes at R times the
recorded pace, e.g. to run a changed safety_node against a recorded drive (``use_sim_time``).

The node parameters come from the shipped parameter files (``--safety-params``, ``--ebd-params``
to use others); the road model of the safety node is read from its recorded diagnostics.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from .bag import BagError, bag_info, bag_state, contract_topic_name, describe_exception, read_contract, read_raw

__all__ = ['Mismatch', 'OutputCheck', 'CheckReport', 'check_bag', 'used_fallback', 'status_names', 'main']

REPLAYED_INPUTS = ('odom', 'imu', 'brake_pedal', 'road_patch', 'clock')
DEFAULT_FORCE_TOL = 1.0  # [N]
DEFAULT_TORQUE_TOL = 0.5  # [N m]
#: Planner statuses of a cycle that did not solve (the node then commands a fallback plan).
UNSOLVED_STATUSES = ('time_limit', 'solver_failed')
#: EBD cycles within this many gyro-derivative time constants of the first checked one are reported apart while the
#: recomputation's derivative filter settles (the node's filter state is not in the bag: the node may have run before
#: the recording started); their errors are shown, not counted as mismatches.
SETTLE_TIME_CONSTANTS = 5.0
#: Progress line on a terminal's stderr every this many cycles.
PROGRESS_EVERY = 200
#: (node name, status component) of the diagnostics that name the planning cycles and the EBD cycles.
PLANNER_STATUS = ('safety_node', 'planner')
EBD_STATUS = ('ebd_node', 'allocation')


@dataclass(frozen=True)
class Mismatch:
    what: str  #: 'correction' or 'wheel torque'
    stamp_ns: int
    recorded: float | list
    recomputed: float | list
    error: float


@dataclass(frozen=True)
class OutputCheck:
    """One checked output (safety correction or wheel torque): what was compared, skipped and how far off."""

    what: str
    unit: str
    tolerance: float
    checked: int = 0
    max_error: float = 0.0
    mismatches: int = 0
    #: cycles whose inputs or output predate the recording's first message of that topic
    before_start: int = 0
    #: cycles whose input or output is past the recording's last message of that topic (bag cut at the end)
    after_end: int = 0
    #: planning cycles the node ended in a fallback plan (:func:`used_fallback`)
    fallback: int = 0
    #: cycles inside the recording whose recorded output is missing (a message the recorder lost)
    not_recorded: int = 0
    #: cycles compared while the EBD derivative filter settles (:data:`SETTLE_TIME_CONSTANTS`), their max error
    #: and how many of them are beyond tolerance (reported, not counted as mismatches)
    settling: int = 0
    settling_max_error: float = 0.0
    settling_beyond: int = 0

    @property
    def skipped(self) -> int:
        return self.before_start + self.after_end + self.fallback + self.not_recorded


@dataclass(frozen=True)
class CheckReport:
    safety_cycles: int
    ebd_cycles: int
    max_correction_error: float
    max_torque_error: float
    mismatches: tuple[Mismatch, ...]
    #: Topics the check reads that hold no message in the bag.
    empty_topics: tuple[str, ...] = ()
    #: Planning cycles not re-run because the node used a fallback plan (:func:`used_fallback`).
    safety_skipped: int = 0
    #: Per output: checked, skipped (and why), max error, tolerance.
    safety: OutputCheck | None = None
    ebd: OutputCheck | None = None
    #: Where a bag without its footer ends ('' for a finalized bag).
    truncated: str = ''
    #: Contract topics with messages under another namespace than the one checked (wrong ``--namespace``).
    elsewhere: tuple[str, ...] = ()

    @property
    def nothing_checked(self) -> bool:
        return self.safety_cycles + self.ebd_cycles == 0

    @property
    def ok(self) -> bool:
        return not self.mismatches and not self.nothing_checked


def node_values(specs, params_file: str | Path, node_name: str) -> dict:
    """Parameter values a node would have from ``params_file`` (keys ``/**/name``, ``name`` or ``/**``)."""
    import yaml

    values = {s.name: s.default for s in specs}
    data = yaml.safe_load(Path(params_file).read_text()) or {}
    for key, section in data.items():
        if key.split('/')[-1] in (node_name, '**') and isinstance(section, dict):
            flat = _flatten(section.get('ros__parameters') or {})
            values.update({k: v for k, v in flat.items() if k in values})
    return values


def _flatten(d: dict, prefix: str = '') -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f'{prefix}{k}.'))
        else:
            out[f'{prefix}{k}'] = v
    return out


def used_fallback(values: dict) -> bool:
    """True when a recorded planner diagnostic (``/ego/safety_node: planner``, its values) says the cycle's command
    came from a fallback plan rather than a finished solve."""
    return values.get('fallback', 'none') != 'none' or values.get('status') in UNSOLVED_STATUSES


def status_names(namespace: str, node: str, component: str) -> tuple[str, str]:
    """The names status ``component`` of ``node`` under ``namespace`` has in a bag: ``'<ns>/<node>: <component>'``
    (the node's fully qualified name, what the nodes publish) and the bare legacy ``'<node>: <component>'``."""
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{ns}/{node}: {component}', f'{node}: {component}'


def _statuses(reports, names: tuple[str, ...]):
    for _, report in reports:
        for st in report.statuses:
            if st.name in names:
                yield report.stamp_ns, dict(st.values)


def _first_last(stamps) -> tuple[int, int] | None:
    return (min(stamps), max(stamps)) if stamps else None


def _outside(stamp: int, span: tuple[int, int] | None) -> str:
    """'before' / 'after' when ``stamp`` lies outside the recorded ``span`` of a topic (None: topic empty), else ''."""
    if span is None or stamp < span[0]:
        return 'before'
    return 'after' if stamp > span[1] else ''


def _elsewhere(topics: dict[str, int], keys, namespace: str) -> tuple[str, ...]:
    """Bag topics holding messages that are contract topics ``keys`` under another namespace than ``namespace``."""
    from nonplanar_msgs_py import topic

    found = []
    for key in keys:
        name = topic(key).name
        if name.startswith('/'):
            continue
        mine = contract_topic_name(key, namespace)
        found += [t for t, n in topics.items() if n and t != mine and t.endswith('/' + name)]
    return tuple(sorted(set(found)))


def namespaces_of(topics: tuple[str, ...]) -> tuple[str, ...]:
    """The namespaces of contract topic names (``/ego2/odom`` -> ``/ego2``; ``/odom`` -> ``/``)."""
    from nonplanar_msgs_py import TOPICS

    names = sorted((s.name for s in TOPICS.values() if not s.name.startswith('/')), key=len, reverse=True)
    out = set()
    for t in topics:
        rel = next((n for n in names if t.endswith('/' + n)), None)
        if rel is not None:
            out.add(t[: -len(rel) - 1] or '/')
    return tuple(sorted(out))


def check_bag(
    bag: str | Path,
    namespace: str = '/ego',
    safety_params: str | Path | None = None,
    ebd_params: str | Path | None = None,
    force_tol: float = DEFAULT_FORCE_TOL,
    torque_tol: float = DEFAULT_TORQUE_TOL,
    progress: Callable[[int, int], None] | None = None,
) -> CheckReport:
    """Recompute the recorded safety corrections and wheel commands (see the module docstring).

    ``progress(done, total)``: called every :data:`PROGRESS_EVERY` cycles and at the end.
    """
    # The cores, numpy and scipy are imported here, not at the top: `--help` and the republish mode do not use them.
    import numpy as np
    from scipy.spatial.transform import Rotation

    from nonplanar_msgs_py import (
        BrakeCorrection,
        DiagnosticReport,
        ImuSample,
        OdometryState,
        RoadPatch,
        WheelBrakeCommand,
        topic,
    )

    from ..adapters import codec_to_samples
    from ..ebd import ElectronicBrakeforceDistribution
    from ..nodes import ebd_config, safety_config
    from ..nodes.cycle_record import recorded_estimate
    from ..nodes.parameters import shipped_config, vehicle_param_specs
    from ..planner import BrakingPlanner
    from ..road import Localizer, PatchSurface
    from ..road.surface import GRAVITY

    codecs = {
        'odom': OdometryState,
        'imu': ImuSample,
        'road_patch': RoadPatch,
        'brake_correction': BrakeCorrection,
        'wheel_brake_command': WheelBrakeCommand,
        'diagnostics': DiagnosticReport,
    }
    state = bag_state(bag)
    names = {key: contract_topic_name(key, namespace) for key in codecs}
    namespaced = [key for key in codecs if not topic(key).name.startswith('/')]
    if not any(state.topics.get(names[key], 0) for key in namespaced):
        # none of the namespaced topics: nothing to re-run (say where the contract topics are instead)
        empty = tuple(names[key] for key in codecs if not state.topics.get(names[key], 0))
        return CheckReport(
            0, 0, 0.0, 0.0, (), empty, truncated=state.truncated, elsewhere=_elsewhere(state.topics, codecs, namespace)
        )
    data = read_contract(bag, codecs, namespace=namespace, allow_truncated=True)
    empty = tuple(names[key] for key in codecs if not data[key])
    odoms = {v.stamp_ns: v for _, v in data['odom']}
    patches = {v.stamp_ns: v for _, v in data['road_patch']}
    imus = {v.stamp_ns: v for _, v in data['imu']}
    corrections = {v.stamp_ns: v for _, v in data['brake_correction']}
    commands = {v.stamp_ns: v for _, v in data['wheel_brake_command']}
    spans = {key: _first_last(d) for key, d in (('odom', odoms), ('road_patch', patches), ('imu', imus))}
    spans.update(brake_correction=_first_last(corrections), wheel_brake_command=_first_last(commands))
    mismatches: list[Mismatch] = []
    planner_cycles = list(_statuses(data['diagnostics'], status_names(namespace, *PLANNER_STATUS)))
    ebd_cycles = list(_statuses(data['diagnostics'], status_names(namespace, *EBD_STATUS)))
    total, done = len(planner_cycles) + len(ebd_cycles), 0

    def tick() -> None:
        nonlocal done
        done += 1
        if progress is not None and (done % PROGRESS_EVERY == 0 or done == total):
            progress(done, total)

    def held(key: str, stamp: int, what: str) -> str:
        """'' when the bag holds ``key`` at ``stamp``, else 'before'/'after' the recording; BagError in its middle."""
        held_stamps = {'odom': odoms, 'road_patch': patches, 'imu': imus}[key]
        if stamp in held_stamps:
            return ''
        where = _outside(stamp, spans[key])
        if where:
            return where
        first, last = spans[key]
        raise BagError(
            f'{bag}: {what} used {names[key]} stamped {stamp} ns, which the bag does not hold although it records '
            f'that topic from {first} to {last} ns (a message lost by the recorder?)'
        )

    # ---------------------------------------------------------------- safety corrections
    safety_specs = safety_config.NODE_PARAMS + vehicle_param_specs()
    safety_file = safety_params or shipped_config('nonplanar_safety', 'safety_node.yaml')
    values = node_values(safety_specs, safety_file, 'safety_node')
    planners: dict[str, BrakingPlanner] = {}
    surfaces: dict[int, tuple] = {}
    safety = {'checked': 0, 'max_error': 0.0, 'mismatches': 0, 'fallback': 0}
    safety.update(before_start=0, after_end=0, not_recorded=0)
    for stamp, v in planner_cycles:
        tick()
        if 'odom_stamp_ns' not in v:
            continue
        try:
            odom_ns, patch_ns = int(v['odom_stamp_ns']), int(v['patch_stamp_ns'])
            cycle = f'planning cycle at {stamp} ns'
            outside = [held('odom', odom_ns, cycle), held('road_patch', patch_ns, cycle)]
            if stamp not in corrections:
                outside.append(_outside(stamp, spans['brake_correction']))
            if 'before' in outside:
                safety['before_start'] += 1
                continue
            if 'after' in outside:
                safety['after_end'] += 1
                continue
            if used_fallback(v):
                safety['fallback'] += 1
                continue
            if stamp not in corrections:
                safety['not_recorded'] += 1
                continue
            odom, patch = odoms[odom_ns], patches[patch_ns]
            model = v.get('road_model', values['road_model'])
            if model not in planners:
                cfg = safety_config.build_config({**values, 'road_model': model})
                settings = replace(cfg.settings, time_limit=None)  # no wall-clock limit: load-independent
                planners[model] = BrakingPlanner(
                    cfg.vehicle, cfg.stage_config, settings, model, cfg.margins, adherence=cfg.adherence
                )
            if patch.stamp_ns not in surfaces:
                surface = PatchSurface(codec_to_samples(patch))
                surfaces = {patch.stamp_ns: (surface, Localizer(surface, half_width=surface.half_width))}
            surface, localizer = surfaces[patch.stamp_ns]
            pose = localizer.update(odom.position, Rotation.from_quat(odom.orientation).as_matrix())
            v0 = float(np.hypot(odom.linear_velocity[0], odom.linear_velocity[1]))
            # the acceleration the node's prediction used (absent in a bag recorded before the node predicted)
            accel = float(v.get('accel_mps2', 0.0))
            B = float(v['b_nominal_N'])
            result = planners[model].plan(
                surface, pose.s, pose.y, pose.theta_s, v0, B, accel=accel, estimate=recorded_estimate(v)
            )
        except (KeyError, ValueError) as exc:  # a diagnostic without a value, or one the core rejects
            raise BagError(
                f'{bag}: planning cycle at {stamp} ns cannot be re-run ({describe_exception(exc)})'
            ) from None
        recorded = corrections[stamp].f1_minus_b
        err = abs(result.correction - recorded)
        safety['max_error'] = max(safety['max_error'], err)
        safety['checked'] += 1
        if err > force_tol:
            safety['mismatches'] += 1
            mismatches.append(Mismatch('correction', stamp, recorded, result.correction, err))

    # ---------------------------------------------------------------- per-wheel commands
    ebd_specs = ebd_config.NODE_PARAMS + vehicle_param_specs() + ebd_config.ebd_param_specs()
    values = node_values(ebd_specs, ebd_params or shipped_config('nonplanar_safety', 'ebd.yaml'), 'ebd_node')
    cfg = ebd_config.build_config(values)
    ebd = ElectronicBrakeforceDistribution(cfg.vehicle, cfg.ebd)
    counts = {'checked': 0, 'max_error': 0.0, 'mismatches': 0}
    counts.update(before_start=0, after_end=0, not_recorded=0)
    counts.update(settling=0, settling_max_error=0.0, settling_beyond=0)
    settle_until: float | None = None  # [ns] end of the settling window (recording started after the node)
    started = False
    for _, v in ebd_cycles:
        tick()
        if 'imu_stamp_ns' not in v:
            continue
        try:
            stamp = int(v['imu_stamp_ns'])
            static = v.get('source') == 'static'
            cycle = f'EBD cycle for IMU sample {stamp} ns'
            outside = [] if static else [held('imu', stamp, cycle)]
            if stamp not in commands:
                outside.append(_outside(stamp, spans['wheel_brake_command']))
            if not started and 'before' in outside:
                counts['before_start'] += 1
                continue
            if 'after' in outside or 'before' in outside:  # 'before' after the start: time went backwards
                counts['after_end'] += 1
                continue
            if stamp not in commands:
                counts['not_recorded'] += 1
                continue
            if not started:
                # The node's derivative filter state at this cycle is not in the bag (the node may have run before
                # the recording started): the recomputation starts it fresh and it settles within a few time
                # constants.
                started = True
                settle_until = stamp + SETTLE_TIME_CONSTANTS * cfg.ebd.gyro_derivative_time_constant * 1e9
            if static:
                ebd.estimator.reset()
                accel, gyro = np.array([0.0, 0.0, GRAVITY]), np.zeros(3)
            else:
                imu = imus[stamp]
                accel, gyro = imu.linear_acceleration, imu.angular_velocity
            out = ebd.step(
                stamp * 1e-9,
                accel,
                gyro,
                float(v['speed_mps']),
                float(v['target_N']),
                cfg.yaw_moment_target,
                lateral_speed=float(v['lateral_speed_mps']),
            )
        except (KeyError, ValueError) as exc:  # a diagnostic without a value, or one the core rejects
            raise BagError(
                f'{bag}: EBD cycle for IMU sample {v["imu_stamp_ns"]} cannot be re-run ({describe_exception(exc)})'
            ) from None
        recorded = commands[stamp].torque
        err = float(np.max(np.abs(out.allocation.torques - recorded)))
        if settle_until is not None and stamp < settle_until:
            counts['settling'] += 1
            counts['settling_max_error'] = max(counts['settling_max_error'], err)
            counts['settling_beyond'] += err > torque_tol
            continue
        counts['max_error'] = max(counts['max_error'], err)
        counts['checked'] += 1
        if err > torque_tol:
            counts['mismatches'] += 1
            recomputed = out.allocation.torques.round(2).tolist()
            mismatches.append(Mismatch('wheel torque', stamp, recorded.round(2).tolist(), recomputed, err))
    safety_check = OutputCheck('safety correction', 'N', force_tol, **safety)
    ebd_check = OutputCheck('wheel torque', 'N m', torque_tol, **counts)
    return CheckReport(
        safety_check.checked,
        ebd_check.checked + ebd_check.settling,
        safety_check.max_error,
        ebd_check.max_error,
        tuple(mismatches),
        empty,
        safety_check.fallback,
        safety=safety_check,
        ebd=ebd_check,
        truncated=state.truncated,
    )


def republish(bag: str | Path, rate: float, namespace: str = '/ego', wait_s: float = 5.0) -> int:
    """Republish the recorded inputs (exact bytes) at ``rate`` x the recorded pace; returns the count.

    Waits (at most ``wait_s`` of wall time) until every replayed topic has a subscriber, so that the
    first messages are not lost to discovery; topics nobody subscribes are published anyway.
    """
    import rclpy
    from rclpy.duration import Duration

    from nonplanar_msgs_py import TOPICS

    names = {contract_topic_name(k, namespace): k for k in REPLAYED_INPUTS}
    raw = read_raw(bag, names)
    stream = sorted((m.log_time_ns, name, m.data) for name, msgs in raw.items() for m in msgs)
    if not stream:
        raise BagError(f'{bag}: none of the replayed inputs {sorted(names)} is in the bag')
    rclpy.init()
    node = rclpy.create_node('replay')
    try:
        pubs = {n: node.create_publisher(TOPICS[k].msg_type, n, TOPICS[k].qos) for n, k in names.items()}
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and not all(p.get_subscription_count() > 0 for p in pubs.values()):
            time.sleep(0.01)  # discovery runs in the DDS threads; this only polls the match
        t0_bag, t0_wall = stream[0][0], time.monotonic()
        for log_ns, name, data in stream:
            delay = (log_ns - t0_bag) * 1e-9 / rate - (time.monotonic() - t0_wall)
            if delay > 0:
                time.sleep(delay)  # pacing a replay in wall time, as ros2 bag play does
            pubs[name].publish(data)
        for pub in pubs.values():  # reliable delivery of the tail before this process goes away
            pub.wait_for_all_acked(Duration(seconds=wait_s))
        return len(stream)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _fmt(x: float) -> str:
    return f'{x:.3g}'


def _print_report(report: CheckReport, force_tol: float, torque_tol: float, limit: int = 10) -> None:
    """The summary table (per output: checked, skipped and why, max error, tolerance, verdict) and the mismatches."""
    rows = [c for c in (report.safety, report.ebd) if c is not None]
    if report.truncated:
        print(f'truncated: {report.truncated}; checked the complete records')
    header = ('output', 'checked', 'settling', 'before start', 'after end', 'fallback', 'not recorded')
    header += ('max error', 'tolerance')
    table = [header + ('verdict',)]
    for c in rows:
        verdict = 'MISMATCH' if c.mismatches else ('OK' if c.checked else 'none checked')
        cells = (c.what, c.checked, c.settling, c.before_start, c.after_end, c.fallback, c.not_recorded)
        table.append((*map(str, cells), f'{_fmt(c.max_error)} {c.unit}', f'{c.tolerance:g} {c.unit}', verdict))
    widths = [max(len(row[i]) for row in table) for i in range(len(header) + 1)]
    for row in table:
        cells = (x.ljust(w) if i == 0 else x.rjust(w) for i, (x, w) in enumerate(zip(row, widths, strict=True)))
        print('  '.join(cells))
    for c in rows:
        if c.fallback:
            print(
                f'{c.what}: {c.fallback} skipped: fallback plans (the outcome depends on the machine and the last plan)'
            )
        if c.before_start:
            print(f'{c.what}: {c.before_start} cycles skipped before the first one whose inputs are all in the bag')
        if c.after_end:
            print(f'{c.what}: {c.after_end} cycles skipped after the end of the recording')
        if c.not_recorded:
            print(f'{c.what}: {c.not_recorded} cycles inside the recording whose output the bag does not hold')
        if c.settling:
            print(
                f'{c.what}: the first {c.settling} cycles compared ({SETTLE_TIME_CONSTANTS:g} gyro-derivative time '
                f'constants) start the EBD filter fresh (its state at the start is not in the bag): max error '
                f'{_fmt(c.settling_max_error)} {c.unit} there, {c.settling_beyond} beyond tolerance, not counted '
                'as mismatches'
            )
    if report.mismatches:
        n = len(report.mismatches)
        print(f'MISMATCH: {n} outputs beyond tolerance; first {min(limit, n)}:')
        for m in report.mismatches[:limit]:
            print(f'  t = {m.stamp_ns * 1e-9:9.3f} s  {m.what:12s} recorded {m.recorded}  recomputed {m.recomputed}')
    else:
        print('OK: the recomputed outputs match the recording')


def _progress_line(done: int, total: int) -> None:
    end = '\n' if done == total else ''
    print(f'\rnonplanar-replay: {done} of {total} cycles', end=end, file=sys.stderr, flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='nonplanar-replay', description=__doc__.split('\n\n')[0])
    p.add_argument('bag', help='bag folder or .mcap file')
    p.add_argument('--check', action='store_true', help='recompute the outputs with the cores and compare')
    p.add_argument('--rate', type=float, default=1.0, help='republish pace (without --check), > 0')
    p.add_argument('--namespace', default='/ego', help='namespace the bag was recorded in')
    p.add_argument('--wait', type=float, default=5.0, help='republish: wait this long [s] for subscribers')
    p.add_argument('--safety-params', default=None, help='safety_node parameter file (default: shipped)')
    p.add_argument('--ebd-params', default=None, help='ebd_node parameter file (default: shipped)')
    p.add_argument('--force-tol', type=float, default=DEFAULT_FORCE_TOL, help='[N]')
    p.add_argument('--torque-tol', type=float, default=DEFAULT_TORQUE_TOL, help='[N m]')
    args = p.parse_args(argv)
    if not args.rate > 0:
        p.error('--rate must be > 0')
    try:
        if not args.check:
            bag_info(args.bag)
            print(f'republished {republish(args.bag, args.rate, args.namespace, args.wait)} messages')
            return 0
        progress = _progress_line if sys.stderr.isatty() else None
        report = check_bag(
            args.bag, args.namespace, args.safety_params, args.ebd_params, args.force_tol, args.torque_tol, progress
        )
    except (BagError, OSError, ValueError) as exc:
        print(f'nonplanar-replay: {exc}', file=sys.stderr)
        return 2
    if report.nothing_checked:
        why = f'no messages on {", ".join(report.empty_topics)}' if report.empty_topics else 'no cycle with its inputs'
        hint = ''
        if report.elsewhere:
            tries = ' or '.join(f'--namespace {ns}' for ns in namespaces_of(report.elsewhere))
            hint = f': the bag holds {", ".join(report.elsewhere)}: try {tries}'
        cut = f' ({report.truncated})' if report.truncated else ''
        print(
            f'nonplanar-replay: {args.bag}: nothing to check: the bag holds no planner/EBD cycle '
            f'(namespace {args.namespace}; {why}){hint}{cut}',
            file=sys.stderr,
        )
        return 2
    _print_report(report, args.force_tol, args.torque_tol)
    return 0 if report.ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
