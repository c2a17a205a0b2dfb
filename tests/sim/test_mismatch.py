"""PlantMismatch: the departures of the plant from the safety system's model, applied to SimParams."""

from __future__ import annotations

import pytest

from nonplanar_sim_bridge.mismatch import TYPICAL_SENSOR_NOISE, PlantMismatch
from nonplanar_sim_bridge.params import SimParamsError
from nonplanar_sim_bridge.scenario import load_config
from nonplanar_sim_bridge.sensors import SensorNoise


def test_no_mismatch_is_the_shipped_simulator():
    sim = load_config()[1]
    assert PlantMismatch().apply(sim) == sim


def test_each_departure_lands_in_the_simulator_parameters():
    sim = load_config()[1]
    out = PlantMismatch(brake_lag=0.12, sensor_noise=True, tire_stiffness=0.9, mu_profile=((100, 120, 0.3),), seed=7)
    mis = out.apply(sim)
    assert mis.brake_tau == 0.12 and mis.seed == 7
    assert mis.sensor_noise == TYPICAL_SENSOR_NOISE and TYPICAL_SENSOR_NOISE.enabled
    assert mis.tire == sim.tire.scaled(0.9, 1.0) and mis.tire.pKx1 == pytest.approx(0.9 * sim.tire.pKx1)
    assert mis.tire.pDx1 == sim.tire.pDx1  # the peak (the true mu) is kept
    assert mis.mu_profile == ((100.0, 120.0, 0.3),)
    custom = SensorNoise(accel_std=0.2)
    assert PlantMismatch(sensor_noise=custom).apply(sim).sensor_noise is custom


@pytest.mark.parametrize('kwargs', [{'brake_lag': 0.0}, {'brake_lag': float('nan')}, {'sensor_noise': 'yes'}])
def test_bad_mismatch_is_refused(kwargs):
    with pytest.raises(SimParamsError):
        PlantMismatch(**kwargs)


def test_out_of_range_values_are_refused_by_the_simulator_parameters():
    sim = load_config()[1]
    with pytest.raises(SimParamsError, match='stiffness'):
        PlantMismatch(tire_stiffness=0.0).apply(sim)
    with pytest.raises(SimParamsError):
        PlantMismatch(mu_profile=((120, 100, 0.3),)).apply(sim)
