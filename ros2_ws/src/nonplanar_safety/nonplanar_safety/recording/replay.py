"""nonplanar-replay: replay a recorded bag for regression.

``nonplanar-replay BAG --check``: runs the safety core and the EBD core directly on the recorded
inputs and compares the recomputed outputs with the recorded ones:

* safety correction: for every planning cycle the bag holds (the ``safety_node: planner``
  diagnostic names the odometry and road-patch stamps and the B it used), re-plan from exactly
  those recorded messages and compare F1 - B with the recorded ``safety/brake_correction``. The
  re-plan has no wall-clock solver time limit (under CPU load a cut-short solve would report a
  fallback as a mismatch); cycles the node itself ended in a fallback (diagnostic value ``fallback``
  other than ``none``, or status ``time_limit`` / ``solver_failed`` in bags without it) are skipped
  and counted: that outcome depends on the machine and on the previous cycle's plan, not only on the
  recorded inputs (:func:`used_fallback`);
* per-wheel command: re-run the EBD over the recorded IMU samples, in the order the node
  processed them (``ebd_node: allocation`` diagnostics name the IMU stamp, target force and
  speed used), and compare the torques with the recorded ``ebd/brake_command``.

Tolerances (``--force-tol``, ``--torque-tol``): 1 N on the correction, 0.5 N m on each wheel
torque. Both computations are deterministic, so an unchanged core reproduces the record to
within solver rounding (about 1e-3 N on the golden bags); the tolerance is what a code change may
move the output before the check fails.

Exit code 0 when everything is within tolerance, 1 with a report of the first mismatches
otherwise, 2 with one line on stderr for a bag that cannot be checked: no such file; a damaged
file (the summary or a chunk failing its CRC, a chunk that does not decompress, a message that
does not deserialize or decode: the line names the chunk's index and file offset, or the topic
and log time); a cycle whose inputs the bag does not hold; nothing to check (no planner/EBD
cycle, e.g. a bag without the contract topics). Where checked topics hold no message (also a
bag read under another ``--namespace``), the line lists them.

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
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .bag import BagError, bag_info, contract_topic_name, describe_exception, read_contract, read_raw

__all__ = ['Mismatch', 'CheckReport', 'check_bag', 'used_fallback', 'main']

REPLAYED_INPUTS = ('odom', 'imu', 'brake_pedal', 'road_patch', 'clock')
DEFAULT_FORCE_TOL = 1.0  # [N]
DEFAULT_TORQUE_TOL = 0.5  # [N m]
#: Planner statuses of a cycle that did not solve (the node then commands a fallback plan).
UNSOLVED_STATUSES = ('time_limit', 'solver_failed')


@dataclass(frozen=True)
class Mismatch:
    what: str  #: 'correction' or 'wheel torque'
    stamp_ns: int
    recorded: float | list
    recomputed: float | list
    error: float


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
    """True when a recorded ``safety_node: planner`` diagnostic (its values) says the cycle's command came from
    a fallback plan rather than a finished solve."""
    return values.get('fallback', 'none') != 'none' or values.get('status') in UNSOLVED_STATUSES


def _statuses(reports, name: str):
    for _, report in reports:
        for st in report.statuses:
            if st.name == name:
                yield report.stamp_ns, dict(st.values)


def check_bag(
    bag: str | Path,
    namespace: str = '/ego',
    safety_params: str | Path | None = None,
    ebd_params: str | Path | None = None,
    force_tol: float = DEFAULT_FORCE_TOL,
    torque_tol: float = DEFAULT_TORQUE_TOL,
) -> CheckReport:
    """Recompute the recorded safety corrections and wheel commands (see the module docstring)."""
    from scipy.spatial.transform import Rotation

    from nonplanar_msgs_py import (
        BrakeCorrection,
        DiagnosticReport,
        ImuSample,
        OdometryState,
        RoadPatch,
        WheelBrakeCommand,
    )

    from ..ebd import ElectronicBrakeforceDistribution
    from ..nodes import ebd_node, safety_node
    from ..nodes.common import shipped_config, vehicle_param_specs
    from ..nodes.road_map_node import codec_to_samples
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
    data = read_contract(bag, codecs, namespace=namespace)
    empty = tuple(contract_topic_name(key, namespace) for key in codecs if not data[key])
    hint = f' (no messages on {", ".join(empty)}: recorded under another namespace than {namespace}?)' if empty else ''
    odoms = {v.stamp_ns: v for _, v in data['odom']}
    patches = {v.stamp_ns: v for _, v in data['road_patch']}
    imus = {v.stamp_ns: v for _, v in data['imu']}
    corrections = {v.stamp_ns: v for _, v in data['brake_correction']}
    commands = {v.stamp_ns: v for _, v in data['wheel_brake_command']}
    mismatches: list[Mismatch] = []

    # ---------------------------------------------------------------- safety corrections
    safety_specs = safety_node.NODE_PARAMS + vehicle_param_specs()
    safety_file = safety_params or shipped_config('nonplanar_safety', 'safety_node.yaml')
    values = node_values(safety_specs, safety_file, 'safety_node')
    planners: dict[str, BrakingPlanner] = {}
    surfaces: dict[int, tuple] = {}
    n_safety, n_skipped, max_corr = 0, 0, 0.0
    for stamp, v in _statuses(data['diagnostics'], 'safety_node: planner'):
        if 'odom_stamp_ns' not in v or stamp not in corrections:
            continue
        if used_fallback(v):
            n_skipped += 1
            continue
        try:
            odom, patch = odoms.get(int(v['odom_stamp_ns'])), patches.get(int(v['patch_stamp_ns']))
            if odom is None or patch is None:
                raise BagError(f'{bag}: planning cycle at {stamp} ns used inputs the bag does not hold{hint}')
            model = v.get('road_model', values['road_model'])
            if model not in planners:
                cfg = safety_node.build_config({**values, 'road_model': model})
                settings = replace(cfg.settings, time_limit=None)  # no wall-clock limit: load-independent
                planners[model] = BrakingPlanner(cfg.vehicle, cfg.stage_config, settings, model, cfg.margins)
            if patch.stamp_ns not in surfaces:
                surface = PatchSurface(codec_to_samples(patch))
                surfaces = {patch.stamp_ns: (surface, Localizer(surface, half_width=surface.half_width))}
            surface, localizer = surfaces[patch.stamp_ns]
            pose = localizer.update(odom.position, Rotation.from_quat(odom.orientation).as_matrix())
            v0 = float(np.hypot(odom.linear_velocity[0], odom.linear_velocity[1]))
            # the acceleration the node's prediction used (absent in a bag recorded before the node predicted)
            accel = float(v.get('accel_mps2', 0.0))
            B = float(v['b_nominal_N'])
            result = planners[model].plan(surface, pose.s, pose.y, pose.theta_s, v0, B, accel=accel)
        except (KeyError, ValueError) as exc:  # a diagnostic without a value, or one the core rejects
            raise BagError(
                f'{bag}: planning cycle at {stamp} ns cannot be re-run ({describe_exception(exc)})'
            ) from None
        recorded = corrections[stamp].f1_minus_b
        err = abs(result.correction - recorded)
        max_corr = max(max_corr, err)
        n_safety += 1
        if err > force_tol:
            mismatches.append(Mismatch('correction', stamp, recorded, result.correction, err))

    # ---------------------------------------------------------------- per-wheel commands
    ebd_specs = ebd_node.NODE_PARAMS + vehicle_param_specs() + ebd_node._ebd_specs()
    values = node_values(ebd_specs, ebd_params or shipped_config('nonplanar_safety', 'ebd.yaml'), 'ebd_node')
    cfg = ebd_node.build_config(values)
    ebd = ElectronicBrakeforceDistribution(cfg.vehicle, cfg.ebd)
    n_ebd, max_torque = 0, 0.0
    for _, v in _statuses(data['diagnostics'], 'ebd_node: allocation'):
        if 'imu_stamp_ns' not in v:
            continue
        try:
            stamp = int(v['imu_stamp_ns'])
            if v.get('source') == 'static':
                ebd.estimator.reset()
                accel, gyro = np.array([0.0, 0.0, GRAVITY]), np.zeros(3)
            else:
                imu = imus.get(stamp)
                if imu is None:
                    raise BagError(f'{bag}: EBD cycle used IMU sample {stamp} ns that the bag does not hold{hint}')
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
        if stamp not in commands:
            continue
        recorded = commands[stamp].torque
        err = float(np.max(np.abs(out.allocation.torques - recorded)))
        max_torque = max(max_torque, err)
        n_ebd += 1
        if err > torque_tol:
            recomputed = out.allocation.torques.round(2).tolist()
            mismatches.append(Mismatch('wheel torque', stamp, recorded.round(2).tolist(), recomputed, err))
    return CheckReport(n_safety, n_ebd, max_corr, max_torque, tuple(mismatches), empty, n_skipped)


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


def _print_report(report: CheckReport, force_tol: float, torque_tol: float, limit: int = 10) -> None:
    skipped = f'; {report.safety_skipped} skipped: fallback plans' if report.safety_skipped else ''
    print(
        f'safety cycles checked: {report.safety_cycles} (max |dF| = {report.max_correction_error:.3g} N, '
        f'tolerance {force_tol} N{skipped})'
    )
    print(
        f'EBD cycles checked:    {report.ebd_cycles} (max |dT| = {report.max_torque_error:.3g} N m, '
        f'tolerance {torque_tol} N m)'
    )
    if report.mismatches:
        n = len(report.mismatches)
        print(f'MISMATCH: {n} outputs beyond tolerance; first {min(limit, n)}:')
        for m in report.mismatches[:limit]:
            print(f'  t = {m.stamp_ns * 1e-9:9.3f} s  {m.what:12s} recorded {m.recorded}  recomputed {m.recomputed}')
    else:
        print('OK: the recomputed outputs match the recording')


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
        bag_info(args.bag)
        if not args.check:
            print(f'republished {republish(args.bag, args.rate, args.namespace, args.wait)} messages')
            return 0
        report = check_bag(
            args.bag, args.namespace, args.safety_params, args.ebd_params, args.force_tol, args.torque_tol
        )
    except (BagError, OSError, ValueError) as exc:
        print(f'nonplanar-replay: {exc}', file=sys.stderr)
        return 2
    if report.nothing_checked:
        why = f'no messages on {", ".join(report.empty_topics)}' if report.empty_topics else 'no cycle with its inputs'
        print(
            f'nonplanar-replay: {args.bag}: nothing to check: the bag holds no planner/EBD cycle '
            f'(namespace {args.namespace}; {why})',
            file=sys.stderr,
        )
        return 2
    _print_report(report, args.force_tol, args.torque_tol)
    return 0 if report.ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
