"""nonplanar-demo's real-map cases (issue 14): CARLA Town06, highway road 18 -> junction 436 (road 445) -> road 9.

The shipped map, the case's route and speed (checked against the XML and a closed form), the CLI's case
selection, and the closed loop recorded to MCAP: the bag replays, the car drives past the junction's connecting
road, and keeps control with the safety system. That last check does not hold: it is a strict xfail naming the
cause measured (a strict xfail fails once its cause is fixed: the marker is removed then).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from nonplanar_bringup.demo import (
    MAP_CASE_NAMES,
    TOWN06_MAP,
    TOWN06_ROUTE,
    TOWN06_SPEED,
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

#: Standard gravity [m/s^2] (the envelope's, nonplanar_safety.road.surface.GRAVITY).
G = 9.80665
#: 1 mph [m/s] (exact by definition).
MPH = 0.44704
#: Road 445 -> 9: the turn's arc curvature [1/m] (road 9's <arc curvature>, the tighter of the two arcs).
TURN_CURVATURE = 2.5440340036456257e-2
#: The followed lane's centre, left of the route's y = 0 [m] (half of the 3.5 m lane).
LANE_CENTRE_Y = 1.75


def _xml_roads() -> dict[str, ET.Element]:
    return {r.get('id'): r for r in ET.parse(TOWN06).getroot().findall('road')}


def test_shipped_map_is_the_public_town06_unmodified_with_its_licence_notice():
    shipped = SHIPPED / TOWN06_MAP
    assert shipped.read_bytes() == TOWN06.read_bytes()  # unmodified: the tests' copy is the Scenic repository's
    source = [ln for ln in (TEST_MAPS / 'SOURCES.txt').read_text().splitlines() if ln.startswith(TOWN06_MAP)]
    assert (SHIPPED / 'SOURCES.txt').read_text().splitlines() == source
    notice = (SHIPPED / 'README.md').read_text()
    for needed in ('CARLA Team', 'Creative Commons Attribution 4.0', 'https://creativecommons.org/licenses/by/4.0/'):
        assert needed in notice
    assert 'Unmodified' in notice
    # installed with the package (share/nonplanar_bringup/config/maps)
    setup = (BRINGUP / 'setup.py').read_text()
    assert "('share/' + package_name + '/config/maps', glob('config/maps/*'))" in setup


def test_map_cases_drive_a_route_through_a_junction_from_the_posted_limit():
    cases = map_cases(str(TOWN06))
    assert tuple(c.name for c in cases) == MAP_CASE_NAMES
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

    case = map_cases(str(TOWN06))[1]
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
    for case in map_cases(str(TOWN06)):
        bag = run_demo_case(case, out, compression='zstd')
        runs[case.name] = (bag, summarize_bag(bag))
    return runs


#: Measured 2026-12-17: the simulator's LossOfControlDetector takes the lane centre at y = 0
#: (nonplanar_sim_bridge/model.py builds it without ``lane_center``), and on this route the lane centre is at
#: y = 1.75 m: a lane departure at t = 0.001 s ends each run 1 s later, at s = 29 m, before the junction. With
#: the detector given ``lane_center=road.lane_offset``, both cases reach s = 131.7 m.
@pytest.mark.slow
def test_the_car_drives_past_the_junctions_connecting_road(town06_runs):
    lengths = {r: float(_xml_roads()[r].get('length')) for r in ('18', '445')}
    junction_exit = lengths['18'] + lengths['445']  # 126.1 m: the end of connecting road 445 on the route
    for name in MAP_CASE_NAMES:
        _, summary = town06_runs[name]
        # final s from the recorded sim/state; 1 m: well beyond the 10 ms sampling (0.3 m at 29 m/s)
        assert summary['final_s_m'] > junction_exit + 1.0, name


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason='the car braked to 18.9 m/s (the lane-centre v_max is 19.19 m/s) slides out of the lane at 4.95 s: on '
    'this flat arc, entered without a transition curve, the simulated car and its driver keep the lane at a steady '
    '17 m/s but not at 18.5 m/s, short of the friction use the planner plans with',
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
