"""nonplanar-demo's real-map cases (issue 14): CARLA Town06, highway road 18 -> junction 436 (road 445) -> road 9,
and CARLA Town07, over a crest (roads 21, 39, 57) and through junction 566 (road 579) to road 58.

The shipped maps, the cases' routes and speeds (checked against the XML and closed forms), the CLI's case
selection, and the closed loops recorded to MCAP: the bags replay, the car drives past the junctions' connecting
roads, and keeps control with the safety system. On Town06 that last check does not hold: it is a strict xfail
naming the cause measured (a strict xfail fails once its cause is fixed: the marker is removed then).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from nonplanar_bringup.demo import (
    MAP_CASE_NAMES,
    TOWN06_CASE_NAMES,
    TOWN06_MAP,
    TOWN06_ROUTE,
    TOWN06_SPEED,
    TOWN07_CASE_NAMES,
    TOWN07_MAP,
    TOWN07_ROUTE,
    TOWN07_SPEED,
    main,
    map_cases,
    run_demo_case,
    summarize_bag,
)

ROOT = Path(__file__).resolve().parents[2]
BRINGUP = ROOT / 'ros2_ws/src/nonplanar_bringup'
SHIPPED = BRINGUP / 'config/maps'
TEST_MAPS = ROOT / 'tests/data/maps'
TOWN06 = TEST_MAPS / TOWN06_MAP
#: Town07 is in the tests only as shipped (its byte-identity with the Scenic repository's file: the hash below)
TOWN07 = SHIPPED / TOWN07_MAP
TOWN07_SHA256 = 'be730652769e993e27f748ba5793dba9e49d299205146a7a8db0bcd17af877bf'

#: Standard gravity [m/s^2] (the envelope's, nonplanar_safety.road.surface.GRAVITY).
G = 9.80665
#: 1 mph [m/s] (exact by definition).
MPH = 0.44704
#: Road 445 -> 9: the turn's arc curvature [1/m] (road 9's <arc curvature>, the tighter of the two arcs).
TURN_CURVATURE = 2.5440340036456257e-2
#: The followed lane's centre, left of the route's y = 0 [m] (half of the 3.5 m lane).
LANE_CENTRE_Y = 1.75


def _xml_roads(path: Path = TOWN06) -> dict[str, ET.Element]:
    return {r.get('id'): r for r in ET.parse(path).getroot().findall('road')}


def test_shipped_map_is_the_public_town06_unmodified_with_its_licence_notice():
    shipped = SHIPPED / TOWN06_MAP
    assert shipped.read_bytes() == TOWN06.read_bytes()  # unmodified: the tests' copy is the Scenic repository's
    source = [ln for ln in (TEST_MAPS / 'SOURCES.txt').read_text().splitlines() if ln.startswith(TOWN06_MAP)]
    assert [ln for ln in (SHIPPED / 'SOURCES.txt').read_text().splitlines() if ln.startswith(TOWN06_MAP)] == source
    notice = (SHIPPED / 'README.md').read_text()
    for needed in ('CARLA Team', 'Creative Commons Attribution 4.0', 'https://creativecommons.org/licenses/by/4.0/'):
        assert needed in notice
    assert 'Unmodified' in notice
    # installed with the package (share/nonplanar_bringup/config/maps)
    setup = (BRINGUP / 'setup.py').read_text()
    assert "('share/' + package_name + '/config/maps', glob('config/maps/*'))" in setup


def test_shipped_town07_is_the_public_map_unmodified_with_its_licence_notice():
    import hashlib

    assert hashlib.sha256(TOWN07.read_bytes()).hexdigest() == TOWN07_SHA256
    assert f'{TOWN07_MAP}  <-  BerkeleyLearnVerify/Scenic @ ' in (SHIPPED / 'SOURCES.txt').read_text()
    notice = (SHIPPED / 'README.md').read_text()
    for needed in (TOWN07_MAP, TOWN07_SHA256, 'MIT', 'Computer Vision Center (CVC)', 'permission notice'):
        assert needed in notice


def _cases():
    return map_cases(str(TOWN06), str(TOWN07))


def test_map_cases_drive_a_route_through_a_junction_from_the_posted_limit():
    cases = _cases()
    assert tuple(c.name for c in cases) == MAP_CASE_NAMES == TOWN06_CASE_NAMES + TOWN07_CASE_NAMES
    cases = [c for c in cases if c.name in TOWN06_CASE_NAMES]
    assert [c.safety for c in cases] == [False, True]
    assert all(c.road == str(TOWN06) and c.road_params == TOWN06_ROUTE and c.driver == {} for c in cases)
    roads = _xml_roads()
    route = TOWN06_ROUTE.split()[0].removeprefix('road_id=').split(',')
    assert [roads[r].get('junction') for r in route] == ['-1', '436', '-1']  # through junction 436
    # the initial speed is road 18's posted limit, read from the XML here
    (speed,) = roads['18'].findall('type/speed')
    assert speed.get('unit') == 'mph'
    assert TOWN06_SPEED == pytest.approx(float(speed.get('max')) * MPH, rel=1e-12)
    assert all(c.speed == TOWN06_SPEED for c in cases)


def test_the_envelope_binds_in_the_junction_turn_at_the_closed_form_of_its_arc():
    """The steady-state v_max (as nonplanar-envelope computes it, lane centre, the simulated vehicle) on the flat
    arc is sqrt(mu g R) with R = 1 / kappa - 1.75 m (mu = 1). Tolerance 1e-3 relative: the vehicle's drag
    (0.4 N s^2/m^2 on 1500 kg) takes a_x^2 / (2 a_y) of the cone, 3e-5 of v here. The planar model gives the
    same envelope (the map has no elevation or bank on the route): why the cases have no planar run."""
    from nonplanar_safety.limits import select_surface, stage_coefficients, steady_state_limit
    from nonplanar_sim_bridge.scenario import cached_road, load_config

    case = _cases()[1]
    road = cached_road(case.road, case.road_params)
    s = np.arange(road.s_min, road.s_max, 0.5)
    y = road.lane_center_y(s)
    assert np.allclose(y, LANE_CENTRE_Y, atol=1e-9)
    vehicle = load_config()[0]
    v_max, planar = (
        np.asarray(steady_state_limit(stage_coefficients(select_surface(road, m), vehicle, s, y), v_cap=100.0)[0])
        for m in ('nonplanar', 'planar')
    )
    assert np.allclose(planar, v_max, rtol=1e-9)
    closed_form = math.sqrt(G * (1.0 / TURN_CURVATURE - LANE_CENTRE_Y))
    assert v_max.min() == pytest.approx(closed_form, rel=1e-3)
    assert v_max.min() < 0.7 * TOWN06_SPEED  # the posted limit is 50 % above what the turn allows
    lengths = {r: float(_xml_roads()[r].get('length')) for r in ('18', '445')}
    turn = s[v_max < 1.01 * v_max.min()]
    assert turn.min() < lengths['18'] + lengths['445'] < turn.max()  # the binding arc spans the junction's exit


def test_cases_option_rejects_an_unknown_case_by_name(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(['--out', str(tmp_path), '--cases', 'town06_nosuch'])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--cases: unknown case 'town06_nosuch'" in err and 'town06_safety' in err
    assert not list(tmp_path.iterdir())  # nothing run


# ---------------------------------------------------------------- closed loop, recorded


@pytest.fixture(scope='module')
def town06_runs(tmp_path_factory):
    """Both real-map cases run as the demo runs them (the full route: about 15 s of wall time each)."""
    out = tmp_path_factory.mktemp('town06')
    runs = {}
    for case in _cases():
        if case.name not in TOWN06_CASE_NAMES:
            continue
        bag = run_demo_case(case, out, compression='zstd')
        runs[case.name] = (bag, summarize_bag(bag, road=case.road, road_params=case.road_params))
    return runs


#: Measured 2026-12-17: the simulator's LossOfControlDetector takes the lane centre at y = 0
#: (nonplanar_sim_bridge/model.py builds it without ``lane_center``), and on this route the lane centre is at
#: y = 1.75 m: a lane departure at t = 0.001 s ends each run 1 s later, at s = 29 m, before the junction. With
#: the detector given ``lane_center=road.lane_offset``, both cases reach s = 131.7 m.
@pytest.mark.slow
def test_the_car_drives_past_the_junctions_connecting_road(town06_runs):
    lengths = {r: float(_xml_roads()[r].get('length')) for r in ('18', '445')}
    junction_exit = lengths['18'] + lengths['445']  # 126.1 m: the end of connecting road 445 on the route
    for name in TOWN06_CASE_NAMES:
        _, summary = town06_runs[name]
        # final s from the recorded sim/state; 1 m: well beyond the 10 ms sampling (0.3 m at 29 m/s)
        assert summary['final_s_m'] > junction_exit + 1.0, name


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="the car braked to 18.9 m/s (the lane-centre v_max at the planner's friction utilisation of 0.95 is "
    '19.19 m/s) slides out of the lane at 4.98 s: on this flat arc, entered without a transition curve, the '
    'simulated car and its proportional driver keep the lane only up to a utilisation of 0.84 (the ROS-free loop, '
    'nonplanar_sim_bridge.closed_loop, on the same route: kept at 0.84, lane departure at 0.85)',
)
def test_the_safety_system_keeps_control_through_the_junction(town06_runs):
    _, unassisted = town06_runs['town06_unassisted']
    _, safety = town06_runs['town06_safety']
    assert unassisted['loss_of_control']  # the contrast: the posted limit is not a safe speed in the turn
    assert safety['max_intervention_N'] > 1000.0
    assert not safety['loss_of_control'], safety['events']


@pytest.mark.slow
def test_the_safety_bag_replays(town06_runs):
    """``nonplanar-replay --check`` on the recorded bag: the safety core and the EBD core re-run on the recorded
    inputs give the recorded outputs (its tolerances: 1 N, 0.5 N m)."""
    from nonplanar_safety.recording.replay import check_bag

    bag, _ = town06_runs['town06_safety']
    report = check_bag(bag)
    assert report.safety_cycles >= 10  # at least half a second of planning at 20 Hz (more once the run is long)
    assert report.ebd_cycles >= 50
    assert report.ok, report.mismatches[:3]


# ------------------------------------------------------------------------------- Town07: a crest and a junction
#: The route station where Town07 road 39 starts [m] (road 21's length).
ROAD39_START = 190.70841958491033
#: The followed lane's centre, right of the route's y = 0 [m] (half of lane -1's 3.2 m).
LANE07_CENTRE_Y = -1.6


def _road39_record(kind: str, u: float) -> ET.Element:
    """Road 39's ``planView/geometry`` (kind 'geometry') or ``elevationProfile/elevation`` record at its s = u."""
    path = 'planView/geometry' if kind == 'geometry' else 'elevationProfile/elevation'
    records = _xml_roads(TOWN07)['39'].findall(path)
    return [r for r in records if float(r.get('s')) <= u][-1]


def test_town07_cases_drive_a_route_over_a_crest_and_through_a_junction_from_the_posted_limit():
    cases = [c for c in _cases() if c.name in TOWN07_CASE_NAMES]
    assert [(c.safety, c.road_model) for c in cases] == [(False, 'nonplanar'), (True, 'nonplanar'), (True, 'planar')]
    assert all(c.road == str(TOWN07) and c.road_params == TOWN07_ROUTE and c.driver == {} for c in cases)
    roads = _xml_roads(TOWN07)
    route = TOWN07_ROUTE.split()[0].removeprefix('road_id=').split(',')
    assert [roads[r].get('junction') for r in route] == ['-1', '-1', '-1', '566', '-1']
    assert float(roads['21'].get('length')) == pytest.approx(ROAD39_START, abs=1e-9)
    (speed,) = roads['21'].findall('type/speed')
    assert speed.get('unit') == 'mph'
    assert TOWN07_SPEED == pytest.approx(float(speed.get('max')) * MPH, rel=1e-12)


def test_town07_crest_lowers_the_limit_as_the_closed_form_of_its_normal_load_says():
    """At road 39's crest the steady-state v_max of the nonplanar model (as nonplanar-envelope computes it, lane
    centre, the simulated vehicle, mu = 1) is the closed form of a car on a crest in a turn, from the XML: along
    the lane (1 + k y_c longer per metre of s than the reference line, k road 39's arc), the elevation record's
    grade z' and curvature z'' give the slope angle g (tan g = z' / (1 + k y_c)) and the normal curvature k_v; the
    lane's horizontal curvature k_h = 1 / (1 / k - y_c) is cos^2 g k_h on the sloped surface; the centre of mass,
    com_height h above the road, drives on a path of curvatures k / (1 + h k_v). Steady state (v_dot = 0) needs
    (g sin g + c_d v^2 / m)^2 + (v^2 k_h')^2 = (mu (g cos g - v^2 k_v'))^2, a quadratic in v^2. Tolerance 1e-3
    relative: the closed form is exact for these circles and lines (measured 4e-5). The planar model gives
    sqrt(g / k_h) there (1e-3: drag), and the crest takes a fifth off it."""
    from nonplanar_safety.limits import select_surface, stage_coefficients, steady_state_limit
    from nonplanar_sim_bridge.scenario import cached_road, load_config

    case = [c for c in _cases() if c.name == 'town07_safety'][0]
    road = cached_road(case.road, case.road_params)
    vehicle = load_config()[0]
    s = np.arange(ROAD39_START + 0.25, ROAD39_START + 16.3, 0.05)  # road 39
    y = road.lane_center_y(s)
    assert np.allclose(y, LANE07_CENTRE_Y, atol=1e-9)
    v_n, v_p = (
        np.asarray(steady_state_limit(stage_coefficients(select_surface(road, m), vehicle, s, y), v_cap=100.0)[0])
        for m in ('nonplanar', 'planar')
    )
    k = int(np.argmin(v_n))
    u = float(s[k]) - ROAD39_START
    el = _road39_record('elevation', u)
    _, b, c, d = (float(el.get(key)) for key in 'abcd')
    du = u - float(el.get('s'))
    kappa = float(_road39_record('geometry', u).find('arc').get('curvature'))
    stretch = 1.0 - kappa * LANE07_CENTRE_Y  # metres of lane per metre of s
    dz = (b + 2 * c * du + 3 * d * du**2) / stretch
    k_v = -(2 * c + 6 * d * du) / stretch**2 / (1.0 + dz**2) ** 1.5  # > 0: a crest
    cos_g, sin_g = 1.0 / math.sqrt(1.0 + dz**2), dz / math.sqrt(1.0 + dz**2)
    k_h = 1.0 / (1.0 / kappa - LANE07_CENTRE_Y)
    com = 1.0 / (1.0 + vehicle.com_height * k_v)
    k_v_com, k_g_com = k_v * com, k_h * cos_g**2 * com
    drag = vehicle.drag_coefficient / vehicle.mass
    g_n, g_t = vehicle.mu * G * cos_g, G * sin_g
    # (drag^2 + k_g^2 - mu^2 k_v^2) w^2 + 2 (g_t drag + mu g_n k_v) w + g_t^2 - g_n^2 = 0 in w = v^2
    qa = drag**2 + k_g_com**2 - (vehicle.mu * k_v_com) ** 2
    qb = 2.0 * (g_t * drag + vehicle.mu * g_n * k_v_com)
    qc = g_t**2 - g_n**2
    w = (-qb + math.sqrt(qb**2 - 4.0 * qa * qc)) / (2.0 * qa)
    assert k_v > 0.02  # a crest of less than 50 m radius
    assert v_n[k] == pytest.approx(math.sqrt(w), rel=1e-3)
    assert v_p[k] == pytest.approx(math.sqrt(G / k_h), rel=1e-3)
    assert v_n[k] < 0.8 * v_p[k]
    assert v_n[k] < TOWN07_SPEED  # the posted limit is above it


@pytest.fixture(scope='module')
def town07_runs(tmp_path_factory):
    """The three Town07 cases run as the demo runs them (30 s of sim time: about 45 s of wall time each)."""
    out = tmp_path_factory.mktemp('town07')
    runs = {}
    for case in _cases():
        if case.name in TOWN07_CASE_NAMES:
            bag = run_demo_case(case, out, compression='zstd')
            runs[case.name] = (bag, summarize_bag(bag, road=case.road, road_params=case.road_params))
    return runs


def _station_at(bag: Path, t_s: float) -> float:
    """The recorded sim/state's s [m] at the first state at or after sim time ``t_s``."""
    from nonplanar_msgs_py import VehicleGroundTruth
    from nonplanar_safety.recording.bag import read_contract

    states = [v for _, v in read_contract(bag, {'sim_state': VehicleGroundTruth}, namespace='/ego')['sim_state']]
    return next(v.s for v in states if v.stamp_ns * 1e-9 >= t_s)


#: [m] the route station of the end of junction 566's connecting road 579 (roads 21, 39, 57, 579 summed)
TOWN07_JUNCTION_EXIT = 302.0


@pytest.mark.slow
def test_town07_without_the_safety_system_the_car_lifts_a_wheel_on_the_crest(town07_runs):
    """Measured 2026-12-17: the inner rear wheel lifts at 17.49 s, s = 199.5 m (14 m/s on the 12 m/s crest), the car
    leaves its lane 0.4 s later and never reaches the junction."""
    bag, summary = town07_runs['town07_unassisted']
    assert summary['loss_of_control'] and summary['loss_of_control_kind'] == 'wheel_lift', summary['events']
    s_lift = _station_at(bag, summary['loss_of_control_time_s'])
    assert ROAD39_START < s_lift < ROAD39_START + 16.6  # on road 39, at its crest
    assert summary['final_s_m'] < TOWN07_JUNCTION_EXIT


@pytest.mark.slow
def test_town07_the_safety_system_keeps_control_over_the_crest_and_through_the_junction(town07_runs):
    """Both road models keep control; the nonplanar one brakes less and keeps more margin (measured 2026-12-17:
    739 N against 3358 N of braking, least wheel load 383 N against 136 N, sideslip 3.5 against 7.0 degrees): the
    planar model brakes for road 39's first arc, which it takes as flat, where the sag before the crest presses the
    car onto the road (the nonplanar limit there is above the car's speed), does not know the crest after it, and
    arrives there 1.25 m/s faster (13.24 m/s, the nonplanar model 11.99 m/s)."""
    _, nonplanar = town07_runs['town07_safety']
    _, planar = town07_runs['town07_planar']
    for summary in (nonplanar, planar):
        assert not summary['loss_of_control'], summary['events']
        assert summary['final_s_m'] > TOWN07_JUNCTION_EXIT + 1.0
        assert summary['max_intervention_N'] > 300.0  # it braked: the driver does not
    assert nonplanar['max_intervention_N'] < planar['max_intervention_N']
    assert nonplanar['min_wheel_load_N'] > planar['min_wheel_load_N']
    assert nonplanar['max_abs_sideslip_deg'] < planar['max_abs_sideslip_deg']


@pytest.mark.slow
def test_town07_safety_bag_replays(town07_runs):
    from nonplanar_safety.recording.replay import check_bag

    bag, _ = town07_runs['town07_safety']
    report = check_bag(bag)
    assert report.safety_cycles >= 100  # 30 s of planning at 20 Hz, most of it recorded
    assert report.ebd_cycles >= 500
    assert report.ok, report.mismatches[:3]
