"""make demo: the paper's cases on the 30 % off-camber U-turn, as a ROS graph, recorded to MCAP.

Each case runs the closed-loop graph of :func:`.graph.demo_graph` (sim_node in lockstep, driver_node,
ebd_node, and with the safety system road_map_node + safety_node) in one process on one executor,
with an in-process :class:`~nonplanar_safety.recording.recorder.Recorder` writing every topic to
``out/demo/<case>.mcap``. The summary is computed from the recorded bag (the bag is the record):

1. ``delayed_driver``: no safety system; the driver brakes (full emergency braking, 8 m/s^2 demand,
   slip-controlled) after a 2.5 s delay: the perception-reaction time that road design uses
   (AASHTO's stopping-sight-distance value), not a value chosen to make the case fail or pass;
2. ``safety_nonplanar``: safety system with the nonplanar road model, no driver braking;
3. ``safety_planar``: the same with the planar road model (the paper's comparison);
4. ``delay_sweep_<d>s``: no safety system, the same driver with delays 0 to 2.5 s, showing from
   which delay the unassisted driver loses control;
5. the real-map cases (:func:`map_cases`), each on its own road, the maps shipped in this package's
   ``config/maps/`` with their licence notices, no driver braking: a route through a junction of CARLA's Town06
   entered at the approach road's posted limit, without (``town06_unassisted``) and with (``town06_safety``) the
   safety system; a route over a crest and through a junction of CARLA's Town07 at its posted limit, without the
   safety system (``town07_unassisted``), with it (``town07_safety``) and with its planar road model
   (``town07_planar``).

Writes ``out/demo/summary.json``, ``out/demo/trajectories.png`` (top view, :func:`plot_trajectories`),
``out/demo/speed_envelope.png`` (speed over s against the steady-state envelope, one panel per case and one
for the sweep, :func:`plot_speed_envelopes`) and prints a table. Cases on a road of their own have their own
figures, ``trajectories_<figures>.png`` and ``speed_envelope_<figures>.png`` (:attr:`DemoCase.figures`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from .graph import demo_graph
from .graph_runtime import InProcessGraph, use_localhost_dds

# numpy is imported by the functions that compute with it: `nonplanar-demo --help` does not wait for it.
if TYPE_CHECKING:
    import numpy as np

__all__ = [
    'DemoCase',
    'CASES',
    'MAP_CASE_NAMES',
    'TOWN06_MAP',
    'TOWN06_ROUTE',
    'TOWN06_SPEED',
    'TOWN07_MAP',
    'TOWN07_ROUTE',
    'TOWN07_SPEED',
    'TOWN07_DURATION',
    'map_cases',
    'shipped_map',
    'ENVELOPE_DS',
    'SWEEP_DELAYS',
    'SpeedEnvelopePanel',
    'SpeedTrace',
    'outcome_line',
    'plot_speed_envelopes',
    'plot_trajectories',
    'speed_envelope_figure',
    'speed_envelope_panels',
    'record_graph',
    'run_demo_case',
    'summarize_bag',
    'main',
]

#: Sim time [s] of a case without its own duration (the paper's cases), unless ``--duration`` says otherwise.
DEFAULT_DURATION = 12.0
#: The driver's emergency brake demand [m/s^2] and the reaction time of case 1 [s].
BRAKE_DECEL = 8.0
DELAYED_DRIVER_DELAY = 2.5
SWEEP_DELAYS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.25, 2.5)


@dataclass(frozen=True)
class DemoCase:
    """One case of the demo.

    ``road``, ``road_params``, ``speed`` [m/s] and ``duration`` [s of sim time]: the case's own road (a road
    name or file as ``--road`` takes it; ``road_params`` as the nodes' ``road_params``, ``'k=v'`` separated by
    spaces), initial speed and duration; None: the run's (``nonplanar-demo --road / --speed / --duration``).
    ``figures``: suffix of the figure files of a case on its own road ('': the run's figures).
    """

    name: str
    title: str
    safety: bool
    road_model: str = 'nonplanar'
    driver: dict = field(default_factory=dict)
    road: str | None = None
    road_params: str = ''
    speed: float | None = None
    duration: float | None = None
    figures: str = ''


def _braking_driver(delay: float) -> dict:
    return {'brake_profile': 'impulsive', 'brake_decel': BRAKE_DECEL, 'brake_delay': delay, 'brake_duration': 0.0}


CASES = (
    DemoCase(
        'delayed_driver',
        f'no safety system, driver brakes after {DELAYED_DRIVER_DELAY} s',
        False,
        driver=_braking_driver(DELAYED_DRIVER_DELAY),
    ),
    DemoCase('safety_nonplanar', 'safety system, nonplanar model, no driver braking', True),
    DemoCase('safety_planar', 'safety system, planar model, no driver braking', True, road_model='planar'),
)


def sweep_cases(delays=SWEEP_DELAYS) -> tuple[DemoCase, ...]:
    return tuple(
        DemoCase(
            f'delay_sweep_{d:.2f}s',
            f'no safety system, driver brakes after {d:.2f} s',
            False,
            driver=_braking_driver(d),
        )
        for d in delays
    )


#: The first real-map cases' map (file name in this package's ``config/maps/``): CARLA's Town06, CC-BY 4.0,
#: unmodified (``config/maps/README.md``). Its roads are flat (elevation records below 1e-6 m and 1e-7 in slope):
#: these cases show the safety system on a real map and a junction, not the nonplanar shape (the planar and
#: nonplanar models give the same envelope on the route, so it has no planar case; Town07 has one).
TOWN06_MAP = 'CARLA__Town06.xodr'
#: The route, as the nodes' ``road_params``: highway road 18 in its lane -3 (the leftmost lane driven along s),
#: junction 436's connecting road 445 and road 9: 161.5 m, a left turn of 87 degrees (44 of them in the junction)
#: on arcs of 39.3-39.7 m radius (reference line; 37.6-37.9 m at the lane centre) from s = 96 m to 155.5 m; the
#: connecting road ends at s = 126.1 m. The lane centre is 1.75 m left of the route's y = 0
#: (:meth:`~nonplanar_safety.road.Road.lane_center_y`).
TOWN06_ROUTE = 'road_id=18,445,9 lane=-3'
#: Initial speed [m/s]: road 18's posted limit (``road/type/speed max="65" unit="mph"``); the connecting road has
#: no speed record. The steady-state envelope (``nonplanar-envelope --road MAP --road-id 18,445,9 --lane -3``)
#: is 19.19 m/s at the lane centre in the turn: a driver who holds the limit into the junction leaves the lane.
TOWN06_SPEED = 65.0 * 0.44704
#: Sim time [s] of the real-map cases: the route's end is reached first (161.5 m at 16 m/s or more).
TOWN06_DURATION = 10.0
#: The Town06 cases' names, in run order.
TOWN06_CASE_NAMES = ('town06_unassisted', 'town06_safety')

#: The nonplanar real-map cases' map: CARLA's Town07 (rural, hilly), CC-BY 4.0, unmodified (``config/maps/``). No
#: public map with a compatible licence that this project found has superelevation on a route through a junction
#: (CARLA's towns have none; esmini's maps with a bank have no junction on it), so the nonplanar shape here is
#: elevation: grades of 8.7 % and crests.
TOWN07_MAP = 'CARLA__Town07.xodr'
#: The route, as the nodes' ``road_params``: road 21 (190.7 m; a left arc of 33 m radius, then up 7.2 m at 8.7 %
#: over a crest in a right arc of 32 m radius and down again), road 39 (16.6 m, left arcs of 18.3 and 22.4 m
#: radius: its elevation records go on down at 8.7 %, through a sag of 16 m radius, up at 8.7 % and over a crest of
#: 32 m radius at s = 200.4-203.1 m onto flat road 57; at 12 m/s the wheels carry 54 % of the car's weight on that
#: crest), road 57 (75.7 m, flat, a left arc of 17.8 m radius from s = 207.3 m), junction 566's connecting road 579
#: (s = 283-302 m) and road 58: 408 m in lane -1, 1.6 m right of the reference line.
TOWN07_ROUTE = 'road_id=21,39,57,579,58 lane=-1'
#: Initial speed [m/s]: road 21's posted limit (``road/type/speed max="35" unit="mph"``). Coasting (the driver does
#: not brake, the simulated car has no drive), the car climbs to the first crest at 8 m/s and reaches road 39's
#: crest at 14 m/s, where the nonplanar steady-state limit is 12.0 m/s and the planar one 15.4 m/s.
TOWN07_SPEED = 35.0 * 0.44704
#: Sim time [s] of the Town07 cases: past the junction's connecting road (s = 302 m at about 28 s).
TOWN07_DURATION = 30.0
#: The Town07 cases' names, in run order.
TOWN07_CASE_NAMES = ('town07_unassisted', 'town07_safety', 'town07_planar')
#: The real-map cases' names, in run order.
MAP_CASE_NAMES = TOWN06_CASE_NAMES + TOWN07_CASE_NAMES


def shipped_map(name: str) -> str:
    """Path of ``config/maps/<name>`` installed with this package.

    Raises:
        FileNotFoundError: the map is not installed (a workspace built before it was added: ``make setup``).
    """
    from ament_index_python.packages import get_package_share_directory

    path = Path(get_package_share_directory('nonplanar_bringup')) / 'config' / 'maps' / name
    if not path.is_file():
        raise FileNotFoundError(f'{path}: the demo map is not installed (rebuild the workspace: make setup)')
    return str(path)


def map_cases(town06: str | None = None, town07: str | None = None) -> tuple[DemoCase, ...]:
    """The real-map cases on ``town06`` and ``town07`` (paths of the .xodr files; None: the installed
    :func:`shipped_map`).

    The driver does not brake in any of them (as in ``safety_nonplanar``): it holds the wheel, the car starts at
    the posted limit, and only the safety system slows it.
    """
    town06 = shipped_map(TOWN06_MAP) if town06 is None else str(town06)
    town07 = shipped_map(TOWN07_MAP) if town07 is None else str(town07)
    t06 = {
        'road': town06,
        'road_params': TOWN06_ROUTE,
        'speed': TOWN06_SPEED,
        'duration': TOWN06_DURATION,
        'figures': 'town06',
    }
    t07 = {
        'road': town07,
        'road_params': TOWN07_ROUTE,
        'speed': TOWN07_SPEED,
        'duration': TOWN07_DURATION,
        'figures': 'town07',
    }
    unassisted06, safety06 = TOWN06_CASE_NAMES
    unassisted07, safety07, planar07 = TOWN07_CASE_NAMES
    return (
        DemoCase(unassisted06, 'Town06 junction, no safety system', False, **t06),
        DemoCase(safety06, 'Town06 junction, safety system', True, **t06),
        DemoCase(unassisted07, 'Town07 crest and junction, no safety system', False, **t07),
        DemoCase(safety07, 'Town07 crest and junction, safety system', True, **t07),
        DemoCase(planar07, 'Town07 crest and junction, safety system, planar model', True, 'planar', **t07),
    )


def _lane_centre(road: str | None, road_params: str = ''):
    """s -> y [m] of the followed lane's centre on the road as the nodes load it (no road: y = 0)."""
    if road is None:
        return lambda s: 0.0
    from nonplanar_sim_bridge.driver import lane_centre
    from nonplanar_sim_bridge.scenario import cached_road  # the nodes' own reading of road and road_params

    loaded = cached_road(road, road_params)
    return lambda s: lane_centre(loaded, s)


def _lane_centre_start(road: str, road_params: str, initial_s: float) -> float:
    """y [m] of the followed lane's centre at ``initial_s``: where the car starts (the simulator starts at
    ``initial_y``, 0 by default, which on an .xodr route is not the lane centre)."""
    return _lane_centre(road, road_params)(initial_s)


def run_demo_case(
    case: DemoCase,
    out_dir: Path,
    road: str = 'uturn',
    speed: float = 20.0,
    duration: float | None = None,
    timeout_s: float = 600.0,
    progress=None,
    overrides: dict | None = None,
    topics=None,
    compression: str = 'none',
) -> Path:
    """Run one case as an in-process graph with a recorder; returns the bag path.

    ``road``, ``speed``, ``duration``: used for a case without its own (:class:`DemoCase`; a duration of None:
    :data:`DEFAULT_DURATION`); a case with its own duration runs for it, or for ``duration`` if that is shorter.
    The car starts on the followed lane's centre (sim_node ``initial_y``, unless ``overrides`` set it).
    ``overrides``: per-node parameter overrides (see :func:`.graph.demo_graph`); ``topics``: contract keys to
    record (default all); ``compression``: 'none' or 'zstd'.
    """
    road = case.road if case.road is not None else road
    speed = case.speed if case.speed is not None else speed
    if case.duration is not None:
        duration = case.duration if duration is None else min(duration, case.duration)
    elif duration is None:
        duration = DEFAULT_DURATION
    extra = {name: dict(values) for name, values in (overrides or {}).items()}
    sim = extra.setdefault('sim_node', {})
    if 'initial_y' not in sim:
        sim['initial_y'] = _lane_centre_start(road, case.road_params, float(sim.get('initial_s', 0.0)))
    specs = demo_graph(
        road=road,
        road_params=case.road_params,
        safety=case.safety,
        road_model=case.road_model,
        speed=speed,
        duration=duration,
        driver=case.driver,
        overrides=extra,
    )
    bag = out_dir / f'{case.name}.mcap'
    bag.unlink(missing_ok=True)

    # Stop 1 s of sim time after the first loss of control: what follows is the crash, not the case.
    def finished(sim) -> bool:
        if sim.status in ('done', 'diverged'):
            return True
        events = sim.sim.events
        return bool(events) and sim.t_ns * 1e-9 - min(e.t for e in events) > 1.0

    last = [time.monotonic()]

    def until(sim) -> bool:
        if progress is not None and time.monotonic() - last[0] > 1.0:
            last[0] = time.monotonic()
            progress(sim.t_ns * 1e-9)
        return finished(sim)

    if record_graph(specs, bag, until, timeout_s=timeout_s, topics=topics, compression=compression, name=case.name):
        raise KeyboardInterrupt(case.name)
    return bag


def record_graph(
    specs,
    bag,
    until,
    timeout_s: float = float('inf'),
    namespace: str = '/ego',
    topics=None,
    compression: str = 'none',
    name: str = 'run',
) -> bool:
    """Run ``specs`` as an in-process graph with a recorder writing ``topics`` (contract keys, default all) to
    ``bag`` until ``until(sim_node)`` holds; the bag is closed in every case. Returns True if the run was stopped
    by SIGINT / SIGTERM (KeyboardInterrupt, or rclpy's shutdown of the context) before that, False otherwise.

    Raises:
        TimeoutError: ``until`` did not hold within ``timeout_s`` of wall time.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.parameter import Parameter

    from nonplanar_safety.recording.recorder import Recorder

    stopped = False
    with InProcessGraph(specs, namespace) as graph:
        rec_node = rclpy.create_node(
            'recorder',
            namespace=graph.namespace,
            context=graph.context,
            parameter_overrides=[Parameter('use_sim_time', value=True)],
        )
        recorder = Recorder(str(bag), node=rec_node, topics=topics, compression=compression)
        graph.add_node(rec_node)
        sim = graph.nodes['sim_node']
        try:
            ok = graph.spin_until(lambda: until(sim), timeout_s=timeout_s)
        except (KeyboardInterrupt, ExternalShutdownException):
            ok, stopped = True, True
        except RuntimeError:  # a callback on the context that a signal shut down under it (rclpy's handler)
            if graph.context.ok():
                raise
            ok, stopped = True, True
        graph.executor.remove_node(rec_node)
        recorder.close()
        graph.nodes.pop('recorder', None)
        rec_node.destroy_node()
        if not ok:
            raise TimeoutError(f'{name}: not finished after {timeout_s} s of wall time')
    return stopped


def outcome_line(result: dict) -> str:
    """One line of a run's outcome from :func:`summarize_bag`'s figures: loss of control or not, the largest
    lateral offset, the lowest speed and the largest intervention (as ``nonplanar-demo`` prints each case)."""
    if result['loss_of_control']:
        verdict = f'LOSS OF CONTROL ({result["loss_of_control_kind"]} at {result["loss_of_control_time_s"]:.2f} s)'
    else:
        verdict = 'kept control'
    return (
        f'{verdict}: max |y| {result["max_abs_lateral_offset_m"]:.2f} m, min speed {result["min_speed_mps"]:.2f} m/s, '
        f'max intervention {result["max_intervention_N"]:.0f} N, final s {result["final_s_m"]:.1f} m '
        f'at sim time {result["sim_time_s"]:.2f} s'
    )


def summarize_bag(bag: Path, namespace: str = '/ego', road: str | None = None, road_params: str = '') -> dict:
    """The demo's per-case figures, from the recorded topics.

    ``road`` and ``road_params``: the run's road as the nodes load it (its ``road`` / ``road_params``). The largest
    lateral offset is measured from that road's followed lane centre (``lane_center_y``); without a road, from
    y = 0 (the built-in roads' lane centre).
    """
    from nonplanar_msgs_py import BrakeCorrection, LossOfControlReport, VehicleGroundTruth, WheelGroundTruth
    from nonplanar_safety.recording.bag import read_contract

    data = read_contract(
        bag,
        {
            'sim_state': VehicleGroundTruth,
            'sim_wheels': WheelGroundTruth,
            'sim_events': LossOfControlReport,
            'brake_correction': BrakeCorrection,
        },
        namespace=namespace,
    )
    states = [v for _, v in data['sim_state']]
    if not states:
        raise RuntimeError(f'{bag}: no sim/state recorded')
    lane_centre = _lane_centre(road, road_params)
    events = data['sim_events'][-1][1].events if data['sim_events'] else ()
    first = min(events, key=lambda e: e.t_ns) if events else None
    corrections = [v.f1_minus_b for _, v in data['brake_correction']]
    loads = [float(w.load.min()) for _, w in data['sim_wheels']]
    return {
        'loss_of_control': first is not None,
        'loss_of_control_time_s': None if first is None else round(first.t_ns * 1e-9, 3),
        'loss_of_control_kind': None if first is None else first.kind,
        'events': [{'t_s': round(e.t_ns * 1e-9, 3), 'kind': e.kind, 'detail': e.detail} for e in events],
        'max_abs_lateral_offset_m': round(max(abs(s.y - lane_centre(s.s)) for s in states), 3),
        # Sideslip is undefined at standstill (a driver who stopped before the turn): moving states only.
        'max_abs_sideslip_deg': round(math.degrees(max([0.0] + [abs(s.sideslip) for s in states if s.speed > 1.0])), 2),
        'min_wheel_load_N': round(min(loads), 1) if loads else None,  # None: no sim/wheels recorded
        'min_speed_mps': round(min(s.speed for s in states), 2),
        'max_intervention_N': round(max([0.0] + [-c for c in corrections]), 1),
        'final_s_m': round(states[-1].s, 1),
        'sim_time_s': round(states[-1].stamp_ns * 1e-9, 2),
    }


def _trajectory(bag: Path, namespace: str = '/ego'):
    import numpy as np

    from nonplanar_msgs_py import OdometryState
    from nonplanar_safety.recording.bag import read_contract

    odom = [v for _, v in read_contract(bag, {'odom': OdometryState}, namespace=namespace)['odom']]
    xy = np.array([o.position[:2] for o in odom])
    v = np.array([math.hypot(*o.linear_velocity[:2]) for o in odom])
    return xy, v


#: trajectories.png: the speed colour scale's top [m/s] (higher when a run is faster: the real-map cases).
SPEED_SCALE_MPS = 22.0


def plot_trajectories(
    out: Path, road_name: str, runs: list[tuple[DemoCase, Path, dict]], road_params: str = ''
) -> None:
    """Top view of the road (``road_name`` with the nodes' ``road_params``) with lane edges and each run's
    trajectory coloured by speed (cf. the paper's Fig. 3)."""
    import matplotlib
    import numpy as np

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from nonplanar_sim_bridge.scenario import cached_road

    road = cached_road(road_name, road_params)
    s = np.linspace(road.s_min, road.s_max, 600)
    right, left = road.lane_edges(s)
    edges = [road.position(s, np.broadcast_to(e, s.shape))[:, :2] for e in (right, left)]
    main = [r for r in runs if not r[0].name.startswith('delay_sweep')]
    sweep = [r for r in runs if r[0].name.startswith('delay_sweep')]
    panels = [*[[r] for r in main], sweep] if sweep else [[r] for r in main]
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5.2), squeeze=False, layout='constrained')
    trajectories = {case.name: _trajectory(bag) for case, bag, _ in runs}
    fastest = max([0.0] + [float(v.max()) for _, v in trajectories.values() if v.size])
    norm = plt.Normalize(0.0, max(SPEED_SCALE_MPS, fastest))
    for ax, group in zip(axes[0], panels, strict=True):
        for e in edges:
            ax.plot(e[:, 0], e[:, 1], color='0.3', lw=1.0)
        sweep_panel = len(group) > 1
        for k, (case, _bag, summary) in enumerate(group):
            xy, v = trajectories[case.name]
            seg = np.stack([xy[:-1], xy[1:]], axis=1)
            lc = LineCollection(seg, cmap='viridis', norm=norm, lw=2.0)
            lc.set_array(v[:-1])
            ax.add_collection(lc)
            if sweep_panel:  # the runs overlap until they brake: each one's end, in a colour of its own
                marker = 'x' if summary['loss_of_control'] else 'o'
                ax.plot(*xy[-1], marker, color=plt.cm.tab10(k % 10), ms=7, mew=2, label=_run_label(case, summary))
            elif summary['loss_of_control']:
                ax.plot(*xy[-1], 'rx', ms=8)
        if sweep_panel:
            ax.legend(title='driver delay: end of the run', fontsize=7, title_fontsize=7, loc='best')
        title = group[0][0].title if len(group) == 1 else 'unassisted driver, delay sweep'
        verdict = '' if len(group) > 1 else (' - LOSS OF CONTROL' if group[0][2]['loss_of_control'] else ' - in lane')
        ax.set_title(title + verdict, fontsize=9)
        ax.set_aspect('equal')
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.autoscale_view()
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap='viridis'), ax=axes[0].tolist(), label='speed [m/s]')
    fig.suptitle(f'{Path(road_name).name}: trajectories coloured by speed (x: loss of control)')
    fig.savefig(out, dpi=110)
    plt.close(fig)


def _run_label(case: DemoCase, summary: dict) -> str:
    """A sweep run's legend entry: its driver's delay and its outcome."""
    delay = f'{case.driver.get("brake_delay", 0.0):.2f} s'
    if summary['loss_of_control']:
        return f'{delay}: {summary["loss_of_control_kind"]} at {summary["loss_of_control_time_s"]:.2f} s'
    return f'{delay}: kept control'


#: speed_envelope.png: station spacing of the steady-state envelope [m] (nonplanar-envelope's default is 1 m).
ENVELOPE_DS = 0.5
#: speed_envelope.png: the speed axis ends at this multiple of the fastest recorded speed; the envelope above
#: it (where nothing binds it is V_CAP, 100 m/s: the straights) is clipped there and those stations are shaded.
SPEED_AXIS_HEADROOM = 1.5


@dataclass(frozen=True, eq=False)
class SpeedTrace:
    """One run's speed over the station from its recorded ``sim/state`` (arrays in recording order) [m, m/s];
    ``loss``: (s, speed) at the first loss of control (interpolated at the event's sim time), or None."""

    label: str
    s: np.ndarray
    speed: np.ndarray
    loss: tuple[float, float] | None


@dataclass(frozen=True, eq=False)
class SpeedEnvelopePanel:
    """One panel of speed_envelope.png: the runs against the steady-state envelope of the case's road model.

    ``envelope_v``: v_max at ``envelope_s`` (every :data:`ENVELOPE_DS` m, lane centre) from the core of
    ``nonplanar-envelope`` (:func:`nonplanar_safety.limits.steady_state_limit`, capped at its V_CAP), for the
    simulated vehicle (the simulator's config/sim.yaml); ``true_envelope_v``: with the planar model, the nonplanar
    one (the road as the simulator drives it), else None; ``profile``: (s, v) of the planner's first recorded
    ``safety/speed_profile`` (the prediction from the start), or None without the safety system.
    """

    title: str
    road_model: str
    envelope_s: np.ndarray
    envelope_v: np.ndarray
    traces: tuple[SpeedTrace, ...]
    true_envelope_v: np.ndarray | None = None
    profile: tuple[np.ndarray, np.ndarray] | None = None


def _steady_state_envelope(road, vehicle, road_model: str) -> tuple[np.ndarray, np.ndarray]:
    """(s, v_max) as ``nonplanar-envelope --ds ENVELOPE_DS`` computes them: lane centre, capped at its V_CAP."""
    import numpy as np

    from nonplanar_safety.cli.envelope_cli import V_CAP
    from nonplanar_safety.limits import select_surface, stage_coefficients, steady_state_limit

    s = np.arange(road.s_min, road.s_max + 1e-9, ENVELOPE_DS)
    y = np.asarray(road.lane_center_y(s), float) * np.ones_like(s)
    v_max, _binding = steady_state_limit(
        stage_coefficients(select_surface(road, road_model), vehicle, s, y), v_cap=V_CAP
    )
    return s, np.asarray(v_max, float)


def _speed_trace(label: str, bag: Path, namespace: str) -> SpeedTrace:
    import numpy as np

    from nonplanar_msgs_py import LossOfControlReport, VehicleGroundTruth
    from nonplanar_safety.recording.bag import read_contract

    data = read_contract(bag, {'sim_state': VehicleGroundTruth, 'sim_events': LossOfControlReport}, namespace)
    states = [v for _, v in data['sim_state']]
    if not states:
        raise RuntimeError(f'{bag}: no sim/state recorded')
    t = np.array([x.stamp_ns for x in states], float) * 1e-9
    s = np.array([x.s for x in states])
    speed = np.array([x.speed for x in states])
    events = data['sim_events'][-1][1].events if data['sim_events'] else ()
    loss = None
    if events:
        t_loss = min(e.t_ns for e in events) * 1e-9
        loss = (float(np.interp(t_loss, t, s)), float(np.interp(t_loss, t, speed)))
    return SpeedTrace(label, s, speed, loss)


def _first_profile(bag: Path, namespace: str) -> tuple[np.ndarray, np.ndarray] | None:
    from nonplanar_msgs_py import SpeedProfile
    from nonplanar_safety.recording.bag import read_contract

    profiles = read_contract(bag, {'speed_profile': SpeedProfile}, namespace)['speed_profile']
    return (profiles[0][1].s, profiles[0][1].v) if profiles else None


def speed_envelope_panels(
    road_name: str, runs: list[tuple[DemoCase, Path, dict]], namespace: str = '/ego', road_params: str = ''
) -> list[SpeedEnvelopePanel]:
    """The panels of speed_envelope.png: one per case, and one for the delay sweep's runs together (on the road
    ``road_name`` with the nodes' ``road_params``)."""
    from nonplanar_sim_bridge.scenario import cached_road, load_config

    road, vehicle = cached_road(road_name, road_params), load_config()[0]
    envelopes: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def envelope(model: str) -> tuple[np.ndarray, np.ndarray]:
        if model not in envelopes:
            envelopes[model] = _steady_state_envelope(road, vehicle, model)
        return envelopes[model]

    panels = []
    main = [r for r in runs if not r[0].name.startswith('delay_sweep')]
    sweep = [r for r in runs if r[0].name.startswith('delay_sweep')]
    for case, bag, summary in main:
        s, v_max = envelope(case.road_model)
        verdict = 'LOSS OF CONTROL' if summary['loss_of_control'] else 'kept control'
        panels.append(
            SpeedEnvelopePanel(
                f'{case.title} - {verdict}',
                case.road_model,
                s,
                v_max,
                (_speed_trace(case.name, bag, namespace),),
                true_envelope_v=envelope('nonplanar')[1] if case.road_model != 'nonplanar' else None,
                profile=_first_profile(bag, namespace) if case.safety else None,
            )
        )
    if sweep:
        s, v_max = envelope('nonplanar')
        traces = tuple(_speed_trace(_run_label(case, summary), bag, namespace) for case, bag, summary in sweep)
        panels.append(SpeedEnvelopePanel('unassisted driver, delay sweep', 'nonplanar', s, v_max, traces))
    return panels


def speed_envelope_figure(road_name: str, panels: list[SpeedEnvelopePanel]):
    """The matplotlib figure of ``panels`` (the caller closes it). Lines carry a ``gid``: ``envelope``,
    ``true_envelope``, ``profile``, ``speed:<k>`` and ``loss:<k>`` for the k-th trace of the panel; the shading
    of the stations where the envelope is above the speed axis (clipped) is ``clipped``."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from nonplanar_safety.cli.envelope_cli import V_CAP

    fastest = max([1.0] + [float(tr.speed.max()) for p in panels for tr in p.traces])
    top = SPEED_AXIS_HEADROOM * fastest
    fig, axes = plt.subplots(
        1, len(panels), figsize=(5 * len(panels), 4.4), squeeze=False, layout='constrained', sharey=True
    )
    for ax, panel in zip(axes[0], panels, strict=True):
        clipped = panel.envelope_v > top
        if clipped.any():
            ax.fill_between(
                panel.envelope_s,
                0.0,
                1.0,
                where=clipped,
                transform=ax.get_xaxis_transform(),
                color='0.92',
                gid='clipped',
                label=f'v_max > {top:.0f} m/s, off the axis ({V_CAP:.0f} m/s where nothing binds)',
            )
        ax.plot(
            panel.envelope_s,
            panel.envelope_v,
            color='k',
            lw=1.3,
            gid='envelope',
            label=f'steady-state v_max ({panel.road_model})',
        )
        if panel.true_envelope_v is not None:
            ax.plot(
                panel.envelope_s,
                panel.true_envelope_v,
                color='k',
                ls=':',
                lw=1.3,
                gid='true_envelope',
                label='steady-state v_max (nonplanar: the road driven)',
            )
        if panel.profile is not None:
            ax.plot(*panel.profile, color='tab:orange', ls='--', gid='profile', label="planner's first profile")
        single = len(panel.traces) == 1
        for k, trace in enumerate(panel.traces):
            colour = 'tab:blue' if single else plt.cm.tab10(k % 10)
            ax.plot(
                trace.s,
                trace.speed,
                color=colour,
                lw=1.6,
                gid=f'speed:{k}',
                label='speed (sim/state)' if single else trace.label,
            )
            if trace.loss is not None:
                ax.plot(
                    *trace.loss,
                    'x',
                    color='red' if single else colour,
                    ms=9,
                    mew=2,
                    gid=f'loss:{k}',
                    label='loss of control' if single else None,
                )
        ax.set_xlim(panel.envelope_s[0], panel.envelope_s[-1])
        ax.set_ylim(0.0, top)
        ax.set_title(panel.title, fontsize=9)
        ax.set_xlabel('s [m]')
        ax.grid(True, alpha=0.4)
        ax.legend(
            fontsize=7,
            loc='upper right',
            title=None if single else 'driver delay (x: loss of control)',
            title_fontsize=7,
        )
    axes[0][0].set_ylabel('speed [m/s]')
    fig.suptitle(f'{Path(road_name).name}: speed over the station against the steady-state envelope v_max(s)')
    return fig


def plot_speed_envelopes(
    out: Path, road_name: str, runs: list[tuple[DemoCase, Path, dict]], namespace: str = '/ego', road_params: str = ''
):
    """Write speed_envelope.png (:func:`speed_envelope_figure` of :func:`speed_envelope_panels`, the paper's
    view: each run's speed over s against the envelope); returns the panels."""
    import matplotlib.pyplot as plt

    panels = speed_envelope_panels(road_name, runs, namespace, road_params)
    fig = speed_envelope_figure(road_name, panels)
    try:
        fig.savefig(out, dpi=110)
    finally:
        plt.close(fig)
    return panels


#: Exit code of ``nonplanar-demo`` stopped by SIGINT (128 + SIGINT, the shell's convention): the cases are
#: not all run, so the run did not succeed.
EXIT_INTERRUPTED = 130


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'expected a finite number > 0, got {text!r}')
    return value


def main(argv=None) -> int:
    """``nonplanar-demo``: 0 done; 2 bad input (one line ``nonplanar-demo: error: ...``); :data:`EXIT_INTERRUPTED`
    after SIGINT (one line, the bags of the finished cases kept); output into a closed pipe ends quietly."""
    from nonplanar_safety.cli.cliutil import ArgumentParser, quiet_broken_pipe

    parser = ArgumentParser(prog='nonplanar-demo', description="Run the paper's cases as a recorded ROS graph.")
    parser.add_argument('--out', default='out/demo', help='output folder')
    parser.add_argument(
        '--road', default='uturn', help="built-in road name or road YAML file of the paper's cases (default uturn)"
    )
    parser.add_argument('--speed', type=_positive, default=20.0, help="initial speed of the paper's cases [m/s]")
    parser.add_argument(
        '--duration',
        type=_positive,
        default=None,
        help=f'simulated seconds per case (default {DEFAULT_DURATION:g}; the real-map cases: their own, '
        f'{TOWN06_DURATION:g} and {TOWN07_DURATION:g}, or this if shorter)',
    )
    parser.add_argument(
        '--cases',
        nargs='*',
        default=None,
        metavar='NAME',
        help='run only these cases: '
        + ', '.join(c.name for c in CASES)
        + ', delay_sweep_<d>s, '
        + ', '.join(MAP_CASE_NAMES)
        + ' (the real-map cases, on CARLA Town06 and Town07)',
    )
    parser.add_argument('--no-sweep', action='store_true')
    parser.add_argument('--no-map', action='store_true', help='leave out the real-map cases')
    args = parser.parse_args(argv)
    known = [c.name for c in CASES + sweep_cases()] + list(MAP_CASE_NAMES)
    unknown = [name for name in args.cases or () if name not in known]
    if unknown:
        parser.error(f'--cases: unknown case {unknown[0][:80]!r} (known: {", ".join(known)})')
    from nonplanar_safety.road import RoadError, road_from_args  # after the parse: `--help` does not wait for it

    try:
        road_from_args(args.road)
        if _wants_map_cases(args):
            shipped_map(TOWN06_MAP)
            shipped_map(TOWN07_MAP)
    except (RoadError, FileNotFoundError) as exc:
        parser.error(str(exc))
    try:
        with quiet_broken_pipe():
            return _run(args)
    except KeyboardInterrupt:
        print('nonplanar-demo: interrupted', file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED


def _wants_map_cases(args) -> bool:
    """The real-map cases are run: not ``--no-map``, and ``--cases`` (if given) names one of them."""
    return not args.no_map and (not args.cases or any(n in MAP_CASE_NAMES for n in args.cases))


def _run(args) -> int:
    use_localhost_dds()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = CASES + (() if args.no_sweep else sweep_cases())
    cases += map_cases() if _wants_map_cases(args) else ()
    if args.cases:
        cases = tuple(c for c in cases if c.name in args.cases)
    runs, summary = [], {}
    t0 = time.monotonic()
    for i, case in enumerate(cases, 1):
        print(f'[{i}/{len(cases)}] {case.name}: {case.title}', flush=True)
        started = time.monotonic()
        bag = run_demo_case(
            case,
            out,
            args.road,
            args.speed,
            args.duration,
            progress=lambda t: print(f'    sim time {t:5.1f} s', flush=True),
            compression='zstd',  # the road patches make up most of a bag; zstd chunks keep out/demo small
        )
        result = summarize_bag(bag, road=case.road or args.road, road_params=case.road_params)
        result['wall_time_s'] = round(time.monotonic() - started, 1)
        result['bag'] = str(bag)
        summary[case.name] = result
        runs.append((case, bag, result))
        print(f'    -> {outcome_line(result)}, {result["wall_time_s"]} s wall', flush=True)
    (out / 'summary.json').write_text(json.dumps(summary, indent=2))
    figures = []
    for suffix in dict.fromkeys(case.figures for case, _, _ in runs):  # one pair of figures per road, in run order
        group = [r for r in runs if r[0].figures == suffix]
        road = group[0][0].road if group[0][0].road is not None else args.road
        tail = f'_{suffix}' if suffix else ''
        plot_trajectories(out / f'trajectories{tail}.png', road, group, group[0][0].road_params)
        plot_speed_envelopes(out / f'speed_envelope{tail}.png', road, group, road_params=group[0][0].road_params)
        figures += [f'{out}/trajectories{tail}.png', f'{out}/speed_envelope{tail}.png']
    columns = ('case', 'loss of control', 'max|y| m', 'max|beta| deg', 'min load N', 'min v m/s', 'max corr N')
    widths = (24, 22, 9, 13, 10, 9, 10)
    header = ' '.join(
        f'{c:<{w}s}' if i == 0 else f'{c:>{w}s}' for i, (c, w) in enumerate(zip(columns, widths, strict=True))
    )
    print('\n' + header)
    for name, r in summary.items():
        loc = f'{r["loss_of_control_kind"]} @ {r["loss_of_control_time_s"]:.2f} s' if r['loss_of_control'] else 'no'
        print(
            f'{name:24s} {loc:>22s} {r["max_abs_lateral_offset_m"]:9.2f} {r["max_abs_sideslip_deg"]:13.1f} '
            f'{r["min_wheel_load_N"] if r["min_wheel_load_N"] is not None else math.nan:10.0f} '
            f'{r["min_speed_mps"]:9.2f} {r["max_intervention_N"]:10.0f}'
        )
    lost = [d for d in SWEEP_DELAYS if summary.get(f'delay_sweep_{d:.2f}s', {}).get('loss_of_control')]
    if any(n.startswith('delay_sweep') for n in summary):
        print(
            f'\nunassisted driver loses control from a delay of {min(lost):.2f} s'
            if lost
            else '\nunassisted driver kept control at every delay of the sweep'
        )
    print(f'\nwrote {out}/summary.json, {", ".join(figures)} and one .mcap per case ({time.monotonic() - t0:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
