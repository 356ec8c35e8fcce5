"""Reference model: bicycle-model steady state, friction limit, first-order lag."""

import math

import pytest

from fourwia_ftc.reference import ReferenceModel


def test_steady_state_matches_linear_bicycle_model(params, tire, config):
    ref = ReferenceModel(params, tire, config, 0.005)
    vx, delta = 15.0, 0.03
    r, vy = ref.steady_state(vx, delta)
    wb = params.l_f_m + params.l_r_m
    assert r == pytest.approx(vx * delta / (wb + ref.understeer_rad_per_mps2 * vx ** 2))
    # rear-axle balance: lateral force m vx r l_f / L carried by the rear cornering stiffness
    alpha_r = (vy - params.l_r_m * r) / vx
    fy_r = -ref.c_rear_n_per_rad * alpha_r
    assert fy_r == pytest.approx(params.mass_kg * vx * r * params.l_f_m / wb, rel=1e-9)
    # this plant's tire has cornering stiffness proportional to load and l_f = l_r: neutral steer
    assert abs(ref.understeer_rad_per_mps2) < 1e-6


def test_yaw_reference_follows_steering_with_first_order_lag(params, tire, config):
    dt = 0.005
    ref = ReferenceModel(params, tire, config, dt)
    ref.update(15.0, 15.0, 0.0, 0.9)
    target, _ = ref.steady_state(15.0, 0.02)
    n = round(config.reference_yaw_lag_s / dt)
    for _ in range(n):
        x_ref, dx_ref, _ = ref.update(15.0, 15.0, 0.02, 0.9)
    assert x_ref[2] == pytest.approx(target * (1.0 - math.exp(-1.0)), rel=0.02)
    assert dx_ref[2] == pytest.approx((target - x_ref[2]) / config.reference_yaw_lag_s)


def test_yaw_reference_limited_by_friction(params, tire, config):
    ref = ReferenceModel(params, tire, config, 0.005)
    vx, mu = 22.0, 0.5
    for _ in range(400):
        x_ref, _, limited = ref.update(vx, vx, 0.1, mu)
    assert limited
    assert abs(x_ref[2]) == pytest.approx(config.reference_friction_margin * mu * 9.81 / vx,
                                          rel=1e-3)


def test_speed_reference_derivative_from_desired_speed(params, tire, config):
    dt = 0.005
    ref = ReferenceModel(params, tire, config, dt)
    ref.update(10.0, 10.0, 0.0, 0.9)
    x_ref, dx_ref, _ = ref.update(10.0, 10.0 + 1.0 * dt, 0.0, 0.9)
    assert x_ref[0] == pytest.approx(10.0 + dt)
    assert dx_ref[0] == pytest.approx(1.0)
    _, dx_ref, _ = ref.update(10.0, 20.0, 0.0, 0.9)  # a step becomes a bounded demand
    assert dx_ref[0] == pytest.approx(config.reference_accel_limit_mps2)


def test_rejects_bad_period(params, tire, config):
    with pytest.raises(ValueError):
        ReferenceModel(params, tire, config, 0.0)
