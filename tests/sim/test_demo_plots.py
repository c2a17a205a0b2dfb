"""nonplanar-demo's figures (issue 17): speed over s against the steady-state envelope, the sweep's legends.

The runs are synthetic bags written here (known sim/state, sim/events, safety/speed_profile and odom), so each
plotted curve can be compared with what it must show: the speed curve with the recorded states, the envelope
with what ``nonplanar-envelope`` (its own code path, in this process) prints for the same road, road model and
vehicle, the loss-of-control mark with the state at the event's sim time.
"""

from __future__ import annotations

import dataclasses
import io
import json
from contextlib import redirect_stdout

import matplotlib
import matplotlib.figure
import numpy as np
import pytest
from rclpy.serialization import serialize_message

from nonplanar_bringup.demo import (
    CASES,
    ENVELOPE_DS,
    plot_speed_envelopes,
    plot_trajectories,
    speed_envelope_figure,
    speed_envelope_panels,
    summarize_bag,
    sweep_cases,
)
from nonplanar_msgs_py import (
    TOPICS,
    LossOfControlEntry,
    LossOfControlReport,
    OdometryState,
    SpeedProfile,
    VehicleGroundTruth,
)
from nonplanar_safety.cli import envelope_cli
from nonplanar_safety.recording.bag import BagWriter, contract_topic_name
from nonplanar_safety.recording.rosbag2_format import type_name_of
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.scenario import load_config

matplotlib.use('Agg')

NS = 1_000_000_000
#: The synthetic runs: 20 m/s at s = 0, decelerating at 2 m/s^2, one state per 10 ms (the simulator's period).
V0, DECEL, PERIOD_NS, N_STATES = 20.0, 2.0, 10_000_000, 300
#: Where the envelope is compared with nonplanar-envelope's: the straight, the turn's entry and middle, the exit.
CHECK_STATIONS = (10.0, 64.0, 100.0, 150.0)


def _state_arrays(n: int = N_STATES):
    t = np.arange(n) * PERIOD_NS * 1e-9
    return t, V0 * t - 0.5 * DECEL * t**2, V0 - DECEL * t


def _write_bag(path, loss_t: float | None, profile: bool) -> None:
    """A bag with sim/state (s, speed as :func:`_state_arrays`), odom along x, sim/events (one lane departure at
    ``loss_t`` s, or none) and, with ``profile``, one safety/speed_profile."""
    writer = BagWriter(path)

    def put(key, value, stamp_ns):
        name = contract_topic_name(key, '/ego')
        if not writer.has_topic(name):
            writer.add_topic(name, type_name_of(TOPICS[key].msg_type), [])
        writer.write(name, bytes(serialize_message(value.to_msg())), stamp_ns)

    t, s, v = _state_arrays()
    for k in range(len(t)):
        stamp = k * PERIOD_NS
        put('sim_state', VehicleGroundTruth(stamp, s[k], 0.0, 0.0, 0.0, v[k], 0.0, 0.0, np.zeros(4)), stamp)
        put('odom', OdometryState(stamp, (s[k], 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (v[k], 0.0, 0.0), (0, 0, 0)), stamp)
    events = () if loss_t is None else (LossOfControlEntry(round(loss_t * NS), 'lane_departure', 2.1),)
    put('sim_events', LossOfControlReport(int(t[-1] * NS), events), int(t[-1] * NS))
    if profile:
        ls = np.linspace(0.0, 120.0, 11)
        put('speed_profile', SpeedProfile(ls, ls, np.linspace(20.0, 11.0, 11), -np.ones(11), -np.ones(11) * 1e3), 0)
    writer.close()


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """delayed_driver (loss at 1.5 s), safety_planar (no loss, a profile), two sweep runs (one with a loss)."""
    out = tmp_path_factory.mktemp('demo_plots')
    delayed, planar = CASES[0], next(c for c in CASES if c.road_model == 'planar')
    sweep = sweep_cases((0.5, 2.25))
    specs = [(delayed, 1.5, False), (planar, None, True), (sweep[0], None, False), (sweep[1], 2.0, False)]
    result = []
    for case, loss_t, profile in specs:
        bag = out / f'{case.name}.mcap'
        _write_bag(bag, loss_t, profile)
        result.append((case, bag, summarize_bag(bag)))
    return result


def _envelope_cli(road_model: str) -> dict:
    """What ``nonplanar-envelope --json`` prints for the simulated vehicle (config/sim.yaml: every field that differs
    from VehicleParams' defaults given as --vehicle-param) at the demo's station spacing."""
    vehicle, default = load_config()[0], VehicleParams()
    argv = ['--road', 'uturn', '--road-model', road_model, '--ds', str(ENVELOPE_DS), '--json']
    for f in dataclasses.fields(vehicle):
        value = getattr(vehicle, f.name)
        if value != getattr(default, f.name):
            argv += ['--vehicle-param', f'{f.name}={value}']
    stdout = io.StringIO()
    with redirect_stdout(stdout):
        assert envelope_cli.main(argv) == envelope_cli.EXIT_OK
    return json.loads(stdout.getvalue())


def _lines(ax) -> dict:
    return {line.get_gid(): line for line in ax.get_lines() if line.get_gid()}


def _at(line, stations) -> np.ndarray:
    """The line's y at ``stations`` (its x must hold them: the envelope is drawn at its stations)."""
    x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
    idx = [int(np.argmin(np.abs(x - s))) for s in stations]
    assert np.allclose(x[idx], stations, atol=1e-9), x[idx]
    return y[idx]


def test_speed_envelope_png_is_written_one_panel_per_case_and_one_for_the_sweep(runs, tmp_path):
    png = tmp_path / 'speed_envelope.png'
    panels = plot_speed_envelopes(png, 'uturn', runs)
    image = matplotlib.image.imread(png)
    assert image.shape[0] >= 400 and image.shape[1] >= 3 * 500, image.shape  # 3 panels of 5 in at 110 dpi
    assert [len(p.traces) for p in panels] == [1, 1, 2]
    assert [p.road_model for p in panels] == ['nonplanar', 'planar', 'nonplanar']


def test_plotted_envelope_is_nonplanar_envelopes_and_the_speed_curve_the_recorded_states(runs):
    """Exact data, not just a file: the envelope equals the CLI's v_max at the check stations (1e-9 m/s: the same
    core on the same stations, only floating-point noise allowed), the speed curve the bag's states (exactly),
    the loss mark the state at the event's time (s = V0 t - DECEL t^2 / 2 at t = 1.5 s, a sample instant, so the
    interpolation is exact up to floating point: 1e-6)."""
    cli = {m: _envelope_cli(m) for m in ('nonplanar', 'planar')}
    expected = {m: np.interp(CHECK_STATIONS, out['stations']['s'], out['stations']['v_max']) for m, out in cli.items()}
    fig = speed_envelope_figure('uturn', speed_envelope_panels('uturn', runs))
    try:
        axes = fig.axes[:3]
        t, s, v = _state_arrays()
        for ax, model in zip(axes, ('nonplanar', 'planar', 'nonplanar'), strict=True):
            lines = _lines(ax)
            np.testing.assert_allclose(_at(lines['envelope'], CHECK_STATIONS), expected[model], atol=1e-9)
            np.testing.assert_array_equal(lines['speed:0'].get_xdata(), s)
            np.testing.assert_array_equal(lines['speed:0'].get_ydata(), v)
        # the turn limits of docs/tools.md (nonplanar-envelope --road uturn): 11.53 m/s nonplanar, 15.66 m/s planar
        assert _at(_lines(axes[0])['envelope'], [100.0])[0] == pytest.approx(11.53, abs=0.01)
        assert _at(_lines(axes[1])['envelope'], [100.0])[0] == pytest.approx(15.66, abs=0.01)
        # the planar case also shows the road as it is driven, and the planner's recorded profile
        planar = _lines(axes[1])
        np.testing.assert_allclose(_at(planar['true_envelope'], CHECK_STATIONS), expected['nonplanar'], atol=1e-9)
        np.testing.assert_array_equal(planar['profile'].get_ydata(), np.linspace(20.0, 11.0, 11))
        assert 'loss:0' not in planar  # kept control: no mark
        loss = _lines(axes[0])['loss:0']
        assert loss.get_xdata()[0] == pytest.approx(V0 * 1.5 - 0.5 * DECEL * 1.5**2, abs=1e-6)
        assert loss.get_ydata()[0] == pytest.approx(V0 - DECEL * 1.5, abs=1e-6)
        # the straights (v_max at V_CAP, 100 m/s) are above the speed axis: shaded and said so in the legend
        top = axes[0].get_ylim()[1]
        assert top < envelope_cli.V_CAP
        assert any(c.get_gid() == 'clipped' for c in axes[0].collections)
        assert any(f'v_max > {top:.0f} m/s' in t.get_text() for t in axes[0].get_legend().get_texts())
    finally:
        matplotlib.pyplot.close(fig)


def test_sweep_panels_have_a_legend_naming_each_delay_and_its_outcome(runs, tmp_path, monkeypatch):
    """The sweep's runs share a panel in both figures: each has a legend entry with its delay and outcome."""
    figures = []
    savefig = matplotlib.figure.Figure.savefig

    def keep(fig, *args, **kwargs):
        figures.append(fig)
        return savefig(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', keep)
    plot_trajectories(tmp_path / 'trajectories.png', 'uturn', runs)
    plot_speed_envelopes(tmp_path / 'speed_envelope.png', 'uturn', runs)
    assert len(figures) == 2
    for fig in figures:
        sweep_ax = [ax for ax in fig.axes if ax.get_title().startswith('unassisted driver, delay sweep')]
        assert len(sweep_ax) == 1
        texts = [t.get_text() for t in sweep_ax[0].get_legend().get_texts()]
        assert any(t.startswith('0.50 s: kept control') for t in texts), texts
        assert any(t.startswith('2.25 s: lane_departure at 2.00 s') for t in texts), texts
    assert (tmp_path / 'trajectories.png').stat().st_size > 10_000
