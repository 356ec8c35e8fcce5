import math

import numpy as np
import pytest

from fourwia_model.kinematics import (
    effectiveness_matrix,
    normal_loads,
    slip_angles,
    slip_ratios,
    static_normal_loads,
    wheel_velocities,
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
