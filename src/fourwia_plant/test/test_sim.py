import math

import numpy as np
import pytest

from fourwia_model.params import VehicleParams
from fourwia_plant.driver import CorrectiveDriver
from fourwia_plant.motors import FaultSchedule, parse_fault
from fourwia_plant.scenarios import load_scenario
from fourwia_plant.sensors import SensorModel
from fourwia_plant.sim import PlantSim, run_open_loop, speed_following_torques

P = VehicleParams()


def test_clock_and_sampling():
    sim = PlantSim(load_scenario('diag-known-mu'), rng_seed=1)
    s0 = sim.reset()
    assert s0.t_s == 0.0 and s0.vx_mps == pytest.approx(11.1111, abs=0.3)
    u = np.full(4, 3.0)
    s = sim.step(u)
    assert s.t_s == pytest.approx(0.005)
    for _ in range(199):
        s = sim.step(u)
    assert s.t_s == 1.0 and sim.t_s == 1.0  # no clock drift


def test_slower_sensor_holds_samples():
    sim = PlantSim(load_scenario('diag-known-mu'), sensors=SensorModel.perfect(rate_hz=100.0))
    sim.reset()
    times = [sim.step(np.full(4, 3.0)).t_s for _ in range(6)]
    assert times == pytest.approx([0.005, 0.005, 0.015, 0.015, 0.025, 0.025])


def test_determinism_and_seed():
    def run(seed):
        sim = PlantSim(load_scenario('diag-unknown-mu'), rng_seed=seed)
        sim.reset()
        return [sim.step(np.full(4, 3.0)).omega_radps.copy() for _ in range(50)]

    a, b, c = run(3), run(3), run(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[-1], c[-1])


def test_bad_inputs():
    sim = PlantSim(load_scenario('j-turn'))
    for bad in ([1.0, 2.0, 3.0], [np.nan] * 4, [1.0, 2.0, np.inf, 0.0]):
        with pytest.raises(ValueError):
            sim.step(bad)
    with pytest.raises(ValueError):
        PlantSim(load_scenario('j-turn'), control_dt=0.005, integration_dt=0.003)


def test_truth_and_fault_schedule():
    sim = PlantSim(load_scenario('diag-known-mu'))
    sim.reset()
    u = np.full(4, 90.0 / P.k0)
    while sim.t_s < 4.0 - 1e-9:
        sim.step(u)
    truth = sim.truth()
    assert np.allclose(truth['k'], [30.0, 30.0, 18.0, 30.0])
    assert truth['state'].torque_nm == pytest.approx([90.0, 90.0, 54.0, 90.0], rel=1e-6)
    assert truth['mu'] == 0.8
    for key in ('fx_n', 'fy_n', 'fz_n', 'slip_ratio', 'slip_angle_rad', 'froll_n', 'u'):
        assert truth[key].shape == (4,)
    sim.inject_fault(parse_fault('fl:0.5@4.0'))
    sim.step(u)
    assert sim.truth()['k'][0] == pytest.approx(15.0)


def test_healthy_override_and_mu_override():
    sim = PlantSim(load_scenario('diag-known-mu'), faults=FaultSchedule(), mu=0.3)
    sim.reset()
    for _ in range(800):
        sim.step(np.full(4, 3.0))
    assert np.allclose(sim.truth()['k'], 30.0) and sim.vehicle.mu[0] == 0.3


def test_model_error_disturbance_bounded():
    sim = PlantSim(load_scenario('diag-model-error'))
    sim.reset()
    worst = 0.0
    for _ in range(400):
        sim.step(np.full(4, 3.0))
        worst = max(worst, np.abs(sim.truth()['disturbance_n']).max())
    assert 5.0 < worst <= 25.0


def test_driver_reference_and_jturn_steering():
    sim = PlantSim(load_scenario('j-turn'))
    sim.reset()
    while sim.t_s < 5.0 - 1e-9:
        v_des, delta = sim.driver_reference(sim.t_s)
        sim.step(speed_following_torques(v_des, sim.state.vx_mps, P))
    v_des, delta = sim.driver_reference()
    assert delta == pytest.approx(math.radians(3.0), rel=1e-3)
    assert v_des == pytest.approx((25 + 19 * 0.5) / 3.6, rel=1e-3)
    assert sim.truth()['delta_rad'] == delta


def test_speed_following_helper():
    u = speed_following_torques(20.0, 19.0, P, 0.5)
    assert u.shape == (4,) and np.all(u == u[0]) and 0.0 < u[0] < P.u_max
    assert np.all(speed_following_torques(50.0, 0.0, P) == P.u_max)
    assert np.all(speed_following_torques(0.0, 30.0, P) == P.u_min)
    with pytest.raises(ValueError):
        speed_following_torques(float('nan'), 1.0, P)


def test_uncontrolled_jturn_fault_reduces_yaw_rate():
    sc = load_scenario('j-turn')
    healthy = run_open_loop(sc, faults=FaultSchedule(), duration_s=6.0)
    faulty = run_open_loop(sc, duration_s=6.0)
    assert faulty['yaw_rate_radps'][-1] < healthy['yaw_rate_radps'][-1] - 0.01
    assert faulty['vx_mps'][-1] < healthy['vx_mps'][-1] - 0.1  # speed not followed either


def test_straight_line_driver_lag_errors():
    """Paper: 0.7 m error with 1 s driver lag, 2.3 m with 2 s; corrected without overshoot."""
    sc = load_scenario('straight-line')
    errors = {}
    for lag in (1.0, 2.0):
        log = run_open_loop(sc, driver_lag_s=lag, sensors=SensorModel.perfect())
        errors[lag] = -log['y_m'].min()
        assert log['y_m'].max() < 0.05  # no overshoot to the other side
        # steered back toward the path; a P-only driver (eq. 47) keeps a small offset against the
        # persistent yaw moment of the dead wheel
        assert abs(log['y_m'][-1]) < min(0.6 * errors[lag], 0.5)
    assert 0.4 < errors[1.0] < 1.0
    assert 1.7 < errors[2.0] < 3.0


def test_driver_model_eq47():
    drv = CorrectiveDriver(tau1_s=0.02, tau2_s=0.02, tau3_s=1.0, gain_h_radpm=0.01, preview_m=0.0,
                           dt_s=0.005)
    assert drv.step(2.5, -1.0, 0.0, t_fault=2.0) == 0.0  # inside the lag
    assert drv.step(2.5, -1.0, 0.0, t_fault=None) == 0.0
    out = [drv.step(3.005 + 0.005 * k, -1.0, 0.0, t_fault=2.0) for k in range(200)]
    assert out[:4] == [0.0] * 4  # 0.02 s dead time
    assert out[-1] == pytest.approx(0.01, rel=1e-3)  # h * eps after the filter settles
    assert out[4] == pytest.approx(0.01 * (1 - math.exp(-0.005 / 0.02)), rel=1e-6)
    with pytest.raises(ValueError):
        CorrectiveDriver(tau1_s=-1.0)
    with pytest.raises(ValueError):
        CorrectiveDriver.from_config({'tau9': 1.0}, 0.005)


def test_plant_consistent_with_eq11_from_measurements():
    """With perfect sensors the wheel balance eq. 11, evaluated with the public kinematics and the
    nominal tire model at the true mu, leaves exactly the lost torque of the faulty wheel (Fig. 3:
    36 Nm on rl) and ~0 on the healthy ones; this is what the diagnosis relies on."""
    from fourwia_model import kinematics as kin

    sc = load_scenario('diag-known-mu')
    sim = PlantSim(sc, sensors=SensorModel.perfect())
    prev = sim.reset()
    p, tire = sim.params, sim.tire
    u = np.full(4, 90.0 / p.k0)
    lost = []
    for k in range(1200):
        s = sim.step(u)
        domega = (s.omega_radps - prev.omega_radps) / sim.control_dt
        v_long, v_lat = kin.wheel_velocities(p, s.vx_mps, s.vy_mps, s.yaw_rate_radps, s.delta_rad)
        slip = kin.slip_ratios(s.omega_radps, v_long, p.r_eff_m)
        fz = kin.normal_loads(p, s.ax_mps2, s.ay_mps2)
        fx, _ = tire.forces(slip, kin.slip_angles(v_long, v_lat), fz, sc.mu)
        froll = fz * (p.roll_a + p.roll_b * v_long ** 2)  # eq. 12
        if k >= 1000:  # 5..6 s, fault at 3 s
            lost.append(p.k0 * u - (p.i_w_kgm2 * domega + p.r_eff_m * (fx + froll)))  # eq. 11
        prev = s
    lost = np.mean(lost, axis=0)
    assert lost[2] == pytest.approx(36.0, abs=0.2)
    assert np.all(np.abs(lost[[0, 1, 3]]) < 0.2)
