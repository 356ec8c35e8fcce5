"""Wheel kinematics, slips, normal loads and the control-effectiveness matrix (paper eq. 3, 6-9).

One place for these formulas, shared by plant, diagnosis and controller. Geometry (ISO 8855):
wheel i sits at (x_i, y_i) from the CG with x = +l_f front, -l_r rear and y = +l_s left, -l_s
right. The front wheels are steered by the road-wheel angle delta (rad, positive to the left).

The printed eq. 7 has typos (rear wheels use l_f; the track term enters the numerator as written
here, not the denominator); everything below is derived from the rigid-body velocity
v_i = v_cg + Omega_z x r_i = (vx - Omega_z y_i, vy + Omega_z x_i) rotated into the wheel frame.
"""

import math
from typing import Tuple

import numpy as np

from .params import VehicleParams

V_MIN_MPS = 0.5
"""Low-speed regularisation floor (m/s) of the slip denominators (eq. 7, 9)."""


def _check(name: str, value, shape=None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if shape is not None and arr.shape != shape:
        raise ValueError(f'{name} must have shape {shape}, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} must be finite, got {arr!r}')
    return arr


def _check_scalar(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(x):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return x


def wheel_positions(p: VehicleParams) -> Tuple[np.ndarray, np.ndarray]:
    """Wheel-centre positions relative to the CG in the body frame.

    :param p: vehicle parameters.
    :returns: (x_m[4], y_m[4]) in wheel order fl, fr, rl, rr.
    """
    return np.array(p.wheel_x_m), np.array(p.wheel_y_m)


def wheel_velocities(p: VehicleParams, vx: float, vy: float, yaw_rate: float,
                     delta: float) -> Tuple[np.ndarray, np.ndarray]:
    """Wheel-centre velocity in each wheel's own frame (eq. 8 generalised to include v_lat).

    Body frame: v_i = (vx - yaw_rate*y_i, vy + yaw_rate*x_i); front wheels rotated by -delta into
    the wheel frame: v_long = vbx cos(delta) + vby sin(delta),
    v_lat = -vbx sin(delta) + vby cos(delta).

    :param p: vehicle parameters.
    :param vx: CG longitudinal speed, m/s.
    :param vy: CG lateral speed, m/s.
    :param yaw_rate: yaw rate, rad/s (CCW +).
    :param delta: front road-wheel angle, rad.
    :returns: (v_long_mps[4], v_lat_mps[4]).
    :raises ValueError: on non-finite input.
    """
    vx = _check_scalar('vx', vx)
    vy = _check_scalar('vy', vy)
    r = _check_scalar('yaw_rate', yaw_rate)
    d = _check_scalar('delta', delta)
    c, s = math.cos(d), math.sin(d)
    v_long = np.empty(4)
    v_lat = np.empty(4)
    for i, (xi, yi) in enumerate(zip(p.wheel_x_m, p.wheel_y_m)):
        vbx = vx - r * yi  # eq. 8 (body frame)
        vby = vy + r * xi
        if i < 2:  # steered front wheels
            v_long[i] = vbx * c + vby * s
            v_lat[i] = -vbx * s + vby * c
        else:
            v_long[i] = vbx
            v_lat[i] = vby
    return v_long, v_lat


def slip_ratios(omega_radps, v_long, r_eff_m: float, v_min: float = V_MIN_MPS) -> np.ndarray:
    """Longitudinal slip ratios, eq. 9: s = (omega R - V) / max(|V|, |omega R|, v_min).

    :param omega_radps: wheel speeds [4], rad/s.
    :param v_long: wheel-centre longitudinal speeds [4], m/s.
    :param r_eff_m: effective rolling radius, m.
    :param v_min: regularisation floor of the denominator, m/s (> 0).
    :returns: s[4] in [-1, 1] for forward motion.
    :raises ValueError: on non-finite or wrongly shaped input.
    """
    om = _check('omega_radps', omega_radps)
    v = _check('v_long', v_long)
    if om.shape != v.shape:
        raise ValueError(f'omega_radps {om.shape} and v_long {v.shape} shapes differ')
    if not r_eff_m > 0.0 or not v_min > 0.0:
        raise ValueError('r_eff_m and v_min must be > 0')
    vr = om * r_eff_m
    den = np.maximum(np.maximum(np.abs(v), np.abs(vr)), v_min)
    return (vr - v) / den  # eq. 9


def slip_angles(v_long, v_lat, v_min: float = V_MIN_MPS) -> np.ndarray:
    """Slip angles alpha = atan(v_lat / max(|v_long|, v_min)) per wheel frame (eq. 7 derived).

    ISO sign: alpha > 0 when the wheel centre moves to the wheel's left; the tire force then points
    right (Fy = -C_alpha*alpha).

    :param v_long: wheel-frame longitudinal speeds [4], m/s.
    :param v_lat: wheel-frame lateral speeds [4], m/s.
    :param v_min: regularisation floor, m/s (> 0).
    :returns: alpha_rad[4].
    """
    vl = _check('v_long', v_long)
    vt = _check('v_lat', v_lat)
    if vl.shape != vt.shape:
        raise ValueError(f'v_long {vl.shape} and v_lat {vt.shape} shapes differ')
    if not v_min > 0.0:
        raise ValueError('v_min must be > 0')
    return np.arctan(vt / np.maximum(np.abs(vl), v_min))  # eq. 7 (derived)


def static_normal_loads(p: VehicleParams) -> np.ndarray:
    """Static normal loads Fz[4] (N): front axle carries m g l_r / L, rear m g l_f / L, split L/R.

    :param p: vehicle parameters.
    """
    return normal_loads(p, 0.0, 0.0)


def normal_loads(p: VehicleParams, ax_mps2: float, ay_mps2: float) -> np.ndarray:
    """Normal loads with quasi-static longitudinal and lateral load transfer (N).

    Longitudinal: the pitch moment m ax h moves m ax h / L from the front axle to the rear, i.e.
    -/+ m ax h / (2 L) per wheel. Lateral: the roll moment m ay h is reacted by the two axles with
    arms 2 l_s; the front share phi_f carries phi_f m ay h / (2 l_s) from its left to its right
    wheel (rear: 1 - phi_f), so ay > 0 (left turn) loads the right (outer) wheels. Loads are
    clipped at 0. Roll/pitch dynamics and suspension geometry are neglected (3-DOF model).

    :param p: vehicle parameters.
    :param ax_mps2: CG longitudinal acceleration (body frame), m/s^2.
    :param ay_mps2: CG lateral acceleration (body frame), m/s^2.
    :returns: fz_n[4].
    """
    ax = _check_scalar('ax_mps2', ax_mps2)
    ay = _check_scalar('ay_mps2', ay_mps2)
    fz = normal_loads_scalar(p, ax, ay)
    return np.array(fz)


def normal_loads_scalar(p: VehicleParams, ax: float,
                        ay: float) -> Tuple[float, float, float, float]:
    """Float version of :func:`normal_loads` without validation (plant hot path)."""
    m = p.mass_kg
    big_l = p.l_f_m + p.l_r_m
    f_front = 0.5 * m * p.g_mps2 * p.l_r_m / big_l
    f_rear = 0.5 * m * p.g_mps2 * p.l_f_m / big_l
    d_long = 0.5 * m * ax * p.h_cg_m / big_l
    d_lat = m * ay * p.h_cg_m / (2.0 * p.l_s_m)
    d_lat_f = p.lat_transfer_front_share * d_lat
    d_lat_r = d_lat - d_lat_f
    fl = f_front - d_long - d_lat_f
    fr = f_front - d_long + d_lat_f
    rl = f_rear + d_long - d_lat_r
    rr = f_rear + d_long + d_lat_r
    return (fl if fl > 0.0 else 0.0, fr if fr > 0.0 else 0.0,
            rl if rl > 0.0 else 0.0, rr if rr > 0.0 else 0.0)


def force_effectiveness(p: VehicleParams, delta: float) -> np.ndarray:
    """Bx of eq. 3: maps longitudinal tire forces Fx[4] (wheel frames) to (ax, ay, yaw accel).

    Yaw row from geometry: a unit force along wheel i's heading (cos d_i, sin d_i) at (x_i, y_i)
    gives the moment x_i sin d_i - y_i cos d_i (d_i = delta front, 0 rear).

    :param p: vehicle parameters.
    :param delta: front road-wheel angle, rad.
    :returns: 3x4 matrix.
    """
    d = _check_scalar('delta', delta)
    c, s = math.cos(d), math.sin(d)
    lf, lr, ls = p.l_f_m, p.l_r_m, p.l_s_m
    del lr  # rear longitudinal forces have no moment arm along x
    rows = np.array([
        [c, c, 1.0, 1.0],
        [s, s, 0.0, 0.0],
        [lf * s - ls * c, lf * s + ls * c, -ls, ls],
    ])
    return rows * np.array([[1.0 / p.mass_kg], [1.0 / p.mass_kg], [1.0 / p.i_z_kgm2]])  # eq. 3


def lateral_force_effectiveness(p: VehicleParams, delta: float) -> np.ndarray:
    """By of eq. 3: maps lateral tire forces Fy[4] (wheel frames) to (ax, ay, yaw accel).

    Yaw row from geometry: a unit force along wheel i's lateral axis (-sin d_i, cos d_i) gives
    x_i cos d_i + y_i sin d_i (the printed eq. 2/3 differ in sign of the l_s terms and use l_r
    wrongly).

    :param p: vehicle parameters.
    :param delta: front road-wheel angle, rad.
    :returns: 3x4 matrix.
    """
    d = _check_scalar('delta', delta)
    c, s = math.cos(d), math.sin(d)
    lf, lr, ls = p.l_f_m, p.l_r_m, p.l_s_m
    rows = np.array([
        [-s, -s, 0.0, 0.0],
        [c, c, 1.0, 1.0],
        [lf * c + ls * s, lf * c - ls * s, -lr, -lr],
    ])
    return rows * np.array([[1.0 / p.mass_kg], [1.0 / p.mass_kg], [1.0 / p.i_z_kgm2]])  # eq. 3


def effectiveness_matrix(p: VehicleParams, delta: float, gains) -> np.ndarray:
    """Control-effectiveness matrix B = Bx / R_eff * diag(k) (eq. 6): (ax, ay, yaw accel) per u.

    :param p: vehicle parameters.
    :param delta: front road-wheel angle, rad.
    :param gains: motor gains k[4] (Nm per unit u), e.g. nominal k0 or the estimated k_hat.
    :returns: 3x4 matrix; row 0 ax per u, row 1 ay per u, row 2 yaw acceleration per u.
    :raises ValueError: on non-finite input or wrong length.
    """
    k = _check('gains', gains, (4,))
    return force_effectiveness(p, delta) * (k / p.r_eff_m)[None, :]  # eq. 6
