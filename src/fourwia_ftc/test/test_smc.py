"""Sliding-mode law (eqs. 41-45) and the drift estimate f_hat of eq. 40."""

import dataclasses

import pytest

from fourwia_ftc.smc import SlidingModeController, VehicleTerms, sat


def test_saturation_replaces_sign():
    assert sat(3.0) == 1.0
    assert sat(-3.0) == -1.0
    assert sat(0.25) == 0.25


def test_switching_term_outside_and_inside_boundary_layer(config):
    config = dataclasses.replace(config, smc_yaw_integral_gain_1ps=0.0)  # eq. 41 as printed
    smc = SlidingModeController(config)
    k, phi = config.smc_k, config.smc_phi
    zero = (0.0, 0.0, 0.0)
    # far above the reference: full switching gain pulls down
    v, s = smc.control((10.0, 0.0, 0.5), (9.0, 0.0, 0.0), zero, zero)
    assert s == pytest.approx((1.0, 0.0, 0.5))
    assert v[0] == pytest.approx(-k[0])
    assert v[2] == pytest.approx(-k[2])
    # inside the layer: linear, K/Phi * S
    v, _ = smc.control((10.0, 0.0, 0.01), (10.0 - 0.5 * phi[0], 0.0, 0.0), zero, zero)
    assert v[0] == pytest.approx(-0.5 * k[0])
    assert v[2] == pytest.approx(-k[2] * 0.01 / phi[2])


def test_equivalent_control_cancels_drift_and_adds_reference_rate(config):
    config = dataclasses.replace(config, smc_yaw_integral_gain_1ps=0.0)
    smc = SlidingModeController(config)
    v, _ = smc.control((10.0, 0.0, 0.0), (10.0, 0.0, 0.0), (0.5, 0.0, 0.1), (-0.3, 0.2, 0.05))
    assert v == pytest.approx([0.8, -0.2, 0.05])


def test_drift_of_straight_coasting_is_drag_plus_rolling(params, tire, config):
    terms = VehicleTerms(params, tire, config, 0.005)
    vx = 25.0
    omega = [vx / params.r_eff_m] * 4
    terms.evaluate(vx, 0.0, 0.0, 0.0, omega, 0.0, 0.0, 0.9)  # initialise the derivative
    out = terms.evaluate(vx, 0.0, 0.0, 0.0, omega, 0.0, 0.0, 0.9)
    m = params.mass_kg
    expect = -(params.aero_drag_coeff * vx * vx
               + m * params.g_mps2 * (params.roll_a + params.roll_b * vx * vx)) / m
    assert out['f_hat'][0] == pytest.approx(expect, rel=1e-6)
    assert out['f_hat'][1] == pytest.approx(0.0, abs=1e-9)
    assert out['f_hat'][2] == pytest.approx(0.0, abs=1e-9)


def test_drift_of_left_turn_has_positive_lateral_force_from_front(params, tire, config):
    terms = VehicleTerms(params, tire, config, 0.005)
    vx = 15.0
    omega = [vx / params.r_eff_m] * 4
    out = terms.evaluate(vx, 0.0, 0.0, 0.03, omega, 0.0, 0.0, 0.9)
    assert out['fy'][0] > 0.0 and out['fy'][1] > 0.0
    assert out['f_hat'][2] > 0.0  # front lateral force turns the car left (CCW)


def test_wheel_acceleration_estimate_tracks_a_ramp(params, tire, config):
    terms = VehicleTerms(params, tire, config, 0.005)
    for i in range(200):
        w = [30.0 + 5.0 * 0.005 * i] * 4
        acc = terms.wheel_accel(w)
    assert acc[0] == pytest.approx(5.0, rel=0.02)


def test_yaw_integral_restores_heading_and_is_clamped(config):
    dt = 0.005
    smc = SlidingModeController(config, dt)
    lam = config.smc_yaw_integral_gain_1ps
    zero = (0.0, 0.0, 0.0)
    # a constant yaw-rate error: the surface grows with its integral (the heading error)
    for _ in range(20):
        _, s = smc.control((10.0, 0.0, 0.01), (10.0, 0.0, 0.0), zero, zero)
    assert s[2] == pytest.approx(0.01 + lam * 0.01 * 20 * dt)
    for _ in range(100000):
        _, s = smc.control((10.0, 0.0, 0.01), (10.0, 0.0, 0.0), zero, zero)
    assert s[2] == pytest.approx(0.01 + config.smc_yaw_integral_limit_radps)  # anti-windup
    # the closed yaw channel r' = v3 with zero drift: heading error returns to zero
    smc.reset()
    r, heading = 0.02, 0.0
    for _ in range(int(8.0 / dt)):
        v, _ = smc.control((10.0, 0.0, r), (10.0, 0.0, 0.0), zero, zero)
        r += v[2] * dt
        heading += r * dt
    assert abs(heading) < 1e-4 and abs(r) < 1e-4


def test_eq3_sums_of_the_drift_are_the_models_bx_and_by(params):
    """body_forces with the float rows = Bx fx + By fy of the validated numpy forms (eq. 3)."""
    import math

    import numpy as np

    from fourwia_model import kinematics as kin

    rng = np.random.default_rng(4)
    scale = np.array([params.mass_kg, params.mass_kg, params.i_z_kgm2])
    for _ in range(50):
        d = rng.uniform(-0.5, 0.5)
        fx, fy = rng.normal(scale=2000.0, size=4), rng.normal(scale=2000.0, size=4)
        got = kin.body_forces(kin.effectiveness_rows(params, math.cos(d), math.sin(d)),
                              kin.lateral_effectiveness_rows(params, math.cos(d), math.sin(d)),
                              fx.tolist(), fy.tolist())
        want = scale * (kin.force_effectiveness(params, d) @ fx
                        + kin.lateral_force_effectiveness(params, d) @ fy)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-6)
