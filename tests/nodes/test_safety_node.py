"""safety_node in-process, on sim time: corrections at the configured rate, safe behaviour on stale input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rostest_util import NodeHarness, spin_until
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    ClockTime,
    DiagnosticReport,
    FrictionEstimate,
    ImuSample,
    OdometryState,
    SpeedProfile,
)
from nonplanar_safety.nodes.road_map_node import patch_to_codec
from nonplanar_safety.road import load_road, sample_patch
from nonplanar_safety.road.friction import FrictionProfile

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/safety_node.yaml'
RATE_HZ = 20.0
PATCH_DS = 1.0


class Harness(NodeHarness):
    """safety_node (configured, active) plus the shared peer that plays odometry, IMU, pedal, patch and /clock."""

    def __init__(self, context, road=('uturn', None)):
        from nonplanar_safety.nodes.safety_node import SafetyNode

        node = SafetyNode(context=context, namespace='/ego')
        node.trigger_configure()
        node.trigger_activate()
        super().__init__(
            context,
            node,
            outputs={
                'brake_correction': BrakeCorrection,
                'speed_profile': SpeedProfile,
                'diagnostics': DiagnosticReport,
            },
            inputs=('odom', 'imu', 'brake_pedal', 'road_patch', 'clock', 'friction_estimate'),
        )
        self.corrections = self.received['brake_correction']
        self.profiles = self.received['speed_profile']
        self.diags = self.received['diagnostics']
        self.road = load_road(*road)
        samples = sample_patch(self.road, 0.0, 160.0, ds=PATCH_DS, half_width=3.0, dy=1.0)
        self.patch_msg = patch_to_codec(samples, 0, 'map').to_msg()
        self.steps = 0
        # A patch takes tens of ms of wall time through DDS: wait for the first one.
        self.clock()
        self.feed(self.t_ns)
        assert spin_until(self.executor, lambda: self.node.inputs['patch'].received > 0, 10.0), 'no patch'

    def clock(self):
        self.publish('clock', ClockTime(self.t_ns))

    def feed(
        self,
        t,
        s=20.0,
        v=20.0,
        with_patch=True,
        with_imu=True,
        with_pedal=True,
        with_odom=True,
        imu=(0.0, 0.0, 9.81),
        pedal=0.0,
    ):
        if with_patch and self.steps % 20 == 0:  # the patch at 5 Hz of sim time
            self.patch_msg.header.stamp.sec, self.patch_msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            self.publish('road_patch', self.patch_msg)
        self.steps += 1
        g = self.road.geometry(np.array([s]), np.array([0.0]))
        R = g.body_frame(np.array([0.0]))[0]
        if with_odom:
            self.publish(
                'odom',
                OdometryState(
                    stamp_ns=t,
                    position=g.p.x[0] + 0.55 * g.normal[0],
                    orientation=Rotation.from_matrix(R).as_quat(),
                    linear_velocity=(v, 0.0, 0.0),
                    angular_velocity=(0.0, 0.0, 0.0),
                ),
            )
        if with_imu:
            self.publish('imu', ImuSample(t, (0.0, 0.0, 0.0), imu))
        if with_pedal:
            self.publish('brake_pedal', BrakePedal(t, force=pedal))

    def advance(self, seconds, step=0.01, estimate=None, **feed):
        """Advance sim time in ``step`` increments, feeding inputs each step (see NodeHarness.advance), and with
        ``estimate`` (FrictionEstimate keyword arguments) a friction estimate each step."""

        def each_step(t):
            self.feed(t, **feed)
            if estimate is not None:
                self.publish('friction_estimate', FrictionEstimate(t, **estimate))

        super().advance(seconds, step, each_step=each_step)


def _harness(road=('uturn', None)):
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(
        args=['--ros-args', '--params-file', str(CONFIG), '-p', 'use_sim_time:=true', '-p', f'rate_hz:={RATE_HZ}'],
        context=context,
    )
    h = None
    try:
        h = Harness(context, road)
        yield h
    finally:
        if h is not None:
            h.close()
        context.try_shutdown()


@pytest.fixture
def harness():
    yield from _harness()


@pytest.fixture
def straight_harness():
    """On a 300 m straight flat road (the patch covers s in [0, 160] m)."""
    yield from _harness(('straight', {'length': 300.0}))


def _last_status(diags, name):
    for report in reversed(diags):
        for st in report.statuses:
            if st.name == name:
                return st
    return None


def test_shipped_yaml_is_loaded(harness):
    node = harness.node
    assert node.get_parameter('stages').value == 100
    assert node.get_parameter('road_model').value == 'nonplanar'
    assert node.get_parameter('vehicle.mass').value == 1500.0  # default from config/vehicle.yaml
    assert node.get_parameter('use_sim_time').value is True


@pytest.mark.slow
def test_corrections_at_the_configured_rate_and_braking_before_the_turn(harness):
    harness.advance(0.2)  # inputs arrive, clock runs
    harness.corrections.clear()
    harness.advance(1.0)
    n = len(harness.corrections)
    # One correction per timer period of sim time: 20 in 1 s, +-1 for the phase of the first period.
    assert abs(n - RATE_HZ) <= 1, n
    stamps = np.array([c.stamp_ns for c in harness.corrections]) * 1e-9
    np.testing.assert_allclose(np.diff(stamps), 1.0 / RATE_HZ, atol=0.011)  # within one 10 ms clock step
    last = harness.corrections[-1]
    # 20 m/s towards a 25 m, 30 % off-camber U-turn: the planner must brake now (F1 - B < 0).
    why = [_last_status(harness.diags, f'/ego/safety_node: {n}').message for n in ('inputs', 'planner')]
    assert last.f1_minus_b < -100.0, (last, why)
    assert last.f1_target == pytest.approx(last.b_nominal + last.f1_minus_b)
    assert harness.profiles and harness.profiles[-1].v[0] == pytest.approx(20.0, abs=1e-6)
    planner = _last_status(harness.diags, '/ego/safety_node: planner')
    assert planner.level == 0 and planner.value('status') == 'optimal'
    assert float(planner.value('solve_ms')) > 0.0


@pytest.mark.slow
def test_a_new_patch_is_localized_from_the_last_pose_not_by_global_search(harness, monkeypatch):
    """Each patch brings its own localizer; the cycle after a new patch warm-starts it from the last pose."""
    from nonplanar_safety.road.localize import Localizer

    harness.advance(0.3)
    first_updates = {}  # localizer -> used_global of its first update
    update = Localizer.update

    def spy(self, *args):
        pose = update(self, *args)
        first_updates.setdefault(id(self), self.used_global)
        return pose

    monkeypatch.setattr(Localizer, 'update', spy)
    harness.advance(0.6)  # the harness sends a patch every 0.2 s of sim time
    assert len(first_updates) >= 2, 'expected new patches (and localizers)'
    assert not any(first_updates.values()), first_updates


@pytest.mark.slow
def test_streaming_inputs_are_read_just_before_each_cycle_and_still_fresh(harness):
    """SampledInputs on sim time: of the 100 odometry / IMU / pedal messages a second only those within
    sample_window (0.02 s) before a 20 Hz cycle are taken and decoded, and every cycle still plans on inputs at
    most one 10 ms step old; with sample_window 0 every message is taken again."""
    from rclpy.parameter import Parameter

    node = harness.node
    harness.advance(0.3)
    received = {k: node.inputs[k].received for k in ('odom', 'imu', 'pedal')}
    harness.diags.clear()
    harness.advance(1.0)
    taken = {k: node.inputs[k].received - received[k] for k in received}
    assert all(n <= 3 * RATE_HZ + 3 for n in taken.values()), taken  # at most 3 of the 5 per cycle
    ages = [
        float(st.value(f'{name}_age_s'))
        for report in harness.diags
        for st in report.statuses
        if st.name == '/ego/safety_node: inputs'
        for name in ('odom', 'imu', 'brake_pedal')
    ]
    assert len(ages) >= 3 * (RATE_HZ - 1) and max(ages) <= 0.0101, ages
    assert node.set_parameters([Parameter('sample_window', value=0.0)])[0].successful
    before = node.inputs['odom'].received
    harness.advance(0.5)
    assert node.inputs['odom'].received - before >= 49  # every message of the 0.5 s


def test_a_clock_coarser_than_the_sample_window_still_plans_on_inputs_one_step_old(harness):
    """/clock in 50 ms steps (longer than the 0.02 s window): the inputs taken right after the previous cycle are
    used, never none: the planner keeps braking for the turn with inputs at most one clock step old."""
    harness.advance(0.3)
    harness.diags.clear()
    harness.corrections.clear()
    harness.advance(1.0, step=0.05)
    assert len(harness.corrections) >= RATE_HZ - 1
    assert all(c.f1_minus_b < -100.0 for c in harness.corrections[2:]), harness.corrections
    inputs = [st for report in harness.diags for st in report.statuses if st.name == '/ego/safety_node: inputs']
    assert inputs and all(st.level == 0 for st in inputs[2:]), [st.message for st in inputs]
    assert max(float(st.value('odom_age_s')) for st in inputs[2:]) <= 0.0501


@pytest.mark.slow
def test_stale_odometry_gives_error_diagnostic_and_zero_correction_then_recovers(harness):
    harness.advance(0.3)
    assert harness.corrections[-1].f1_minus_b < -100.0
    harness.advance(0.5, with_odom=False)  # odometry stops: stale after 0.2 s
    inputs = _last_status(harness.diags, '/ego/safety_node: inputs')
    assert inputs.level == 2 and 'odom: stale' in inputs.message
    assert _last_status(harness.diags, '/ego/safety_node: planner').level == 2
    assert harness.corrections[-1].f1_minus_b == 0.0  # never a stale correction held
    harness.advance(0.3)  # odometry comes back
    assert _last_status(harness.diags, '/ego/safety_node: inputs').level == 0
    assert harness.corrections[-1].f1_minus_b < -100.0


@pytest.mark.slow
def test_stale_pedal_plans_with_coasting_and_reports_error(harness):
    harness.advance(0.2)
    harness.advance(0.8, with_pedal=False)
    inputs = _last_status(harness.diags, '/ego/safety_node: inputs')
    assert inputs.level == 2 and 'brake_pedal: stale' in inputs.message
    assert harness.corrections[-1].b_nominal == 0.0
    assert harness.corrections[-1].f1_minus_b < -100.0  # still protected


def test_invalid_parameters_are_refused_and_previous_config_kept(harness):
    node = harness.node
    before = node.params.config
    for name, value in (('vehicle.mass', -5.0), ('mu', 7.0), ('stages', 0), ('road_model', 'flat')):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, name
        assert result.reason
    assert node.params.config is before
    assert node.set_parameters([Parameter('mu', value=0.8)])[0].successful
    assert node.cfg.vehicle.mu == 0.8


@pytest.mark.slow
def test_input_delays_plan_with_the_pedal_and_the_patch_stamped_that_long_before_the_cycle(harness):
    """pedal_delay and patch_delay 10 ms (what demo_graph sets): the cycle at t plans with B(t - 10 ms) and the
    latest patch stamped <= t - 10 ms, even when the pedal and a patch of t itself are already in."""
    from rclpy.parameter import Parameter

    node = harness.node
    results = node.set_parameters(
        [
            Parameter('pedal_delay', value=0.01),
            Parameter('patch_delay', value=0.01),
            Parameter('sample_window', value=0.0),
        ]
    )
    assert all(r.successful for r in results), results

    def pedal_at(t):
        return -100.0 - 1e-6 * (t % 10**9)  # a distinct force for every stamp [N]

    def feed(t):
        harness.feed(t, with_pedal=False)  # odometry, IMU, and a patch stamped t every 0.2 s
        harness.publish('brake_pedal', BrakePedal(t, force=pedal_at(t)))

    NodeHarness.advance(harness, 0.3, each_step=feed)
    harness.diags.clear()
    NodeHarness.advance(harness, 0.6, each_step=feed)
    cycles = [
        (report.stamp_ns, st)
        for report in harness.diags
        for st in report.statuses
        if st.name == '/ego/safety_node: planner' and 'patch_stamp_ns' in dict(st.values)
    ]
    assert len(cycles) >= 10
    patch_period = 20 * 10_000_000  # the harness's patches: every 20th 10 ms step
    for t, st in cycles:
        assert float(st.value('b_nominal_N')) == pedal_at(t - 10_000_000), (t, st.value('b_nominal_N'))
        patch = int(st.value('patch_stamp_ns'))
        assert t - patch_period - 10_000_000 < patch <= t - 10_000_000, (t, patch)
        if (t - 1_000_000_000) % patch_period == 0:  # a patch stamped t went out with this step: the previous one
            assert patch == t - patch_period, (t, patch)
    assert any((t - 1_000_000_000) % patch_period == 0 for t, _ in cycles)


def _missing_planner(node):
    """The node's planner rebuilt with a 1 ns solver time limit, so that every solve ends in MaxTime. The node's
    own parameter check refuses limits below 5 ms + 0.1 ms per stage (a useless configuration), so the test
    replaces ``node.planner`` (rebuilt only on reconfiguration) instead of setting solver_time_limit."""
    from nonplanar_safety.planner import BrakingPlanner, PlannerSettings

    cfg = node.cfg
    return BrakingPlanner(cfg.vehicle, cfg.stage_config, PlannerSettings(time_limit=1e-9), cfg.road_model)


@pytest.mark.slow
def test_missed_solves_never_brake_a_coasting_car_on_a_straight(straight_harness):
    """Issue 19: coasting at 5 m/s on a straight, every solve missing its deadline (and so no solved plan to
    shift): every correction is exactly 0 (the driver's command is feasible), WARN naming the fallback."""
    h = straight_harness
    h.node.planner = _missing_planner(h.node)
    h.advance(0.3, v=5.0)
    h.corrections.clear()
    h.diags.clear()
    h.advance(1.0, v=5.0)
    assert len(h.corrections) >= 15  # ~20 cycles in 1 s of sim time
    assert all(c.f1_minus_b == 0.0 and c.f1_target == c.b_nominal for c in h.corrections), h.corrections
    planner = [st for report in h.diags for st in report.statuses if st.name == '/ego/safety_node: planner']
    assert planner and all(st.level == 1 for st in planner), [st.message for st in planner]
    assert {st.value('status') for st in planner} == {'time_limit'}
    assert {st.value('fallback') for st in planner} == {'constant'}
    assert 'constant-braking fallback' in planner[-1].message


def test_solver_budget_iterations_sets_no_wall_clock_limit(harness):
    """solver_budget iterations: no wall-clock limit (the planner's time_limit None), so a time limit that the
    wall_clock budget refuses for 100 stages does not matter; a value outside the choices is refused."""
    node = harness.node
    assert node.get_parameter('solver_budget').value == 'wall_clock'
    assert node.planner.settings.time_limit == 0.05
    assert not node.set_parameters([Parameter('solver_time_limit', value=0.01)])[0].successful
    results = node.set_parameters([Parameter('solver_budget', value='iterations')])
    assert results[0].successful, results[0].reason
    assert node.planner.settings.time_limit is None
    assert node.set_parameters([Parameter('solver_time_limit', value=0.01)])[0].successful
    refused = node.set_parameters([Parameter('solver_budget', value='cpu')])[0]
    assert not refused.successful and 'solver_budget' in refused.reason
    harness.advance(0.3)
    planner = _last_status(harness.diags, '/ego/safety_node: planner')
    assert planner.level == 0 and planner.value('fallback') == 'none', planner.message
    assert harness.corrections[-1].f1_minus_b < -100.0


@pytest.mark.slow
def test_the_plan_starts_at_the_state_predicted_at_the_actuation_delay(harness):
    """Braking at 4 m/s^2 (the IMU's specific force on the flat straight at s = 20 m): with the shipped 0.15 s delay
    the plan starts 0.15 (20 + 19.4) / 2 = 2.955 m ahead at 19.4 m/s (closed form); 0.02 m and 0.01 m/s: the
    diagnostic's two decimals. A stale IMU gives no acceleration: constant-speed prediction, 3 m ahead."""
    delay = harness.node.cfg.margins.actuation_delay
    assert delay == 0.15
    harness.advance(0.3, imu=(-4.0, 0.0, 9.81))
    planner = _last_status(harness.diags, '/ego/safety_node: planner')
    assert float(planner.value('accel_mps2')) == pytest.approx(-4.0, abs=1e-6)
    assert float(planner.value('plan_s_m')) - float(planner.value('s_m')) == pytest.approx(2.955, abs=0.02)
    assert float(planner.value('plan_v_mps')) == pytest.approx(19.4, abs=0.01)
    harness.advance(0.5, with_imu=False)  # the IMU goes stale (0.2 s timeout)
    planner = _last_status(harness.diags, '/ego/safety_node: planner')
    assert float(planner.value('accel_mps2')) == 0.0
    assert float(planner.value('plan_s_m')) - float(planner.value('s_m')) == pytest.approx(3.0, abs=0.02)


@pytest.mark.slow
def test_brake_release_only_to_keep_grip_and_the_diagnostic_says_why(harness):
    """Issue 17, in the node (shipped margins: 0.95 of mu, 0.15 s delay). In the U-turn at 10 m/s the lateral force
    leaves about 6.3 kN of braking in the planned cone: a driver braking at 8 kN exceeds it, and the default
    brake_release friction_limit releases brake to keep grip (F1 - B > 500 N; 1.7 kN offline) and says so
    (release_N, the binding 'friction'); brake_release never keeps the driver's command (zero correction) and names
    the withheld release.
    At 3 m/s braking at 3 kN stops the car inside the horizon: no release (exactly 0)."""
    node = harness.node
    harness.advance(0.3, s=80.0, v=10.0, pedal=-8000.0)
    corr, planner = harness.corrections[-1], _last_status(harness.diags, '/ego/safety_node: planner')
    assert corr.b_nominal == -8000.0 and corr.f1_minus_b > 500.0, (corr, planner.message)
    assert planner.value('release_binding') == 'friction', planner.message
    assert float(planner.value('release_N')) == pytest.approx(corr.f1_minus_b, abs=0.1)
    assert 'brake release' in planner.message and 'keep grip' in planner.message, planner.message
    assert node.get_parameter('brake_release').value == 'friction_limit'
    assert node.set_parameters([Parameter('brake_release', value='never')])[0].successful
    harness.advance(0.2, s=80.0, v=10.0, pedal=-8000.0)
    corr, planner = harness.corrections[-1], _last_status(harness.diags, '/ego/safety_node: planner')
    assert corr.f1_minus_b == 0.0 and corr.f1_target == -8000.0, (corr, planner.message)
    assert planner.value('release_N') == '0.0' and planner.value('release_binding') == 'none'
    assert 'withheld' in planner.message, planner.message
    assert not node.set_parameters([Parameter('brake_release', value='sometimes')])[0].successful
    assert node.set_parameters([Parameter('brake_release', value='friction_limit')])[0].successful
    harness.advance(0.2, s=80.0, v=3.0, pedal=-3000.0)
    corr, planner = harness.corrections[-1], _last_status(harness.diags, '/ego/safety_node: planner')
    assert corr.f1_minus_b == 0.0 and corr.f1_target == -3000.0, (corr, planner.message)
    assert planner.value('release_N') == '0.0' and planner.value('status') == 'optimal', planner.message


def test_every_finished_plan_status_has_a_diagnostic_level():
    """A plan below the lowest safe speed of a steep bank (planner status below_min_speed: zero correction, the
    message says why) is a WARN, as an infeasible start; the statuses without a level are exactly those whose solve
    did not finish, which take their fallback's level."""
    from nonplanar_msgs_py import DiagnosticEntry
    from nonplanar_safety.nodes.safety_node import STATUS_LEVELS
    from nonplanar_safety.planner import PlanStatus

    assert STATUS_LEVELS[PlanStatus.BELOW_MIN_SPEED] == DiagnosticEntry.WARN
    assert STATUS_LEVELS[PlanStatus.SOFT_FALLBACK] == DiagnosticEntry.WARN
    assert STATUS_LEVELS[PlanStatus.OPTIMAL] == DiagnosticEntry.OK
    assert set(PlanStatus) - set(STATUS_LEVELS) == {PlanStatus.TIME_LIMIT, PlanStatus.SOLVER_FAILED}


def _patch_of(road):
    return patch_to_codec(sample_patch(road, 0.0, 160.0, ds=PATCH_DS, half_width=3.0, dy=1.0), 0, 'map').to_msg()


def _planner_after_new_patch(h, msg):
    h.patch_msg = msg
    h.steps = 0  # the next feed publishes the patch
    stamp = h.t_ns
    h.advance(0.3)
    assert spin_until(h.executor, lambda: h.node.inputs['patch'].value[0] >= stamp, 10.0), 'patch not received'
    h.advance(0.1)
    return _last_status(h.diags, '/ego/safety_node: planner'), h.corrections[-1]


def test_the_adherence_a_patch_states_is_planned_with_and_the_diagnostic_names_its_source(harness):
    """The same state (20 m/s at s = 20 m towards the U-turn) with a patch that states mu 0.9 on the road and 0.4
    on 20 m of the arc, and with one that states nothing (the node's mu, the shipped 1.0, applies): the wet patch
    brakes harder, and the diagnostic says the map bound the plan."""
    h = harness
    mu = h.node.cfg.vehicle.mu
    plain, plain_corr = _planner_after_new_patch(h, h.patch_msg)
    assert plain.value('mu_min_source') == 'default' and float(plain.value('mu_min')) == pytest.approx(mu)
    assert plain.value('mu_binding_source') in ('default', 'none')
    wet_road = h.road.with_friction(FrictionProfile(np.array([0.0, 90.0, 110.0]), np.array([0.9, 0.4, 0.9])))
    wet, wet_corr = _planner_after_new_patch(h, _patch_of(wet_road))
    assert wet.level == 0, wet.message
    assert wet.value('mu_min_source') == 'map' and wet.value('mu_min') == '0.400'
    assert wet.value('mu_binding_source') == 'map'
    assert wet_corr.f1_minus_b < plain_corr.f1_minus_b - 100.0  # brakes harder, by more than 100 N


def _adherence_and_planner(h):
    return _last_status(h.diags, '/ego/safety_node: adherence'), _last_status(h.diags, '/ego/safety_node: planner')


def test_a_confident_friction_estimate_lowers_the_plan_s_mu_where_it_applies_and_a_stale_one_is_ignored(harness):
    """20 m/s at s = 20 m towards the U-turn, the patch states nothing (the node's mu 1.0 applies). An estimate of
    0.5 over 150 m (the whole horizon) with confidence 0.9 is planned with, and brakes harder; at confidence 0.3 it
    is ignored; once the estimator stops it goes stale after estimate_timeout (0.5 s) and the map and mu apply
    again, a WARN (never an error: the estimate is optional)."""
    h = harness
    h.advance(0.3)
    adherence, planner = _adherence_and_planner(h)
    assert adherence.level == 0 and 'no friction estimate received' in adherence.message
    assert planner.value('mu_min_source') == 'default' and planner.value('estimate_mu') == 'none'
    none_corr = h.corrections[-1].f1_minus_b
    low = {'mu': 0.5, 'confidence': 0.9, 'distance': 150.0, 'mu_lower_bound': 0.3}
    h.advance(0.3, estimate=low)
    adherence, planner = _adherence_and_planner(h)
    assert adherence.level == 0 and 'estimate mu 0.500, confidence 0.90, over 150 m: used' in adherence.message
    assert planner.value('mu_min_source') == 'estimate' and planner.value('mu_binding_source') == 'estimate'
    assert float(planner.value('estimate_mu')) == 0.5 and float(planner.value('estimate_distance_m')) == 150.0
    assert h.corrections[-1].f1_minus_b < none_corr - 100.0
    h.advance(0.3, estimate={**low, 'confidence': 0.3})
    adherence, planner = _adherence_and_planner(h)
    assert 'ignored (confidence below 0.5)' in adherence.message and planner.value('mu_min_source') == 'default'
    h.advance(0.7)  # the estimator stopped
    adherence, planner = _adherence_and_planner(h)
    inputs = _last_status(h.diags, '/ego/safety_node: inputs')
    assert adherence.level == 1 and 'friction_estimate: stale' in adherence.message and 'ignored' in adherence.message
    assert planner.value('mu_min_source') == 'default' and inputs.level == 0
    assert h.corrections[-1].f1_minus_b == pytest.approx(none_corr, abs=1.0)  # as before the estimate


def test_a_friction_estimate_in_the_wrong_frame_is_rejected_and_ignored(harness):
    h = harness

    def wrong_frame(t):
        h.feed(t)
        h.publish('friction_estimate', FrictionEstimate(t, 0.3, 1.0, 100.0, frame_id='map'))

    NodeHarness.advance(h, 0.3, 0.01, each_step=wrong_frame)
    adherence, planner = _adherence_and_planner(h)
    assert adherence.level == 1 and 'invalid message rejected' in adherence.message, adherence.message
    assert planner.level == 0 and planner.value('mu_min_source') == 'default'
