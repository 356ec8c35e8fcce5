"""Actuator conversions: u <-> N m, clipping, the safe torque ramp."""

import numpy as np
import pytest

from fourwia_model.actuators import (
    SafeRamp,
    applied_u,
    clip_torque,
    clip_u,
    torque_to_u,
    u_to_torque,
)

K0 = 30.0


def test_torque_and_u_convert_both_ways():
    t = np.array([0.0, 15.0, -60.0, 300.0])
    np.testing.assert_array_equal(torque_to_u(t, K0), [0.0, 0.5, -2.0, 10.0])
    np.testing.assert_array_equal(u_to_torque([0.0, 0.5, -2.0, 10.0], K0), t)
    np.testing.assert_allclose(u_to_torque(torque_to_u(t, K0), K0), t, rtol=1e-15)


def test_applied_u_is_the_clipped_conversion():
    t = np.array([-30.0, 0.0, 150.0, 900.0])
    np.testing.assert_array_equal(applied_u(t, K0, 0.0, 10.0), [0.0, 0.0, 5.0, 10.0])
    np.testing.assert_array_equal(applied_u(t, K0, -1.0, 10.0), [-1.0, 0.0, 5.0, 10.0])
    # the same arithmetic as np.clip(T / k0, ...), bit for bit
    rng = np.random.default_rng(0)
    t = rng.uniform(-400.0, 400.0, 1000)
    assert np.array_equal(applied_u(t, K0, -2.0, 10.0), np.clip(t / K0, -2.0, 10.0))
    np.testing.assert_array_equal(clip_u([-5.0, 3.0, 12.0], 0.0, 10.0), [0.0, 3.0, 10.0])


def test_clip_torque_uses_the_motor_range():
    np.testing.assert_array_equal(clip_torque([-50.0, 100.0, 400.0], K0, -1.0, 10.0),
                                  [-30.0, 100.0, 300.0])


def test_safe_ramp_holds_then_ramps_every_torque_to_zero():
    ramp = SafeRamp(2000.0, hold_s=0.05)
    t = np.array([100.0, -100.0, 20.0, 0.0])
    np.testing.assert_array_equal(ramp.torque_after(t, 0.0), t)
    np.testing.assert_array_equal(ramp.torque_after(t, 0.05), t)          # held
    np.testing.assert_allclose(ramp.torque_after(t, 0.06), [80.0, -80.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_array_equal(ramp.torque_after(t, 1.0), np.zeros(4))  # and stays at zero
    # no sign change, never beyond the held torque
    for e in np.linspace(0.0, 0.2, 41):
        out = ramp.torque_after(t, e)
        assert np.all(np.abs(out) <= np.abs(t)) and np.all(out * t >= 0.0)


def test_safe_ramp_steps_reach_the_same_torque_as_the_elapsed_form():
    ramp = SafeRamp(2000.0)
    u = np.array([3.0, -2.0, 0.1, 0.0])
    dt = 0.005
    for n in range(1, 10):
        u = ramp.step_u(u, dt, K0)
        np.testing.assert_allclose(
            u, ramp.torque_after(np.array([90.0, -60.0, 3.0, 0.0]), n * dt) / K0, atol=1e-12)
    np.testing.assert_array_equal(ramp.step_u(np.zeros(4), dt, K0), np.zeros(4))


@pytest.mark.parametrize('kwargs', [dict(rate_nm_per_s=0.0), dict(rate_nm_per_s=float('nan')),
                                    dict(rate_nm_per_s=10.0, hold_s=-1.0)])
def test_safe_ramp_refuses_bad_settings(kwargs):
    with pytest.raises(ValueError):
        SafeRamp(**kwargs)
