import numpy as np
import pytest

from fourwia_plant.sensors import SensorModel, load_sensor_model
from fourwia_plant.vehicle import VehicleState

STATE = VehicleState(t_s=1.5, x_m=3.0, y_m=-0.5, psi_rad=0.1, vx_mps=10.0, vy_mps=0.2,
                     yaw_rate_radps=0.05, omega_radps=[30.0, 30.1, 30.2, 30.3],
                     torque_nm=[90.0] * 4, ax_mps2=1.0, ay_mps2=0.5)


def test_perfect_sensors_return_truth():
    m = load_sensor_model(preset='perfect')
    assert m.is_perfect
    s = m.sample(STATE, 0.02, np.random.default_rng(0))
    assert s.t_s == 1.5 and s.delta_rad == 0.02
    assert np.array_equal(s.omega_radps, STATE.omega_radps)
    assert (s.vx_mps, s.vy_mps, s.yaw_rate_radps, s.ax_mps2, s.ay_mps2) == (10.0, 0.2, 0.05, 1.0,
                                                                             0.5)
    assert (s.x_m, s.y_m, s.psi_rad) == (3.0, -0.5, 0.1)


def test_default_noise_statistics_and_repeatability():
    m = load_sensor_model()
    assert not m.is_perfect and m.rate_hz == 200.0
    rng = np.random.default_rng(42)
    vx = np.array([m.sample(STATE, 0.0, rng).vx_mps for _ in range(3000)])
    om = np.array([m.sample(STATE, 0.0, rng).omega_radps for _ in range(3000)])
    assert vx.std() == pytest.approx(0.05, rel=0.1)
    assert abs(vx.mean() - 10.0) < 0.005
    assert np.allclose(om.std(axis=0), 0.02, rtol=0.1)
    a = m.sample(STATE, 0.0, np.random.default_rng(7))
    b = m.sample(STATE, 0.0, np.random.default_rng(7))
    c = m.sample(STATE, 0.0, np.random.default_rng(8))
    assert np.array_equal(a.omega_radps, b.omega_radps) and a.vx_mps == b.vx_mps
    assert a.vx_mps != c.vx_mps


def test_bias():
    m = SensorModel({}, {'yaw_rate_radps': 0.01, 'omega_radps': [0.1, 0.0, 0.0, -0.1]})
    s = m.sample(STATE, 0.0, None)
    assert s.yaw_rate_radps == pytest.approx(0.06)
    assert np.allclose(s.omega_radps - STATE.omega_radps, [0.1, 0.0, 0.0, -0.1])


@pytest.mark.parametrize('kwargs', [{'noise_std': {'speed': 1.0}},
                                    {'noise_std': {'vx_mps': -1.0}},
                                    {'bias': {'vx_mps': float('nan')}}, {'rate_hz': 0.0},
                                    {'noise_std': {'omega_radps': [0.1, 0.2]}}])
def test_bad_config_raises(kwargs):
    with pytest.raises(ValueError):
        SensorModel(**kwargs)


def test_unknown_preset():
    with pytest.raises(ValueError):
        load_sensor_model(preset='great')
