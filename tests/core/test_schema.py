"""The contract of ParamSchema, the validated-parameters base of every parameter dataclass.

A toy subclass pins each field kind and rejection kind with its message; the same rejections are then checked on
each family of real parameter classes (the safety core's, the simulator's, the sensor noise), with their error
class and owner word.
"""

from __future__ import annotations

import math
import re
from dataclasses import FrozenInstanceError, dataclass, field

import numpy as np
import pytest

from nonplanar_safety.ebd_params import EbdParams, EbdParamsError
from nonplanar_safety.schema import ParamSchema, field_meta, is_number
from nonplanar_safety.tracking import TrackingParams, TrackingParamsError
from nonplanar_safety.vehicle import VehicleParams, VehicleParamsError
from nonplanar_sim_bridge.driver import DriverParams
from nonplanar_sim_bridge.loc import LocParams
from nonplanar_sim_bridge.params import SimParams, SimParamsError, TireParams
from nonplanar_sim_bridge.sensors import SensorNoise, SensorNoiseError


class ToyError(ValueError):
    pass


class PartError(ValueError):
    pass


@dataclass(frozen=True)
class Part(ParamSchema, error=PartError, owner='part'):
    gain: float = field(default=1.0, metadata=field_meta('a gain [1]', 0.0, 2.0))


def _even(value):
    if not isinstance(value, int) or value % 2:
        raise ToyError(f'toy parameter even must be an even int, got {value!r}')
    return value


@dataclass(frozen=True)
class Toy(ParamSchema, error=ToyError, owner='toy'):
    length: float = field(default=1.0, metadata=field_meta('a length [m]', 0.5, 2.0, 'a toy size'))
    gap: float = field(default=0.1, metadata=field_meta('a gap [s]', 0.0, 1.0, lo_open=True))
    floor: float = field(default=0.0, metadata=field_meta('', -1.0, None))
    ceiling: float = field(default=0.0, metadata=field_meta('', None, 0.0))
    free: float = 3.0
    count: int = field(default=2, metadata=field_meta('a count [1]', 1, 10))
    flag: bool = True
    corners: tuple = field(default=(1.0, 1.0), metadata=field_meta('', 0.0, 5.0, labels=('left', 'right')))
    spread: tuple = field(default=(1.0, 1.0, 1.0), metadata=field_meta('', 0.0, None, broadcast=True))
    mode: str = field(default='a', metadata=field_meta(choices=('a', 'b')))
    name: str = 'toy'
    inner: Part = field(default_factory=Part)
    even: int = field(default=0, metadata=field_meta(convert=_even))

    def _check_relations(self) -> None:
        if self.floor > self.length:
            raise ToyError("toy parameter 'floor' must not exceed 'length'")


# ----------------------------------------------------------------------------- the kinds, on the toy


def test_defaults_are_accepted_and_converted():
    toy = Toy(length=1, count=3.0, corners=[1, 2], spread=2, inner={'gain': 1})
    assert toy.length == 1.0 and isinstance(toy.length, float)
    assert toy.count == 3 and isinstance(toy.count, int)
    assert toy.corners == (1.0, 2.0) and all(isinstance(c, float) for c in toy.corners)
    assert toy.spread == (2.0, 2.0, 2.0)
    assert toy.inner == Part(gain=1.0)
    assert Toy(inner=None).inner == Part()  # None: the nested defaults
    assert Toy(corners=np.array([1.0, 2.0])).corners == (1.0, 2.0)
    assert Toy(length=np.float32(1.5)).length == 1.5  # numpy scalars are numbers
    with pytest.raises(FrozenInstanceError):
        toy.length = 2.0


@pytest.mark.parametrize(
    ('kwargs', 'message'),
    [
        ({'length': 'x'}, "toy parameter 'length' must be a number, got 'x'"),
        ({'length': True}, "toy parameter 'length' must be a number, got True"),
        ({'length': None}, "toy parameter 'length' must be a number, got None"),
        ({'length': math.nan}, "toy parameter 'length' must be finite, got nan"),
        ({'free': -math.inf}, "toy parameter 'free' must be finite, got -inf"),
        ({'length': 3.0}, "toy parameter 'length' must be in [0.5, 2] (a toy size), got 3.0"),
        ({'length': 0.25}, "toy parameter 'length' must be in [0.5, 2] (a toy size), got 0.25"),
        ({'gap': 0.0}, "toy parameter 'gap' must be in (0, 1], got 0.0"),
        ({'floor': -2}, "toy parameter 'floor' must be >= -1, got -2.0"),
        ({'ceiling': 1e-9}, "toy parameter 'ceiling' must be <= 0, got 1e-09"),
        ({'count': 2.5}, "toy parameter 'count' must be an integer, got 2.5"),
        ({'count': False}, "toy parameter 'count' must be an integer, got False"),
        ({'count': 11}, "toy parameter 'count' must be in [1, 10], got 11"),
        ({'flag': 1}, "toy parameter 'flag' must be a bool, got 1"),
        ({'corners': (1.0,)}, "toy parameter 'corners' must be a sequence of 2 numbers (left, right), got (1.0,)"),
        ({'corners': 'ab'}, "toy parameter 'corners' must be a sequence of 2 numbers (left, right), got 'ab'"),
        ({'corners': 1.0}, "toy parameter 'corners' must be a sequence of 2 numbers (left, right), got 1.0"),
        ({'corners': {1.0, 2.0}}, "toy parameter 'corners' must be a sequence of 2 numbers"),
        ({'corners': (1.0, math.inf)}, "toy parameter 'corners'[1] (right) must be finite, got inf"),
        ({'corners': (1.0, True)}, "toy parameter 'corners'[1] (right) must be a number, got True"),
        ({'corners': (6.0, 1.0)}, "toy parameter 'corners'[0] (left) must be in [0, 5], got 6.0"),
        ({'spread': (1.0, -1.0, 1.0)}, "toy parameter 'spread'[1] must be >= 0, got -1.0"),
        ({'mode': 'c'}, "toy parameter 'mode' must be one of ('a', 'b'), got 'c'"),
        ({'name': 3}, "toy parameter 'name' must be a string, got 3"),
        ({'inner': 3}, "toy parameter 'inner' must be a Part or a mapping, got 3"),
        ({'inner': {'gain': 3.0}}, "toy parameter 'inner': part parameter 'gain' must be in [0, 2], got 3.0"),
        ({'inner': {'loss': 1.0}}, "toy parameter 'inner': unknown part parameter(s): loss"),
        ({'even': 3}, 'toy parameter even must be an even int, got 3'),
        ({'floor': 1.5, 'length': 1.0}, "toy parameter 'floor' must not exceed 'length'"),
    ],
)
def test_each_rejection_kind_raises_the_class_error_with_its_message(kwargs, message):
    with pytest.raises(ToyError, match=re.escape(message)):
        Toy(**kwargs)


def test_nested_errors_become_the_outer_class_error():
    with pytest.raises(ToyError) as info:
        Toy(inner={'gain': -1.0})
    assert not isinstance(info.value, PartError)


def test_from_mapping_takes_defaults_overrides_and_refuses_unknown_names():
    assert Toy.from_mapping({'length': 1.5}) == Toy(length=1.5)
    assert Toy.from_mapping(None) == Toy.from_mapping({}) == Toy()
    assert Toy.from_mapping({'length': 1.5}, length=0.5).length == 0.5  # overrides win
    assert Toy.from_mapping({'inner': {'gain': 0.5}}).inner.gain == 0.5
    with pytest.raises(ToyError, match=re.escape('unknown toy parameter(s): bar, foo')):
        Toy.from_mapping({'foo': 1, 'length': 1.0}, bar=2)
    with pytest.raises(ToyError, match=re.escape('unknown toy parameter(s): 1')):
        Toy.from_mapping({1: 2})
    with pytest.raises(ToyError, match=re.escape('toy parameters must be a mapping, got list')):
        Toy.from_mapping([('length', 1.0)])
    with pytest.raises(ToyError, match="'length' must be in"):
        Toy.from_mapping({'length': 9.0})


def test_replace_checks_again_and_refuses_unknown_names():
    toy = Toy()
    assert toy.replace(length=2) == Toy(length=2.0)
    with pytest.raises(ToyError, match=re.escape('unknown toy parameter(s): size')):
        toy.replace(size=1.0)
    with pytest.raises(ToyError, match="'gap' must be in"):
        toy.replace(gap=-1.0)


def test_read_yaml_names_the_owner_and_the_file(tmp_path):
    good = tmp_path / 'good.yaml'
    good.write_text('length: 1.5\n')
    assert Toy.read_yaml(good) == {'length': 1.5}
    (tmp_path / 'empty.yaml').write_text('')
    assert Toy.read_yaml(tmp_path / 'empty.yaml') is None
    with pytest.raises(ToyError, match='cannot read toy parameter file .*missing.yaml'):
        Toy.read_yaml(tmp_path / 'missing.yaml')
    (tmp_path / 'broken.yaml').write_text('a: [1\n')
    with pytest.raises(ToyError, match='cannot read toy parameter file'):
        Toy.read_yaml(tmp_path / 'broken.yaml')


def test_schema_read_back():
    limits = Toy.limits()
    assert limits == {
        'length': (0.5, 2.0),
        'gap': (0.0, 1.0),
        'floor': (-1.0, None),
        'ceiling': (None, 0.0),
        'count': (1, 10),
        'corners': (0.0, 5.0),
        'spread': (0.0, None),
    }
    assert Toy.descriptions()['length'] == 'a length [m]' and Toy.descriptions()['free'] == ''
    assert Toy.range_reasons()['length'] == 'a toy size'
    assert Toy.field_names()[:2] == ('length', 'gap')


def test_is_number():
    assert all(is_number(v) for v in (0, 1.5, np.float32(1), np.int64(2), math.inf))
    assert not any(is_number(v) for v in (True, np.bool_(True), '1', None, (1,), 1j))


# ----------------------------------------------------------------------------- the real families


@pytest.mark.parametrize(
    ('cls', 'kwargs', 'error', 'message'),
    [
        # the safety core
        (VehicleParams, {'mass': 'x'}, VehicleParamsError, "vehicle parameter 'mass' must be a number, got 'x'"),
        (VehicleParams, {'mass': True}, VehicleParamsError, "vehicle parameter 'mass' must be a number, got True"),
        (VehicleParams, {'mu': math.nan}, VehicleParamsError, "vehicle parameter 'mu' must be finite, got nan"),
        (
            VehicleParams,
            {'mass': 1e300},
            VehicleParamsError,
            "vehicle parameter 'mass' must be in [100, 50000] (a small car to a loaded truck), got 1e+300",
        ),
        (VehicleParams, {'lift_coefficient': -1.0}, VehicleParamsError, 'N of lift at 150 m/s: more than 0.9 x'),
        (EbdParams, {'osqp_max_iter': 2.5}, EbdParamsError, "EBD parameter 'osqp_max_iter' must be an integer"),
        (EbdParams, {'osqp_polishing': 0}, EbdParamsError, "EBD parameter 'osqp_polishing' must be a bool, got 0"),
        (
            EbdParams,
            {'torque_limits': (1.0, 2.0, 3.0)},
            EbdParamsError,
            "EBD parameter 'torque_limits' must be a sequence of 4 numbers (fl, fr, rl, rr)",
        ),
        (
            EbdParams,
            {'torque_limits': (1.0, 2.0, 3.0, -4.0)},
            EbdParamsError,
            "EBD parameter 'torque_limits'[3] (rr) must be in [0, 50000] (up to a truck wheel brake), got -4.0",
        ),
        (
            TrackingParams,
            {'integral_time': 0.05},
            TrackingParamsError,
            "tracking parameter 'integral_time' must be in [0.1, 20] (below 0.1 s",
        ),
        (TrackingParams, {'enable': 1}, TrackingParamsError, "tracking parameter 'enable' must be a bool, got 1"),
        # the simulator
        (SimParams, {'dt': 0.003}, SimParamsError, "sim parameter 'dt' must be in (0, 0.002] (>= 500 Hz), got 0.003"),
        (SimParams, {'wheel_radius': 0.0}, SimParamsError, "sim parameter 'wheel_radius' must be > 0, got 0.0"),
        (SimParams, {'slip_kp': -1.0}, SimParamsError, "sim parameter 'slip_kp' must be >= 0, got -1.0"),
        (SimParams, {'slip_control': 1}, SimParamsError, "sim parameter 'slip_control' must be a bool, got 1"),
        (SimParams, {'brake_tau': 'fast'}, SimParamsError, "sim parameter 'brake_tau' must be a number, got 'fast'"),
        (
            SimParams,
            {'brake_torque_max': (1.0, 2.0, 3.0, 0.0)},
            SimParamsError,
            "sim parameter 'brake_torque_max'[3] (rr) must be > 0, got 0.0",
        ),
        (SimParams, {'seed': 1.5}, SimParamsError, "sim parameter 'seed' must be an integer, got 1.5"),
        (SimParams, {'seed': 2**31}, SimParamsError, "sim parameter 'seed' must be in [0, 2147483647], got 2147483648"),
        (SimParams, {'tire': 3}, SimParamsError, "sim parameter 'tire' must be a TireParams or a mapping, got 3"),
        (
            SimParams,
            {'tire': {'pDx1': -1.0}},
            SimParamsError,
            "sim parameter 'tire': tire parameter 'pDx1' must be > 0, got -1.0",
        ),
        (
            SimParams,
            {'sensor_noise': {'accel_std': -1.0}},
            SimParamsError,
            "sim parameter 'sensor_noise': sensor noise parameter 'accel_std' must be in [0, 10], got -1.0",
        ),
        (SimParams, {'slip_on': 0.05}, SimParamsError, "sim parameter 'slip_on' must exceed 'slip_target'"),
        (SimParams, {'mu_profile': '0 1 0.3'}, SimParamsError, "sim parameter 'mu_profile' must be a list"),
        (TireParams, {'pEx1': 2.0}, SimParamsError, "tire parameter 'pEx1' must be <= 1 (curvature factor E <= 1)"),
        (TireParams, {'fz0': 0.0}, SimParamsError, "tire parameter 'fz0' must be > 0, got 0.0"),
        (
            DriverParams,
            {'brake_profile': 'sometimes'},
            SimParamsError,
            "driver parameter 'brake_profile' must be one of ('none', 'impulsive', 'constant'), got 'sometimes'",
        ),
        (
            DriverParams,
            {'brake_force': 1.0},
            SimParamsError,
            "driver parameter 'brake_force' must be <= 0 (negative = braking), got 1.0",
        ),
        (DriverParams, {'speed_hold': 'yes'}, SimParamsError, "driver parameter 'speed_hold' must be a bool"),
        (DriverParams, {'steer_max': 0.0}, SimParamsError, "driver parameter 'steer_max' must be > 0, got 0.0"),
        (LocParams, {'lane_width': 0.0}, SimParamsError, "loc parameter 'lane_width' must be > 0, got 0.0"),
        (LocParams, {'lift_time': -1.0}, SimParamsError, "loc parameter 'lift_time' must be >= 0, got -1.0"),
        # the sensor noise
        (
            SensorNoise,
            {'accel_bias': (0.0, 0.0)},
            SensorNoiseError,
            "sensor noise parameter 'accel_bias' must be a sequence of 3 numbers (x, y, z)",
        ),
        (
            SensorNoise,
            {'gyro_bias': (0.0, 0.0, 2.0)},
            SensorNoiseError,
            "sensor noise parameter 'gyro_bias'[2] (z) must be in [-1, 1], got 2.0",
        ),
        (
            SensorNoise,
            {'position_std': True},
            SensorNoiseError,
            "sensor noise parameter 'position_std' must be a number, got True",
        ),
    ],
    ids=lambda c: getattr(c, '__name__', None),
)
def test_every_family_rejects_with_its_error_and_owner(cls, kwargs, error, message):
    with pytest.raises(error, match=re.escape(message)):
        cls(**kwargs)
    with pytest.raises(error, match=re.escape(message)):
        cls.from_mapping(kwargs)


@pytest.mark.parametrize(
    ('cls', 'error', 'owner'),
    [
        (VehicleParams, VehicleParamsError, 'vehicle'),
        (EbdParams, EbdParamsError, 'EBD'),
        (TrackingParams, TrackingParamsError, 'tracking'),
        (SimParams, SimParamsError, 'sim'),
        (TireParams, SimParamsError, 'tire'),
        (DriverParams, SimParamsError, 'driver'),
        (LocParams, SimParamsError, 'loc'),
        (SensorNoise, SensorNoiseError, 'sensor noise'),
    ],
    ids=lambda c: getattr(c, '__name__', None),
)
def test_every_family_builds_from_a_mapping_and_refuses_unknown_names(cls, error, owner):
    assert cls.from_mapping({}) == cls.from_mapping(None) == cls()
    with pytest.raises(error, match=re.escape(f'unknown {owner} parameter(s): bogus')):
        cls.from_mapping({'bogus': 1.0})
    with pytest.raises(error, match=re.escape(f'unknown {owner} parameter(s): bogus')):
        cls().replace(bogus=1.0)
    with pytest.raises(error, match=re.escape(f'{owner} parameters must be a mapping, got str')):
        cls.from_mapping('bogus')


def test_simulator_conversions():
    sim = SimParams(suspension_stiffness=20000, brake_torque_max=[1, 2, 3, 4], seed=np.int64(7))
    assert sim.suspension_stiffness == (20000.0,) * 4  # one number sets all four corners
    assert sim.brake_torque_max == (1.0, 2.0, 3.0, 4.0) and sim.seed == 7 and isinstance(sim.seed, int)
    assert SimParams(sensor_noise=None).sensor_noise == SensorNoise()
    assert SimParams(tire={'pDx1': 1.1}).tire == TireParams(pDx1=1.1)
    assert SimParams.from_mapping({'tire': {'pDx1': 1.1}}, dt=0.002).dt == 0.002
