"""The nonplanar-envelope CLI, run in-process (main(argv)) with captured stdout/stderr.

Tolerances: the profile is compared to the envelope with 2e-3 m/s (solver accuracy ~1e-6 m/s);
"enters the turn at the turn's limit" means within 2e-3 m/s of the steady-state limit.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.cli.envelope_cli import main
from nonplanar_safety.planner import BrakingPlanner
from nonplanar_safety.road import GRAVITY as g

V_TOL = 2e-3  # [m/s]


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_uturn_profile_starts_at_v0_stays_below_envelope_and_enters_turn_at_limit(capsys):
    code, out, _ = _run(capsys, '--road', 'uturn', '--v0', '20', '--json')
    assert code == 0
    data = json.loads(out)
    st, prof = data['stations'], data['profile']
    assert set(st) == {'s', 'v_min', 'v_max', 'binding', 'binding_min', 'safe', 'mu', 'mu_source'}
    assert all(st['safe']) and not any(st['v_min'])  # the U-turn holds at standstill: v_min = 0 everywhere
    assert {'l', 's', 'v', 'v_dot', 'F1_minus_B'} <= set(prof)
    s, v_max = np.array(st['s']), np.array(st['v_max'])
    ps, pv = np.array(prof['s']), np.array(prof['v'])
    assert prof['status'] == 'optimal'
    assert pv[0] == pytest.approx(20.0, abs=1e-9)
    # Never above the envelope, read at the station at or before each stage (the U-turn's envelope is
    # piecewise constant: 100 m/s (cap) on the straights, the turn limit from the arc start s = 60 m on,
    # with a station exactly at 60 m).
    env = v_max[np.searchsorted(s, ps, side='right') - 1]
    assert np.all(pv <= env + V_TOL)
    turn = v_max < 50.0
    v_turn = v_max[turn].min()
    s_entry = s[turn][0]
    assert v_turn == pytest.approx(11.526, abs=1e-3)  # off-camber closed form, see test_limits
    assert st['binding'][int(np.argmax(turn))] == 'friction'
    first_in_turn = np.argmax(ps >= s_entry)
    assert pv[first_in_turn] == pytest.approx(v_turn, abs=V_TOL)
    assert np.all(np.array(prof['F1_minus_B'])[ps < s_entry - 2.0] < 0.0)  # intervention before the turn


def test_planar_model_reports_flat_limit(capsys):
    code, out, _ = _run(capsys, '--road', 'uturn', '--road-model', 'planar', '--json')
    assert code == 0
    data = json.loads(out)
    assert data['profile'] is None
    assert min(data['stations']['v_max']) == pytest.approx(math.sqrt(g * 25.0), abs=1e-6)


def test_mu_and_vehicle_file_and_params(capsys, tmp_path):
    """Flat turn: v_max = sqrt(mu g R); mu from --mu overrides the file's value."""
    path = tmp_path / 'car.yaml'
    path.write_text('vehicle:\n  mass: 1200.0\n  mu: 0.5\n')
    args = ['--road', 'flat_turn', '--road-param', 'radius=40', '--road-param', 'spiral_length=0', '--json']
    code, out, _ = _run(capsys, *args, '--vehicle', str(path))
    assert code == 0
    assert min(json.loads(out)['stations']['v_max']) == pytest.approx(math.sqrt(0.5 * g * 40), rel=1e-9)
    code, out, _ = _run(capsys, *args, '--vehicle', str(path), '--mu', '0.8', '--vehicle-param', 'com_height=0.5')
    assert code == 0
    data = json.loads(out)
    assert data['mu'] == 0.8
    assert min(data['stations']['v_max']) == pytest.approx(math.sqrt(0.8 * g * 40), rel=1e-9)


def test_text_table_and_png(capsys, tmp_path):
    png = tmp_path / 'env.png'
    code, out, _ = _run(capsys, '--road', 'uturn', '--v0', '15', '--stages', '40', '--png', str(png))
    assert code == 0
    assert 'minimum steady-state safe speed 11.53 m/s' in out
    assert 'braking profile: status optimal' in out
    assert png.stat().st_size > 1000


@pytest.mark.parametrize(
    'argv, needle',
    [
        (['--road', 'nowhere'], 'unknown road'),
        (['--road', 'uturn', '--road-param', 'radius=abc'], 'radius'),
        (['--road', 'uturn', '--road-param', 'radius'], 'key=value'),
        (['--road', 'uturn', '--vehicle-param', 'mass=-3'], 'mass'),
        (['--road', 'uturn', '--vehicle-param', 'wings=2'], 'wings'),
        (['--road', 'uturn', '--vehicle', '/nonexistent/car.yaml'], 'vehicle parameter file'),
        (['--road', 'uturn', '--mu', 'nan'], 'mu'),
        (['--road', 'uturn', '--v0', '-1'], 'v0'),
        (['--road', 'uturn', '--v0', '10', '--stages', '1'], 'n_stages'),
        (['--road', 'uturn', '--v0', '10', '--horizon', '-5'], 'horizon'),
        (['--road', 'uturn', '--ds', '0'], 'ds'),
        (['--road', 'uturn', '--road-model', 'curved'], 'road-model'),
        (['--v0', '10'], 'road'),
    ],
)
def test_bad_input_exits_2_with_message(capsys, argv, needle):
    code, out, err = _run(capsys, *argv)
    assert code == 2
    assert out == ''
    assert needle in err


#: The issue's command: 2000 stages over 200 m (an offline size; the node stops at 1000 stages).
LARGEST = ['--road', 'uturn', '--v0', '20', '--mu', '0.8', '--stages', '2000', '--horizon', '200', '--json']


def test_default_has_no_deadline_and_solves_the_largest_problem_optimal(capsys, monkeypatch):
    """Issue 19: the offline CLI must not depend on the machine's load. At the issue's N (2000 stages) a solve
    takes ~0.2 s idle, longer on a loaded machine, and it always hit the node's 50 ms; the planner gets no
    wall-clock limit (checked on the settings it is built with: the load itself cannot be asserted), the
    profile is optimal and the exit code says so."""
    from nonplanar_safety import planner as planner_module

    built = []

    def planner(*args, **kwargs):
        p = BrakingPlanner(*args, **kwargs)
        built.append(p.settings)
        return p

    monkeypatch.setattr(planner_module, 'BrakingPlanner', planner)  # compute() imports it when it runs
    code, out, err = _run(capsys, *LARGEST)
    assert code == 0, err
    assert [s.time_limit for s in built] == [None]
    prof = json.loads(out)['profile']
    assert prof['status'] == 'optimal', prof['message']
    assert err == ''


def test_a_missed_time_limit_exits_1_and_still_prints_the_fallback_profile(capsys):
    """--time-limit 1 ms at 1000 stages: Clarabel needs ~25 ms, so the solve ends in MaxTime; the JSON is
    printed with status time_limit and the fallback named, stderr says why, exit code 1."""
    code, out, err = _run(capsys, *LARGEST, '--time-limit', '0.001')
    assert code == 1
    prof = json.loads(out)['profile']
    assert prof['status'] == 'time_limit'
    assert 'constant-braking fallback' in prof['message']  # no previous plan; coasting is not safe here
    assert 'time_limit' in err and 'nonplanar-envelope' in err


def test_an_infeasible_start_exits_1(capsys):
    """25 m/s 10 m before the U-turn (limit 11.5 m/s): the soft fallback is a result, but not an optimal one."""
    road = ['--road', 'uturn', '--road-param', 'straight_before=10', '--road-param', 'bank_blend=5']
    code, out, err = _run(capsys, *road, '--v0', '25')
    assert code == 1
    assert 'braking profile: status soft_fallback' in out
    assert 'soft_fallback' in err


@pytest.mark.parametrize(
    ('value', 'needle'),
    [('0', "'time_limit' must be"), ('-1', "'time_limit' must be"), ('11', "'time_limit' must be"),
     ('nan', '--time-limit must be finite')],
)  # fmt: skip
def test_bad_time_limit_exits_2(capsys, value, needle):
    code, out, err = _run(capsys, '--road', 'uturn', '--v0', '10', '--time-limit', value)
    assert code == 2 and out == ''
    assert needle in err


VELODROME = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'xodr__velodrome.xodr'
#: A straight OpenDRIVE road on a crest with an 80 % grade (tan^-1 0.8 = 38.7 deg): at mu = 0.5 the car slides at
#: rest, and speed only unloads the tires on the crest: no speed is safe.
STEEP_CREST = """<?xml version='1.0' encoding='utf-8'?>
<OpenDRIVE>
  <header name="steep_crest" revMajor="1" revMinor="5"/>
  <road id="1" junction="-1" length="100.0">
    <planView><geometry s="0" x="0" y="0" hdg="0" length="100.0"><line/></geometry></planView>
    <elevationProfile><elevation s="0" a="0" b="0.8" c="-0.001" d="0"/></elevationProfile>
    <lanes><laneSection s="0">
      <center><lane id="0" type="none" level="false"/></center>
      <right><lane id="-1" type="driving" level="false"><width sOffset="0" a="3.0" b="0" c="0" d="0"/></lane></right>
    </laneSection></lanes>
  </road>
</OpenDRIVE>
"""


def test_velodrome_reports_the_speed_window(capsys):
    """60 degree bank at mu = 1 < tan(60 deg): on 354 of the 1001 stations (ds = 2 m) the car slides at rest, and
    the JSON gives v_min > 0 there (before: v_max = 0 on exactly these stations); the arc's v_min is the closed form
    of test_limits_window (18.143 m/s; up to 19.02 m/s where the spirals join the arc, steeply banked and less
    curved), nothing binds above it (v_max = V_CAP), and every station is safe."""
    code, out, _ = _run(capsys, '--road', str(VELODROME), '--ds', '2', '--json')
    assert code == 0
    st = json.loads(out)['stations']
    v_min, v_max = np.array(st['v_min']), np.array(st['v_max'])
    sliding = v_min > 0.0
    assert v_min.size == 1001 and np.count_nonzero(sliding) == 354
    s = np.array(st['s'])
    arc = (s > 607.31) & (s < 892.69)
    np.testing.assert_allclose(v_min[arc], 18.143, atol=1e-3)
    assert all(st['safe']) and np.all(v_max[sliding] == 100.0)
    assert {b for b, sl in zip(st['binding_min'], sliding, strict=True) if sl} == {'friction'}
    assert {b for b, sl in zip(st['binding_min'], sliding, strict=True) if not sl} == {'none'}
    code, out, _ = _run(capsys, '--road', str(VELODROME), '--ds', '2')
    assert code == 0
    assert 'minimum speed v_min > 0 on 354 of 1001 stations' in out
    assert '   700.0      1        18.14       100.00  none, friction\n' in out


def test_no_safe_speed_is_reported(capsys, tmp_path):
    """Where no speed is safe the JSON has v_min > v_max = 0 and safe false, the table says so per station, and the
    PNG shades the stations."""
    road = tmp_path / 'steep_crest.xodr'
    road.write_text(STEEP_CREST)
    code, out, _ = _run(capsys, '--road', str(road), '--mu', '0.5', '--ds', '25', '--json')
    assert code == 0
    st = json.loads(out)['stations']
    assert st['safe'] == [False] * 5 and st['v_max'] == [0.0] * 5
    assert all(lo > hi for lo, hi in zip(st['v_min'], st['v_max'], strict=True))
    code, out, _ = _run(capsys, '--road', str(road), '--mu', '0.5', '--ds', '25')
    assert code == 0
    assert 'no safe speed on 5 of 5 stations (first at s = 0.0 m: friction holds at no speed up to 100 m/s)' in out
    assert out.count('no safe speed\n') == 5 and 'minimum steady-state safe speed' not in out
