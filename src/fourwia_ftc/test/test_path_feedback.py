"""Path feedback (heading and lateral offset on the yaw-rate reference): signs, bounds, noise,
the outer loop's damping, configuration."""

import dataclasses
import math

import numpy as np
import pytest

from fourwia_ftc.config import ControllerConfig, config_from_dict, parameter_name
from fourwia_ftc.path_feedback import PathFeedback

DT = 0.005


def _drive(pf, n, v=25.0, psi=0.0, y=0.0, r_ref=0.0, x0=0.0):
    """Feed n samples of a car at constant heading psi and lateral position y; return r_c."""
    r_c = 0.0
    for k in range(n):
        r_c = pf.update(x0 + v * k * DT, y, psi, v, 0.0, 0.0, r_ref)
    return r_c


def test_no_correction_on_the_intended_path(config):
    pf = PathFeedback(config, DT)
    assert _drive(pf, 600) == pytest.approx(0.0, abs=1e-12)
    assert pf.e_psi_rad == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('sign', (1.0, -1.0))
def test_heading_and_lateral_errors_give_a_correcting_bounded_yaw_rate(config, sign):
    pf = PathFeedback(config, DT)
    _drive(pf, 400)                                   # settle on the line y = 0, psi = 0
    # the car sits 0.3 m to the left (sign +1) with a heading 0.01 rad to the left
    r_c = 0.0
    for k in range(400, 800):
        r_c = pf.update(25.0 * k * DT, sign * 0.3, sign * 0.01, 25.0, 0.0, 0.0, 0.0)
    assert pf.e_y_m * sign > 0.25 and pf.e_psi_rad * sign > 0.0
    assert r_c * sign < 0.0                           # turn back towards the intended path
    assert abs(r_c) <= config.path_correction_limit_radps + 1e-15


def test_errors_beyond_the_bounds_move_the_reference_no_wind_up(config):
    pf = PathFeedback(config, DT)
    _drive(pf, 400)
    for k in range(400, 2400):                        # 5 m off and 0.2 rad for 10 s
        pf.update(25.0 * k * DT, 5.0, 0.2, 25.0, 0.0, 0.0, 0.0)
    assert abs(pf.e_y_m) == pytest.approx(config.path_lateral_error_limit_m)
    assert abs(pf.e_psi_rad) == pytest.approx(config.path_heading_error_limit_rad)
    # back on the new line with the new heading: the errors are at most the bounds
    for k in range(2400, 2410):
        pf.update(25.0 * k * DT, 5.0, 0.2, 25.0, 0.0, 0.0, 0.0)
    assert abs(pf.e_y_m) <= config.path_lateral_error_limit_m + 1e-9


def test_the_reference_follows_the_reference_yaw_rate(config):
    """A car turning exactly at r_ref gets no correction (the reference heading integrates r_ref,
    the reference position uses the car's own velocity)."""
    pf = PathFeedback(config, DT)
    v, r = 12.0, 0.2
    psi = x = y = 0.0
    r_c = 0.0
    for _ in range(2000):
        r_c = pf.update(x, y, psi, v, 0.3, r, r)
        x += DT * (v * math.cos(psi) - 0.3 * math.sin(psi))
        y += DT * (v * math.sin(psi) + 0.3 * math.cos(psi))
        psi += DT * r
    assert abs(pf.e_psi_rad) < 2e-3 and abs(pf.e_y_m) < 0.02
    assert abs(r_c) < 2e-3


def test_pose_noise_leaves_a_small_correction(config):
    """Default GPS/INS noise (0.02 m, 0.002 rad, gyro 0.002 rad/s): the correction stays far
    below the yaw-rate sensor noise, so it puts no jitter on the torques."""
    rng = np.random.default_rng(3)
    pf = PathFeedback(config, DT)
    out = []
    for k in range(2000):
        out.append(pf.update(25.0 * k * DT + 0.02 * rng.standard_normal(),
                             0.02 * rng.standard_normal(), 0.002 * rng.standard_normal(),
                             25.0 + 0.05 * rng.standard_normal(), 0.02 * rng.standard_normal(),
                             0.002 * rng.standard_normal(), 0.0))
    out = np.array(out[400:])
    assert np.std(out) < 5e-4 and np.max(np.abs(out)) < 2e-3


def test_outer_loop_is_damped_on_an_ideal_inner_loop(config):
    """With r = r_ref + r_c (ideal yaw loop), a 0.5 m offset returns without overshooting by more
    than a few percent (critically damped by design), within about 12 s at any speed."""
    for v in (8.0, 25.0):
        pf = PathFeedback(config, DT)
        x = psi = 0.0
        y = 0.0
        for _ in range(400):                         # settle on y = 0
            pf.update(x, y, psi, v, 0.0, 0.0, 0.0)
            x += v * DT
        y = 0.5                                       # a lateral jump (e.g. a GPS re-fix)
        ys = []
        r = 0.0
        for _ in range(int(15.0 / DT)):
            r_c = pf.update(x, y, psi, v, 0.0, r, 0.0)
            r = r_c
            x += DT * v * math.cos(psi)
            y += DT * v * math.sin(psi)
            psi += DT * r
            ys.append(y)
        ys = np.array(ys)
        assert ys.min() > -0.05 * 0.5, v            # no overshoot to speak of
        assert abs(ys[int(12.0 / DT)]) < 0.1 * 0.5, v


def test_bad_input_raises(config):
    pf = PathFeedback(config, DT)
    with pytest.raises(ValueError):
        pf.update(0.0, math.nan, 0.0, 20.0, 0.0, 0.0, 0.0)


def test_config_names_defaults_and_validation():
    cfg = ControllerConfig()
    assert cfg.path_feedback is True
    assert parameter_name('path_feedback') == 'path.feedback'
    assert parameter_name('path_heading_gain_1ps') == 'path.heading_gain_1ps'
    assert config_from_dict({'path.feedback': False}).path_feedback is False
    for name, bad in (('path_heading_gain_1ps', -1.0), ('path_lateral_error_limit_m', 0.0),
                      ('path_pose_filter_tau_s', 0.0), ('path_feedback', 1),
                      ('diag_yaw_guard', -0.5)):
        with pytest.raises(ValueError, match=name):
            dataclasses.replace(cfg, **{name: bad})
