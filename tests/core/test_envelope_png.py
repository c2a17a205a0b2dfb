"""``nonplanar-envelope --png``: the plot says where it clips the envelope (issue 17).

The envelope is V_CAP (100 m/s) wherever nothing binds (the straights), far above the binding stretches; the plot
draws it up to ``png_clip_speed`` and must say so: the clipped stations shaded, the legend naming the clip speed
and the count. The figure's data are compared with the CLI's JSON for the same arguments.
"""

from __future__ import annotations

import io
import json
from contextlib import redirect_stdout

import matplotlib
import numpy as np
import pytest

from nonplanar_safety.cli import envelope_cli

matplotlib.use('Agg')


def _json(argv: list[str], code: int = envelope_cli.EXIT_OK) -> dict:
    stdout = io.StringIO()
    with redirect_stdout(stdout):
        assert envelope_cli.main([*argv, '--json']) == code
    return json.loads(stdout.getvalue())


@pytest.fixture(scope='module')
def uturn() -> dict:
    return _json(['--road', 'uturn', '--v0', '20'])


def test_png_is_written(uturn, tmp_path):
    png = tmp_path / 'envelope.png'
    with redirect_stdout(io.StringIO()):
        assert envelope_cli.main(['--road', 'uturn', '--v0', '20', '--png', str(png)]) == envelope_cli.EXIT_OK
    assert matplotlib.image.imread(png).shape[:2] == (400, 800)  # figsize 8 x 4 in at matplotlib's 100 dpi


def test_the_plot_shades_and_counts_the_clipped_stations(uturn):
    """uturn: lowest v_max 11.53 m/s (the turn), so the clip is 1.5 x 11.53 + 10 = 27.3 m/s (the profile starts at
    20 m/s, below 27.3 / 1.1); every station of the straights is at V_CAP, above it."""
    v_max = np.asarray(uturn['stations']['v_max'])
    clip = envelope_cli.png_clip_speed(uturn)
    assert clip == pytest.approx(1.5 * v_max.min() + 10.0, abs=1e-12)
    clipped = v_max > clip
    assert clipped.any() and not clipped.all()
    assert np.all(v_max[clipped] == envelope_cli.V_CAP)  # on this road only the unbound stations are clipped
    fig = envelope_cli.envelope_figure(uturn)
    try:
        ax = fig.axes[0]
        lines = {line.get_gid(): line for line in ax.get_lines()}
        # the drawn envelope is the JSON's, cut at the clip and exact elsewhere
        np.testing.assert_array_equal(lines['envelope'].get_xdata(), uturn['stations']['s'])
        np.testing.assert_array_equal(lines['envelope'].get_ydata(), np.minimum(v_max, clip))
        np.testing.assert_array_equal(lines['profile'].get_ydata(), uturn['profile']['v'])
        assert [c.get_gid() for c in ax.collections] == ['clipped']
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        n = int(np.count_nonzero(clipped))
        assert any(f'above {clip:.1f} m/s' in t and f'{n} stations' in t and 'nothing binds' in t for t in texts), texts
    finally:
        matplotlib.pyplot.close(fig)


def test_a_profile_faster_than_the_clip_raises_it():
    """From 40 m/s the profile's top speed is above 27.3 m/s: the clip rises to 1.1 x 40 m/s, so that the envelope is
    never drawn below the profile where it is in fact above it. (40 m/s cannot be braked to the turn's limit: the
    profile is the best achievable braking, exit code 1, the JSON printed all the same.)"""
    out = _json(['--road', 'uturn', '--v0', '40'], code=envelope_cli.EXIT_NOT_OPTIMAL)
    assert max(out['profile']['v']) == pytest.approx(40.0, abs=1e-6)
    assert envelope_cli.png_clip_speed(out) == pytest.approx(1.1 * 40.0, abs=1e-5)


def test_nothing_clipped_nothing_shaded():
    """An envelope that binds everywhere (here written by hand: 10-12 m/s at every station) is drawn unclipped and
    without the shading or its legend entry."""
    s = np.arange(0.0, 50.0, 1.0)
    v_max = 10.0 + 2.0 * np.sin(s / 10.0) ** 2
    out = {
        'road': 'hand-made',
        'road_model': 'nonplanar',
        'mu': 1.0,
        'v_cap': envelope_cli.V_CAP,
        'stations': {'s': s.tolist(), 'v_max': v_max.tolist(), 'binding': ['friction'] * len(s)},
        'profile': None,
    }
    fig = envelope_cli.envelope_figure(out)
    try:
        ax = fig.axes[0]
        np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), v_max)
        assert not any(c.get_gid() == 'clipped' for c in ax.collections)
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ['steady-state v_max']
    finally:
        matplotlib.pyplot.close(fig)


def test_the_plot_draws_the_lower_bound_and_shades_stations_without_a_safe_speed():
    """A window written by hand: v_min > 0 on some stations, none safe on others (v_min > v_max = 0). The lower bound
    is drawn where a speed is safe (NaN elsewhere), the unsafe stations are shaded, and the legend says both."""
    s = np.arange(0.0, 50.0, 1.0)
    v_max = np.full(s.shape, 40.0)
    v_min = np.where(s >= 10.0, 18.0, 0.0)
    safe = s < 40.0
    v_max[~safe], v_min[~safe] = 0.0, 25.0
    out = {
        'road': 'hand-made',
        'road_model': 'nonplanar',
        'mu': 1.0,
        'v_cap': envelope_cli.V_CAP,
        'stations': {
            's': s.tolist(),
            'v_min': v_min.tolist(),
            'v_max': v_max.tolist(),
            'binding': ['friction'] * len(s),
            'binding_min': ['friction'] * len(s),
            'safe': safe.tolist(),
        },
        'profile': None,
    }
    assert envelope_cli.png_clip_speed(out) == pytest.approx(1.5 * 40.0 + 10.0)  # the unsafe zeros do not count
    fig = envelope_cli.envelope_figure(out)
    try:
        ax = fig.axes[0]
        lines = {line.get_gid(): line for line in ax.get_lines()}
        np.testing.assert_array_equal(lines['envelope_min'].get_ydata(), np.where(safe, v_min, np.nan))
        assert [c.get_gid() for c in ax.collections] == ['no_safe_speed']
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        assert texts == [
            'steady-state v_max',
            'steady-state v_min (below it the car slides)',
            'no safe speed (10 stations)',
        ]
    finally:
        matplotlib.pyplot.close(fig)
