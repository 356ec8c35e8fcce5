"""Physics tests of the vehicle model: each would catch a sign error or a typo."""

import math

import numpy as np
import pytest

from fourwia_model.kinematics import static_normal_loads
from fourwia_model.params import VehicleParams, with_overrides
from fourwia_model.tire import TireModel
from fourwia_plant.sim import speed_following_torques
from fourwia_plant.vehicle import TireForceDisturbance, VehicleModel, VehicleState

P = VehicleParams()
TIRE = TireModel()
DT = 0.001


def run(vm, state, u, delta, gains, seconds, dt=DT):
    n = int(round(seconds / (5 * dt)))
    for _ in range(n):
        state = vm.advance(state, u, delta, gains, dt, 5)
    return state


def test_straight_line_acceleration_is_net_force_over_mass():
    vm = VehicleModel(P, TIRE, 0.8)
    st = run(vm, VehicleState.rolling(11.0, P.r_eff_m), [3.0] * 4, 0.0, [30.0] * 4, 1.0)
    nxt = vm.step(st, [3.0] * 4, 0.0, [30.0] * 4, DT)
    fx = vm.last_fx_n  # forces applied during that step
    drag = P.aero_drag_coeff * st.vx_mps ** 2
    accel = (nxt.vx_mps - st.vx_mps) / DT
    assert accel == pytest.approx((fx.sum() - drag) / P.mass_kg, rel=1e-9)
    # eq. 5 consistency: Fx = T/R - I_w domega/R - F_roll, from the wheel dynamics
    domega = (nxt.omega_radps - st.omega_radps) / DT
    fx_eq5 = 90.0 / P.r_eff_m - P.i_w_kgm2 * domega / P.r_eff_m - vm.last_froll_n
    assert np.allclose(fx_eq5, fx, rtol=1e-9)
    # and the acceleration is close to the torque budget (4 T / R - roll - drag - wheel inertia) /
    # m
    budget = (4 * 90.0 / P.r_eff_m - P.roll_a * P.mass_kg * P.g_mps2 - drag) / (
        P.mass_kg + 4 * P.i_w_kgm2 / P.r_eff_m ** 2)
    assert accel == pytest.approx(budget, rel=0.02)


def test_equal_torques_give_no_yaw():
    vm = VehicleModel(P, TIRE, 0.8)
    st = run(vm, VehicleState.rolling(11.0, P.r_eff_m), [3.0] * 4, 0.0, [30.0] * 4, 3.0)
    assert abs(st.yaw_rate_radps) < 1e-12 and abs(st.y_m) < 1e-12 and abs(st.vy_mps) < 1e-12
    assert np.allclose(vm.last_fx_n[0], vm.last_fx_n[1]) and st.vx_mps > 11.0


def test_pure_differential_torque_gives_yaw_moment_ls_df():
    # huge yaw inertia: the yaw rate stays ~0, so lateral tire forces stay ~0 while the wheels
    # settle
    p = with_overrides(P, i_z_kgm2=1e7, motor_tau_s=0.0)
    vm = VehicleModel(p, TIRE, 0.8)
    t_left, t_right = 60.0, 120.0
    u = [t_left / 30, t_right / 30, t_left / 30, t_right / 30]
    st = run(vm, VehicleState.rolling(11.0, p.r_eff_m), u, 0.0, [30.0] * 4, 0.5)
    nxt = vm.step(st, u, 0.0, [30.0] * 4, DT)
    yaw_moment = p.i_z_kgm2 * (nxt.yaw_rate_radps - st.yaw_rate_radps) / DT
    fx = vm.last_fx_n
    d_f = (fx[1] + fx[3]) - (fx[0] + fx[2])
    assert yaw_moment == pytest.approx(p.l_s_m * d_f, rel=1e-3)
    # dF equals the torque difference over R (both sides have the same wheel acceleration)
    assert d_f == pytest.approx(2 * (t_right - t_left) / p.r_eff_m, rel=0.01)
    assert yaw_moment > 0.0  # more drive on the right turns the car left (CCW)


@pytest.mark.parametrize('rear_b_lat', [None, 13.0])
def test_steady_turn_matches_linear_bicycle_model(rear_b_lat):
    rear = TireModel(b_lat=rear_b_lat) if rear_b_lat else None
    vm = VehicleModel(P, TIRE, 0.8, tire_rear=rear)
    speed, delta = 10.0, 0.016  # lateral acceleration about 1 m/s^2 (linear range)
    st = VehicleState.rolling(speed, P.r_eff_m)
    for _ in range(1600):  # 8 s
        u = speed_following_torques(speed, st.vx_mps, P)
        st = vm.advance(st, u, delta, [30.0] * 4, DT, 5)
    fz = static_normal_loads(P)
    c_f = 2 * TIRE.cornering_stiffness_per_fz * fz[0]
    c_r = 2 * (rear or TIRE).cornering_stiffness_per_fz * fz[2]
    length = P.wheelbase_m
    k_us = P.mass_kg / length * (P.l_r_m / c_f - P.l_f_m / c_r)  # understeer gradient, rad/(m/s^2)
    v = st.vx_mps
    r_bicycle = v * delta / (length + k_us * v ** 2)
    assert st.yaw_rate_radps == pytest.approx(r_bicycle, rel=0.02)
    ay = v * st.yaw_rate_radps
    k_measured = (delta - length * st.yaw_rate_radps / v) / ay
    if rear_b_lat:
        assert k_us > 1e-3  # stiffer rear tires: understeer
        assert k_measured == pytest.approx(k_us, rel=0.1)
    else:
        assert k_us == 0.0  # identical tires, stiffness ~ load, l_f = l_r: neutral steer
        assert abs(k_measured) < 3e-4


@pytest.mark.parametrize('wheel, sign', [(3, -1.0), (2, 1.0), (1, -1.0), (0, 1.0)])
def test_zero_gain_wheel_pulls_car_to_its_side(wheel, sign):
    vm = VehicleModel(P, TIRE, 0.8)
    gains = [30.0] * 4
    gains[wheel] = 0.0
    st = VehicleState.rolling(20.0, P.r_eff_m)
    for _ in range(400):  # 2 s, speed-following driver with equal u
        u = speed_following_torques(22.0, st.vx_mps, P, 0.5)
        st = vm.advance(st, u, 0.0, gains, DT, 5)
    # right wheel (1, 3) cut -> yaws clockwise and drifts right (negative y); left -> mirror
    assert sign * st.yaw_rate_radps > 1e-3
    assert sign * st.y_m > 0.05


def test_low_speed_wheel_dynamics_stable():
    """2 m/s with 90 Nm: wheel time constant ~1.5 ms; the 1 ms linearised-implicit step is fine."""
    vm = VehicleModel(P, TIRE, 0.8)
    st = VehicleState.rolling(2.0, P.r_eff_m)
    slips = []
    for _ in range(1000):
        st = vm.step(st, [3.0] * 4, 0.0, [30.0] * 4, DT)
        slips.append(vm.last_slip_ratio[0])
    slips = np.array(slips)
    assert np.all(np.isfinite(slips)) and np.all(slips[5:] > 0.0)
    # monotone settling after the motor lag: no step-to-step oscillation
    late = np.diff(slips[100:])
    assert np.all(np.abs(late) < 1e-4)
    # agrees with a 10x finer step (accuracy, not just stability)
    vm2 = VehicleModel(P, TIRE, 0.8)
    st2 = VehicleState.rolling(2.0, P.r_eff_m)
    for _ in range(100):
        st2 = vm2.advance(st2, [3.0] * 4, 0.0, [30.0] * 4, DT / 10, 100)
    assert st.vx_mps == pytest.approx(st2.vx_mps, rel=2e-3)
    assert vm.last_slip_ratio[0] == pytest.approx(vm2.last_slip_ratio[0], rel=0.02)


def test_near_standstill_stable_where_explicit_euler_diverges():
    """At the 0.5 m/s regularisation floor the wheel mode is ~0.36 ms: explicit Euler at 1 ms
    would multiply the slip error by |1 - dt/tau| > 1 each step; the implicit update is smooth."""
    fz = static_normal_loads(P)[0]
    tau = P.i_w_kgm2 * 0.5 / (P.r_eff_m ** 2 * TIRE.slip_stiffness_n(fz))
    assert abs(1.0 - DT / tau) > 1.0
    vm = VehicleModel(P, TIRE, 0.8)
    st = VehicleState.rolling(0.5, P.r_eff_m)
    fx = []
    for _ in range(300):
        st = vm.step(st, [1.0] * 4, 0.0, [30.0] * 4, DT)
        fx.append(vm.last_fx_n[0])
    fx = np.array(fx)
    assert np.all(np.isfinite(fx)) and np.all(np.abs(np.diff(fx[60:])) < 0.5)
    ref = VehicleModel(P, TIRE, 0.8)
    st_ref = ref.advance(VehicleState.rolling(0.5, P.r_eff_m), [1.0] * 4, 0.0, [30.0] * 4, 1e-5,
                         30000)
    assert fx[-1] == pytest.approx(ref.last_fx_n[0], rel=0.01)
    assert st.vx_mps == pytest.approx(st_ref.vx_mps, rel=1e-3)


def test_friction_ellipse_never_exceeded_in_vehicle():
    vm = VehicleModel(P, TIRE, 0.3)
    rng = np.random.default_rng(11)
    st = VehicleState.rolling(12.0, P.r_eff_m)
    for _ in range(300):
        u = rng.uniform(0.0, P.u_max, 4)
        delta = rng.uniform(-0.2, 0.2)
        st = vm.step(st, u, delta, [30.0] * 4, DT)
        lim = 0.3 * vm.last_fz_n
        assert np.all(vm.last_fx_n ** 2 + vm.last_fy_n ** 2 <= lim ** 2 * (1 + 1e-9) + 1e-9)
    assert np.all(np.isfinite(st.omega_radps))


def test_motor_limits_and_lag():
    vm = VehicleModel(P, TIRE, 0.8)
    st = vm.step(VehicleState.rolling(10.0, P.r_eff_m), [100.0, -5.0, 3.0, 3.0], 0.0,
                 [30.0] * 4, DT)
    a = 1 - math.exp(-DT / P.motor_tau_s)
    assert np.allclose(st.torque_nm, [300.0 * a, 0.0, 90.0 * a, 90.0 * a])


def test_disturbance_bounded_and_applied():
    d = TireForceDisturbance(15.0, 1.0, 10.0, 0.2, seed=3)
    vals = np.array([d(t) for t in np.arange(0.0, 20.0, 0.01)])
    assert np.abs(vals).max() <= d.bound_n and np.abs(vals).max() > 0.8 * d.bound_n
    vm = VehicleModel(P, TIRE, 0.8, disturbance=d)
    vm.step(VehicleState.rolling(10.0, P.r_eff_m), [3.0] * 4, 0.0, [30.0] * 4, DT)
    assert np.allclose(vm.last_disturbance_n, d(0.0))


@pytest.mark.parametrize('args', [([1.0, 2.0, 3.0], 0.0, [30.0] * 4, DT),
                                  ([np.nan] * 4, 0.0, [30.0] * 4, DT),
                                  ([1.0] * 4, math.inf, [30.0] * 4, DT),
                                  ([1.0] * 4, 0.0, [30.0] * 4, 0.0)])
def test_bad_step_input_raises(args):
    vm = VehicleModel(P, TIRE, 0.8)
    with pytest.raises(ValueError):
        vm.step(VehicleState.rolling(10.0, P.r_eff_m), *args)


def test_bad_mu_raises():
    with pytest.raises(ValueError):
        VehicleModel(P, TIRE, -0.1)
