"""Property-based tests (hypothesis): codecs round-trip random valid values exactly and reject random invalid ones
with CodecError; the operating limits on random smooth surfaces are exactly affine in (v^2, v_dot), the wheel loads
sum to the normal force F3, the static tire force balances gravity, and the steady-state limit is monotone in mu.

Bounded for CI: 30-40 examples per property, no deadline (the first example pays import/JIT costs), no database.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import nonplanar_msgs_py.codecs as codecs
from nonplanar_msgs_py import CodecError
from nonplanar_safety.limits import CONST, F3, V2, VDOT, evaluate, stage_coefficients, steady_state_limit
from nonplanar_safety.road import load_road
from nonplanar_safety.road.surface import GRAVITY, PlaneSurface
from nonplanar_safety.vehicle import VehicleParams

SETTINGS = settings(
    max_examples=40, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)

# ----------------------------------------------------------------------------- codec strategies

# builtin_interfaces/Time.sec is int32: stamps up to ~68 years of nanoseconds.
stamps = st.integers(min_value=0, max_value=(2**31 - 1) * 1_000_000_000)
finite = st.floats(min_value=-1e9, max_value=1e9, allow_nan=False, allow_infinity=False, width=64)
nonneg = st.floats(min_value=0.0, max_value=1e9, allow_nan=False, allow_infinity=False, width=64)
frames = st.text(st.characters(min_codepoint=33, max_codepoint=126), min_size=1, max_size=12)
texts = st.text(st.characters(min_codepoint=32, max_codepoint=0x2FFF, blacklist_categories=('Cs',)), max_size=12)


def vec(n, elements=finite):
    return st.lists(elements, min_size=n, max_size=n).map(lambda v: np.array(v, dtype=np.float64))


@st.composite
def unit_quaternions(draw):
    q = draw(vec(4, st.floats(min_value=-1.0, max_value=1.0, allow_nan=False, width=64)))
    norm = np.linalg.norm(q)
    return q / norm if norm > 0.1 else np.array([0.0, 0.0, 0.0, 1.0])


@st.composite
def increasing(draw, n):
    start = draw(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, width=64))
    steps = draw(vec(n - 1, st.floats(min_value=1e-3, max_value=100.0, allow_nan=False, width=64)))
    axis = start + np.concatenate([[0.0], np.cumsum(steps)])
    if not np.all(np.diff(axis) > 0):  # rounding of a large start can merge steps: use a clean grid then
        axis = start + np.arange(n, dtype=float)
    return axis


#: A stated adherence of a road patch node (the contract's range) or NaN (not stated).
adherence = st.floats(min_value=0.01, max_value=3.0, allow_nan=False, width=64) | st.just(float('nan'))


@st.composite
def road_patches(draw):
    ns, ny = draw(st.integers(2, 5)), draw(st.integers(2, 4))
    grid = {k: draw(vec(ns * ny * 3)).reshape(ns, ny, 3) for k in ('x', 'xs', 'xy', 'xss', 'xsy', 'xyy')}
    mu = draw(st.none() | vec(ns * ny, adherence).map(lambda v: v.reshape(ns, ny)))
    return codecs.RoadPatch(
        stamp_ns=draw(stamps), s=draw(increasing(ns)), y=draw(increasing(ny)), frame_id=draw(frames), mu=mu, **grid
    )


@st.composite
def friction_estimates(draw):
    mu = draw(st.floats(min_value=0.01, max_value=3.0, allow_nan=False, width=64))
    return codecs.FrictionEstimate(
        stamp_ns=draw(stamps),
        mu=mu,
        confidence=draw(st.floats(min_value=0.0, max_value=1.0, allow_nan=False, width=64)),
        distance=draw(st.floats(min_value=0.0, max_value=1e5, allow_nan=False, width=64)),
        mu_lower_bound=draw(st.floats(min_value=0.0, max_value=mu, allow_nan=False, width=64)),
        drop=draw(st.booleans()),
        frame_id=draw(frames),
    )


@st.composite
def diagnostic_entries(draw):
    return codecs.DiagnosticEntry(
        name=draw(texts.filter(bool)),
        level=draw(st.integers(0, 3)),
        message=draw(texts),
        hardware_id=draw(texts),
        values=tuple(draw(st.lists(st.tuples(texts, texts), max_size=3))),
    )


@st.composite
def speed_profiles(draw):
    n = draw(st.integers(1, 8))
    return codecs.SpeedProfile(*(draw(vec(n)) for _ in range(5)))


STRATEGIES = {
    codecs.RoadPatch: road_patches(),
    codecs.OdometryState: st.builds(
        codecs.OdometryState,
        stamp_ns=stamps,
        position=vec(3),
        orientation=unit_quaternions(),
        linear_velocity=vec(3),
        angular_velocity=vec(3),
        frame_id=frames,
        child_frame_id=frames,
        pose_covariance=vec(36),
        twist_covariance=vec(36),
    ),
    codecs.ImuSample: st.builds(
        codecs.ImuSample,
        stamp_ns=stamps,
        angular_velocity=vec(3),
        linear_acceleration=vec(3),
        frame_id=frames,
        orientation=st.none() | unit_quaternions(),
        angular_velocity_covariance=vec(9),
        linear_acceleration_covariance=vec(9),
    ),
    codecs.BrakePedal: st.builds(
        codecs.BrakePedal,
        stamp_ns=stamps,
        force=st.floats(min_value=-1e6, max_value=0.0, allow_nan=False, width=64),
        travel=st.floats(min_value=0.0, max_value=1.0, allow_nan=False, width=64),
        frame_id=frames,
    ),
    codecs.SteeringCommand: st.builds(
        codecs.SteeringCommand,
        stamp_ns=stamps,
        angle=st.floats(min_value=-1.0, max_value=1.0, allow_nan=False, width=64),
        frame_id=frames,
    ),
    codecs.BrakeCorrection: st.builds(
        codecs.BrakeCorrection, stamp_ns=stamps, f1_minus_b=finite, f1_target=finite, b_nominal=finite, frame_id=frames
    ),
    codecs.WheelBrakeCommand: st.builds(
        codecs.WheelBrakeCommand, stamp_ns=stamps, torque=vec(4, nonneg), frame_id=frames
    ),
    codecs.WheelGroundTruth: st.builds(
        codecs.WheelGroundTruth, stamp_ns=stamps, slip=vec(4), spin=vec(4), load=vec(4, nonneg), frame_id=frames
    ),
    codecs.TireForces: st.builds(
        codecs.TireForces, stamp_ns=stamps, fx=vec(4), fy=vec(4), fz=vec(4, nonneg), frame_id=frames
    ),
    codecs.VehicleGroundTruth: st.builds(
        codecs.VehicleGroundTruth,
        stamp_ns=stamps,
        s=finite,
        y=finite,
        theta_s=finite,
        sideslip=finite,
        speed=nonneg,
        yaw_rate=finite,
        steer=finite,
        slip_angle=vec(4),
        frame_id=frames,
    ),
    codecs.LossOfControlReport: st.builds(
        codecs.LossOfControlReport,
        stamp_ns=stamps,
        events=st.lists(
            st.builds(
                codecs.LossOfControlEntry,
                t_ns=stamps,
                kind=st.sampled_from(codecs.LOSS_OF_CONTROL_KINDS),
                value=finite,
                detail=texts,
            ),
            max_size=4,
        ).map(tuple),
    ),
    codecs.SpeedProfile: speed_profiles(),
    codecs.DiagnosticReport: st.builds(
        codecs.DiagnosticReport, stamp_ns=stamps, statuses=st.lists(diagnostic_entries(), max_size=3).map(tuple)
    ),
    codecs.ClockTime: st.builds(codecs.ClockTime, stamp_ns=stamps),
    codecs.FrictionEstimate: friction_estimates(),
}


def _message_codecs():
    """Every codec class of the contract (has to_msg and from_msg)."""
    return [
        getattr(codecs, n)
        for n in codecs.__all__
        if isinstance(getattr(codecs, n), type) and hasattr(getattr(codecs, n), 'from_msg')
    ]


def test_every_codec_has_a_strategy():
    assert set(_message_codecs()) == set(STRATEGIES), set(_message_codecs()) ^ set(STRATEGIES)


@pytest.mark.parametrize('codec', list(STRATEGIES), ids=lambda c: c.__name__)
def test_random_valid_values_round_trip_exactly(codec):
    @SETTINGS
    @given(STRATEGIES[codec])
    def check(value):
        assert type(value).from_msg(value.to_msg()) == value

    check()


# ----------------------------------------------------------------------------- invalid values

#: Numeric fields of each codec that must be finite (arrays and scalars), for NaN / wrong-shape injection.
NUMERIC_FIELDS = {
    codecs.RoadPatch: ('s', 'y', 'x', 'xs', 'xy', 'xss', 'xsy', 'xyy'),
    codecs.OdometryState: (
        'position',
        'orientation',
        'linear_velocity',
        'angular_velocity',
        'pose_covariance',
        'twist_covariance',
    ),
    codecs.ImuSample: (
        'angular_velocity',
        'linear_acceleration',
        'angular_velocity_covariance',
        'linear_acceleration_covariance',
    ),
    codecs.BrakePedal: ('force', 'travel'),
    codecs.SteeringCommand: ('angle',),
    codecs.BrakeCorrection: ('f1_minus_b', 'f1_target', 'b_nominal'),
    codecs.FrictionEstimate: ('mu', 'confidence', 'distance', 'mu_lower_bound'),
    codecs.WheelBrakeCommand: ('torque',),
    codecs.WheelGroundTruth: ('slip', 'spin', 'load'),
    codecs.TireForces: ('fx', 'fy', 'fz'),
    codecs.VehicleGroundTruth: ('s', 'y', 'theta_s', 'sideslip', 'speed', 'yaw_rate', 'steer', 'slip_angle'),
    codecs.SpeedProfile: ('l', 's', 'v', 'v_dot', 'f1_minus_b'),
}
FRAMED = [c for c in STRATEGIES if 'frame_id' in {f.name for f in dataclasses.fields(c)}]
BAD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def with_non_finite(draw):
    codec = draw(st.sampled_from(list(NUMERIC_FIELDS)))
    value = draw(STRATEGIES[codec])
    name = draw(st.sampled_from(NUMERIC_FIELDS[codec]))
    field = getattr(value, name)
    bad = draw(BAD_NUMBERS)
    if isinstance(field, np.ndarray):
        arr = field.copy()
        arr.flat[draw(st.integers(0, arr.size - 1))] = bad
        bad = arr
    return value, name, bad


@st.composite
def with_wrong_shape(draw):
    codec = draw(st.sampled_from([c for c, names in NUMERIC_FIELDS.items() if c is not codecs.SpeedProfile]))
    value = draw(STRATEGIES[codec])
    arrays = [n for n in NUMERIC_FIELDS[codec] if isinstance(getattr(value, n), np.ndarray)]
    if not arrays:  # scalar-only codecs: a vector where a number belongs
        name = draw(st.sampled_from(NUMERIC_FIELDS[codec]))
        return value, name, np.zeros(2)
    name = draw(st.sampled_from(arrays))
    arr = getattr(value, name)
    how = draw(st.sampled_from(['extra', 'missing', 'flat']))
    if how == 'extra':
        bad = np.concatenate([arr, arr[:1]], axis=0)
    elif how == 'missing' and arr.shape[0] > 1 and name not in ('s', 'y'):
        bad = arr[:-1]
    else:
        bad = arr.reshape(-1)[:-1] if arr.ndim == 1 else arr.reshape(-1)
    return value, name, bad


@SETTINGS
@given(with_non_finite())
def test_random_non_finite_field_raises_codec_error_naming_it(case):
    value, name, bad = case
    with pytest.raises(CodecError, match=name):
        dataclasses.replace(value, **{name: bad})


@SETTINGS
@given(with_wrong_shape())
def test_random_wrong_shape_raises_codec_error(case):
    value, name, bad = case
    with pytest.raises(CodecError):
        dataclasses.replace(value, **{name: bad})


@SETTINGS
@given(st.sampled_from(FRAMED).flatmap(lambda c: STRATEGIES[c]), st.sampled_from(['', ' ', '\t']))
def test_empty_frame_id_raises_codec_error(value, frame):
    with pytest.raises(CodecError, match='frame'):
        dataclasses.replace(value, frame_id=frame)


@SETTINGS
@given(st.sampled_from(list(NUMERIC_FIELDS)).flatmap(lambda c: STRATEGIES[c]), BAD_NUMBERS, st.data())
def test_non_finite_in_the_ros_message_is_rejected_by_from_msg(value, bad, data):
    """The same on the wire side: poke one float of the encoded message; from_msg raises CodecError."""
    from fault_util import float_paths, poked

    msg = value.to_msg()
    if isinstance(value, codecs.RoadPatch):  # floats live in the PointCloud2 data
        raw = np.frombuffer(bytes(msg.data), dtype='<f8').copy()
        raw[data.draw(st.integers(0, raw.size - 1))] = bad
        msg.data = raw.tobytes()
    else:
        # Fields the codec decodes: ImuSample ignores orientation_covariance (only its 'no orientation' flag).
        paths = [p for p in float_paths(msg) if 'orientation_covariance' not in p and 'orientation.' not in p]
        if isinstance(value, codecs.ImuSample) and value.orientation is not None:
            paths += [p for p in float_paths(msg) if p.startswith('orientation.')]
        if isinstance(value, codecs.OdometryState):
            paths += [p for p in float_paths(msg) if '.orientation.' in p]
        for attr in ('position', 'velocity', 'effort', 'data'):  # JointState / Float64MultiArray sequences
            seq = getattr(msg, attr, None)
            if seq is not None and not hasattr(seq, 'get_fields_and_field_types') and len(seq):
                paths += [f'{attr}[{i}]' for i in range(len(seq))]
        paths = sorted(set(paths))
        msg = poked(msg, data.draw(st.sampled_from(paths)), bad)
    with pytest.raises(CodecError):
        type(value).from_msg(msg)


# ----------------------------------------------------------------------------- core: operating limits


@st.composite
def surfaces(draw):
    """(surface, s range) on random smooth roads: inclined planes, banked/off-camber turns, crests."""
    kind = draw(st.sampled_from(['plane', 'banked_turn', 'crest']))
    if kind == 'plane':
        a = draw(st.floats(-math.pi, math.pi))
        gs, gy = draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.3, 0.3))
        u = (math.cos(a), math.sin(a), gs)
        w = (-math.sin(a), math.cos(a), gy)
        return PlaneSurface(u=u, w=w), (0.0, 100.0)
    if kind == 'banked_turn':
        radius = draw(st.floats(20.0, 200.0))
        angle = draw(st.floats(30.0, 180.0))
        # The two clothoids turn by spiral_length / radius together, which must stay below the total angle;
        # lengths below 1e-6 m are refused by the road library (a denormal one would give NaN geometry).
        longest = min(20.0, 0.9 * radius * math.radians(angle))
        params = {
            'radius': radius,
            'angle_deg': angle * draw(st.sampled_from([-1.0, 1.0])),
            'cross_slope': draw(st.floats(-0.3, 0.3)),
            'spiral_length': draw(st.sampled_from([0.0]) | st.floats(0.5, longest)),
        }
        road = load_road('banked_turn', params)
    else:
        road = load_road('crest', {'radius': draw(st.floats(50.0, 500.0)), 'length': draw(st.floats(40.0, 200.0))})
    return road, (road.s_min, road.s_max)


@st.composite
def vehicles(draw):
    return VehicleParams().replace(
        mass=draw(st.floats(800.0, 3000.0)),
        com_height=draw(st.floats(0.3, 0.9)),
        mu=draw(st.floats(0.2, 1.5)),
        drag_coefficient=draw(st.floats(0.0, 0.6)),
        lift_coefficient=draw(st.floats(-0.3, 0.6)),
    )


@st.composite
def limit_cases(draw):
    surface, (lo, hi) = draw(surfaces())
    vehicle = draw(vehicles())
    n = draw(st.integers(1, 6))
    s = np.array([lo + (hi - lo) * draw(st.floats(0.0, 0.999)) for _ in range(n)])
    y = np.array([draw(st.floats(-1.5, 1.5)) for _ in range(n)])
    stage = {
        'theta_s': draw(st.floats(-0.3, 0.3)),
        'beta': draw(st.floats(-0.1, 0.1)),
        'kappa_s': draw(st.floats(-0.02, 0.02)),
        'kappa_beta': draw(st.floats(-0.01, 0.01)),
    }
    return surface, vehicle, s, y, stage


@SETTINGS
@given(
    limit_cases(),
    st.tuples(st.floats(0.0, 2500.0), st.floats(-12.0, 6.0)),
    st.tuples(st.floats(0.0, 2500.0), st.floats(-12.0, 6.0)),
    st.floats(0.0, 1.0),
)
def test_coefficients_are_exactly_affine_and_loads_sum_to_F3(case, a, b, lam):
    surface, vehicle, s, y, stage = case
    c = stage_coefficients(surface, vehicle, s, y, **stage)
    mg = vehicle.mass * GRAVITY
    mid = (lam * a[0] + (1 - lam) * b[0], lam * a[1] + (1 - lam) * b[1])
    Fa, La = evaluate(c, *a)
    Fb, Lb = evaluate(c, *b)
    Fm, Lm = evaluate(c, *mid)
    # Affine: the midpoint value equals the interpolation. Tolerance: 1e-9 m g (float64 round-off of sums of
    # terms up to ~ (v^2 / R) m ~ 100 m g at most is ~1e-12 m g; 1e-9 leaves room and still catches any
    # nonlinearity, which would show at the percent level for these ranges).
    np.testing.assert_allclose(Fm, lam * Fa + (1 - lam) * Fb, rtol=0, atol=1e-9 * mg)
    np.testing.assert_allclose(Lm, lam * La + (1 - lam) * Lb, rtol=0, atol=1e-9 * mg)
    # The four wheel loads sum to the normal force F3, column by column (same round-off tolerance).
    np.testing.assert_allclose(c.loads.sum(axis=1), c.F[:, F3, :], rtol=0, atol=1e-9 * mg)
    np.testing.assert_allclose(Lm.sum(axis=1), Fm[:, F3], rtol=0, atol=1e-9 * mg)
    # At rest (v = 0, v_dot = 0) the tire force balances gravity: |F| = m g exactly (rotation preserves length).
    np.testing.assert_allclose(np.linalg.norm(c.F[:, :, CONST], axis=1), mg, rtol=1e-12)
    assert np.all(np.isfinite(c.F[:, :, [V2, VDOT]]))


@SETTINGS
@given(limit_cases(), st.floats(0.2, 1.4), st.floats(0.01, 0.5))
def test_steady_state_limit_is_monotone_in_mu(case, mu, dmu):
    surface, vehicle, s, y, stage = case
    lo = steady_state_limit(stage_coefficients(surface, vehicle.replace(mu=mu), s, y, **stage))[0]
    hi = steady_state_limit(stage_coefficients(surface, vehicle.replace(mu=mu + dmu), s, y, **stage))[0]
    # More adherence never lowers the safe speed (tolerance 1e-9 m/s: closed-form roots, float64 round-off).
    assert np.all(hi >= lo - 1e-9), (lo, hi)
