import math

import numpy as np
import pytest

from fourwia_model.kinematics import (
    ROLL_SIGN_EPS_MPS,
    V_MIN_MPS,
    effectiveness_matrix,
    normal_loads,
    rolling_resistance_scalar,
    slip_angle_scalar,
    slip_angles,
    slip_ratio_scalar,
    slip_ratios,
    static_normal_loads,
    wheel_velocities,
    wheel_velocities_scalar,
)
from fourwia_model.params import VehicleParams

P = VehicleParams()


def test_pure_yaw_wheel_velocities():
    # CCW rotation in place: left wheels move backwards, front wheels move left
    v_long, v_lat = wheel_velocities(P, 0.0, 0.0, 1.0, 0.0)
    assert np.allclose(v_long, [-P.l_s_m, P.l_s_m, -P.l_s_m, P.l_s_m])
    assert np.allclose(v_lat, [P.l_f_m, P.l_f_m, -P.l_r_m, -P.l_r_m])


def test_steered_front_wheel_frame():
    d = 0.1
    v_long, v_lat = wheel_velocities(P, 10.0, 0.0, 0.0, d)
    assert np.allclose(v_long[:2], 10.0 * math.cos(d))
    assert np.allclose(v_lat[:2], -10.0 * math.sin(d))  # steering left: road moves right in wheel
    assert np.allclose(v_long[2:], 10.0) and np.allclose(v_lat[2:], 0.0)
    alpha = slip_angles(v_long, v_lat)
    assert np.allclose(alpha[:2], -d)  # negative slip angle -> positive (leftward) force


def test_slip_ratio_eq9():
    v = np.array([10.0, 10.0, 10.0, 0.0])
    om = np.array([11.0, 9.0, 10.0, 0.0]) / P.r_eff_m
    s = slip_ratios(om, v, P.r_eff_m)
    assert s[0] == pytest.approx(1.0 / 11.0)  # drive: divided by omega R
    assert s[1] == pytest.approx(-0.1)  # brake: divided by V
    assert s[2] == pytest.approx(0.0)
    assert s[3] == 0.0  # regularised at standstill, no division by zero


def test_normal_loads_balance_and_transfer():
    m, g, h = P.mass_kg, P.g_mps2, P.h_cg_m
    fz0 = static_normal_loads(P)
    assert fz0.sum() == pytest.approx(m * g)
    assert np.allclose(fz0, m * g / 4)
    ax, ay = 1.5, 2.0
    fz = normal_loads(P, ax, ay)
    x, y = np.array(P.wheel_x_m), np.array(P.wheel_y_m)
    assert fz.sum() == pytest.approx(m * g)
    assert np.dot(fz, x) == pytest.approx(-m * ax * h)  # pitch balance: rear loaded
    assert np.dot(fz, y) == pytest.approx(-m * ay * h)  # roll balance: right (outer) loaded
    assert fz[2] + fz[3] > fz0[2] + fz0[3] and fz[1] > fz[0] and fz[3] > fz[2]
    assert np.all(normal_loads(P, 0.0, 50.0) >= 0.0)


def test_effectiveness_matrix_matches_paper_bx():
    d = 0.07
    k = np.array([30.0, 30.0, 18.0, 30.0])
    b = effectiveness_matrix(P, d, k)
    c, s = math.cos(d), math.sin(d)
    lf, ls = P.l_f_m, P.l_s_m
    bx = np.diag([1 / P.mass_kg, 1 / P.mass_kg, 1 / P.i_z_kgm2]) @ np.array([
        [c, c, 1, 1], [s, s, 0, 0], [lf * s - ls * c, lf * s + ls * c, -ls, ls]])
    assert np.allclose(b, bx @ np.diag(k) / P.r_eff_m)
    # right-side drive yaws CCW (+), left-side drive CW (-)
    assert b[2, 3] > 0.0 and b[2, 2] < 0.0


@pytest.mark.parametrize('call', [
    lambda: wheel_velocities(P, math.nan, 0, 0, 0),
    lambda: slip_ratios(np.zeros(4), np.zeros(3), 0.33),
    lambda: slip_angles(np.array([1.0, np.inf]), np.zeros(2)),
    lambda: effectiveness_matrix(P, 0.0, [30.0] * 3),
    lambda: normal_loads(P, 'a', 0.0),
])
def test_bad_input_raises(call):
    with pytest.raises(ValueError):
        call()


def test_scalar_forms_are_the_validated_forms_bit_for_bit():
    rng = np.random.default_rng(5)
    for _ in range(200):
        vx, vy, r, d = rng.uniform(-15, 15), rng.uniform(-2, 2), rng.uniform(-1, 1), \
            rng.uniform(-0.5, 0.5)
        om = rng.uniform(-60, 60, 4)
        v_long, v_lat = wheel_velocities(P, vx, vy, r, d)
        sl, st = wheel_velocities_scalar(P.wheel_x_m, P.wheel_y_m, vx, vy, r, math.cos(d),
                                         math.sin(d))
        assert v_long.tolist() == sl and v_lat.tolist() == st
        slip = slip_ratios(om, v_long, P.r_eff_m)
        alpha = slip_angles(v_long, v_lat)
        for i in range(4):
            s, den = slip_ratio_scalar(om[i] * P.r_eff_m, sl[i], V_MIN_MPS)
            assert s == slip[i]
            assert den == max(abs(sl[i]), abs(om[i] * P.r_eff_m), V_MIN_MPS)
            assert slip_angle_scalar(st[i], sl[i], V_MIN_MPS) == alpha[i]
    # the body-frame formula of eq. 8 and the front wheels rotated by delta
    vbx = 10.0 - 0.2 * P.wheel_y_m[0]
    vby = 0.5 + 0.2 * P.wheel_x_m[0]
    sl, st = wheel_velocities_scalar(P.wheel_x_m, P.wheel_y_m, 10.0, 0.5, 0.2, math.cos(0.1),
                                     math.sin(0.1))
    assert sl[0] == pytest.approx(vbx * math.cos(0.1) + vby * math.sin(0.1))
    assert st[0] == pytest.approx(-vbx * math.sin(0.1) + vby * math.cos(0.1))


def test_slip_regularised_and_slip_angle_floor():
    assert slip_ratio_scalar(0.0, 0.0, 0.5) == (0.0, 0.5)
    assert slip_ratio_scalar(0.2, 0.1, 0.5) == pytest.approx((0.2, 0.5))
    assert slip_angle_scalar(0.1, 0.0, 0.5) == pytest.approx(math.atan(0.2))
    assert slip_angle_scalar(1.0, -10.0, 0.5) == pytest.approx(math.atan(0.1))


def test_rolling_resistance_eq12_sign_follows_the_surface_speed_smoothly():
    fz, a, b = 2000.0, 0.0136, 5.18e-7
    full = fz * (a + b * 100.0)
    assert rolling_resistance_scalar(fz, 10.0, 10.0, a, b) == pytest.approx(full)
    assert rolling_resistance_scalar(fz, 10.0, -10.0, a, b) == pytest.approx(-full)
    assert rolling_resistance_scalar(fz, 10.0, 0.5 * ROLL_SIGN_EPS_MPS, a, b) == \
        pytest.approx(0.5 * full)
    assert rolling_resistance_scalar(fz, 0.0, 0.0, a, b) == 0.0
