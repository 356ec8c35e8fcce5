"""Wheel kinematics, slips, rolling resistance, normal loads and the effectiveness matrix.

Paper eq. 3, 6-9 and 12.

One place for these formulas, shared by plant, diagnosis and controller. Geometry (ISO 8855):
wheel i sits at (x_i, y_i) from the CG with x = +l_f front, -l_r rear and y = +l_s left, -l_s
right. The front wheels are steered by the road-wheel angle delta (rad, positive to the left).

The printed eq. 7 has typos (rear wheels use l_f; the track term enters the numerator as written
here, not the denominator); everything below is derived from the rigid-body velocity
v_i = v_cg + Omega_z x r_i = (vx - Omega_z y_i, vy + Omega_z x_i) rotated into the wheel frame.
"""

import math
from typing import List, Sequence, Tuple

import numpy as np

from .params import VehicleParams

V_MIN_MPS = 0.5
"""Low-speed regularisation floor (m/s) of the slip denominators (eq. 7, 9)."""

ROLL_SIGN_EPS_MPS = 0.1
"""Wheel surface speed (m/s) over which the rolling-resistance sign goes to zero (eq. 12)."""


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


# ============================================================================ fast scalar forms
# Eqs. 7-9 written ONCE, in plain floats and ``math`` (no numpy, no validation): the per-sample
# hot paths (plant integrator, diagnosis, controller) call these; the validated numpy functions
# further down are built on them. Keep the operation order: results are compared bit for bit.

def wheel_velocities_scalar(x_m: Sequence[float], y_m: Sequence[float], vx: float, vy: float,
                            yaw_rate: float, cos_d: float,
                            sin_d: float) -> Tuple[List[float], List[float]]:
    """Wheel-centre velocities in each wheel's own frame (eq. 8 generalised to include v_lat).

    Body frame: v_i = (vx - yaw_rate*y_i, vy + yaw_rate*x_i); the two steered front wheels are
    rotated by -delta into the wheel frame: v_long = vbx cos(delta) + vby sin(delta),
    v_lat = -vbx sin(delta) + vby cos(delta); the rear wheels keep the body frame.

    :param x_m: wheel x positions from the CG [4] (fl, fr, rl, rr), m.
    :param y_m: wheel y positions from the CG [4], m.
    :param vx: CG longitudinal speed, m/s.
    :param vy: CG lateral speed, m/s.
    :param yaw_rate: yaw rate, rad/s (CCW +).
    :param cos_d: cos(delta), delta the front road-wheel angle.
    :param sin_d: sin(delta).
    :returns: (v_long_mps[4], v_lat_mps[4]) as lists.
    """
    bx0 = vx - yaw_rate * y_m[0]  # eq. 8 (body frame)
    by0 = vy + yaw_rate * x_m[0]
    bx1 = vx - yaw_rate * y_m[1]
    by1 = vy + yaw_rate * x_m[1]
    return ([bx0 * cos_d + by0 * sin_d, bx1 * cos_d + by1 * sin_d,
             vx - yaw_rate * y_m[2], vx - yaw_rate * y_m[3]],
            [-bx0 * sin_d + by0 * cos_d, -bx1 * sin_d + by1 * cos_d,
             vy + yaw_rate * x_m[2], vy + yaw_rate * x_m[3]])


def slip_ratio_scalar(v_surface: float, v_long: float, v_min: float) -> Tuple[float, float]:
    """Longitudinal slip ratio of one wheel, eq. 9: s = (omega R - V) / max(|V|, |omega R|, v_min).

    :param v_surface: wheel surface speed omega R, m/s.
    :param v_long: wheel-centre longitudinal speed (wheel frame), m/s.
    :param v_min: regularisation floor of the denominator, m/s (> 0).
    :returns: (s, den): the slip ratio (-) and its denominator (m/s); R / den is ds/d(omega),
        which the plant's implicit wheel update needs.
    """
    avl = v_long if v_long >= 0.0 else -v_long
    avr = v_surface if v_surface >= 0.0 else -v_surface
    den = avl if avl > avr else avr
    if den < v_min:
        den = v_min
    return (v_surface - v_long) / den, den  # eq. 9


def slip_angle_scalar(v_lat: float, v_long: float, v_min: float) -> float:
    """Slip angle of one wheel, alpha = atan(v_lat / max(|v_long|, v_min)) (eq. 7 derived).

    ISO sign: alpha > 0 when the wheel centre moves to the wheel's left; the tire force then
    points right (Fy = -C_alpha*alpha).

    :param v_lat: wheel-frame lateral speed, m/s.
    :param v_long: wheel-frame longitudinal speed, m/s.
    :param v_min: regularisation floor, m/s (> 0).
    :returns: alpha, rad.
    """
    avl = v_long if v_long >= 0.0 else -v_long
    return math.atan(v_lat / (avl if avl > v_min else v_min))  # eq. 7 (derived)


def rolling_resistance_scalar(fz_n: float, v_long: float, v_surface: float, roll_a: float,
                              roll_b: float) -> float:
    """Rolling-resistance force of one wheel, eq. 12: Fz (a + b V^2), opposing the rolling.

    The sign follows the wheel's surface speed omega R, smoothed linearly to zero over
    :data:`ROLL_SIGN_EPS_MPS` (no discontinuity at standstill).

    :param fz_n: normal load, N.
    :param v_long: wheel-centre longitudinal speed V (wheel frame), m/s.
    :param v_surface: wheel surface speed omega R, m/s.
    :param roll_a: rolling-resistance coefficient a (-).
    :param roll_b: rolling-resistance coefficient b, s^2/m^2.
    :returns: F_roll, N (positive while rolling forwards).
    """
    sign = v_surface / ROLL_SIGN_EPS_MPS
    if sign > 1.0:
        sign = 1.0
    elif sign < -1.0:
        sign = -1.0
    return fz_n * (roll_a + roll_b * v_long * v_long) * sign  # eq. 12


# ============================================================================ validated forms

def wheel_positions(p: VehicleParams) -> Tuple[np.ndarray, np.ndarray]:
    """Wheel-centre positions relative to the CG in the body frame.

    :param p: vehicle parameters.
    :returns: (x_m[4], y_m[4]) in wheel order fl, fr, rl, rr.
    """
    return np.array(p.wheel_x_m), np.array(p.wheel_y_m)


def wheel_velocities(p: VehicleParams, vx: float, vy: float, yaw_rate: float,
                     delta: float) -> Tuple[np.ndarray, np.ndarray]:
    """Wheel-centre velocity in each wheel's own frame (eq. 8 generalised to include v_lat).

    Validated form of :func:`wheel_velocities_scalar`.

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
    v_long, v_lat = wheel_velocities_scalar(p.wheel_x_m, p.wheel_y_m, vx, vy, r, math.cos(d),
                                            math.sin(d))
    return np.array(v_long), np.array(v_lat)


def slip_ratios(omega_radps, v_long, r_eff_m: float, v_min: float = V_MIN_MPS) -> np.ndarray:
    """Longitudinal slip ratios, eq. 9 (validated form of :func:`slip_ratio_scalar`).

    :param omega_radps: wheel speeds, rad/s (any shape, e.g. [4]).
    :param v_long: wheel-centre longitudinal speeds, m/s (same shape).
    :param r_eff_m: effective rolling radius, m.
    :param v_min: regularisation floor of the denominator, m/s (> 0).
    :returns: s, same shape, in [-1, 1] for forward motion.
    :raises ValueError: on non-finite or wrongly shaped input.
    """
    om = _check('omega_radps', omega_radps)
    v = _check('v_long', v_long)
    if om.shape != v.shape:
        raise ValueError(f'omega_radps {om.shape} and v_long {v.shape} shapes differ')
    if not r_eff_m > 0.0 or not v_min > 0.0:
        raise ValueError('r_eff_m and v_min must be > 0')
    vr = om * r_eff_m
    vm = float(v_min)
    s = [slip_ratio_scalar(a, b, vm)[0] for a, b in zip(vr.ravel().tolist(), v.ravel().tolist())]
    return np.array(s).reshape(v.shape)


def slip_angles(v_long, v_lat, v_min: float = V_MIN_MPS) -> np.ndarray:
    """Slip angles, eq. 7 derived (validated form of :func:`slip_angle_scalar`).

    :param v_long: wheel-frame longitudinal speeds, m/s (any shape, e.g. [4]).
    :param v_lat: wheel-frame lateral speeds, m/s (same shape).
    :param v_min: regularisation floor, m/s (> 0).
    :returns: alpha_rad, same shape.
    :raises ValueError: on non-finite or wrongly shaped input.
    """
    vl = _check('v_long', v_long)
    vt = _check('v_lat', v_lat)
    if vl.shape != vt.shape:
        raise ValueError(f'v_long {vl.shape} and v_lat {vt.shape} shapes differ')
    if not v_min > 0.0:
        raise ValueError('v_min must be > 0')
    vm = float(v_min)
    alpha = [slip_angle_scalar(b, a, vm) for a, b in zip(vl.ravel().tolist(), vt.ravel().tolist())]
    return np.array(alpha).reshape(vl.shape)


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
    rows = np.array(effectiveness_rows(p, math.cos(d), math.sin(d)))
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
    rows = np.array(lateral_effectiveness_rows(p, math.cos(d), math.sin(d)))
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


def effectiveness_rows(p: VehicleParams, cos_d: float, sin_d: float
                       ) -> Tuple[Tuple[float, ...], Tuple[float, ...], Tuple[float, ...]]:
    """Geometry of Bx (eq. 3) in plain floats: body (Fx, Fy, Mz) per unit longitudinal tire
    force of each wheel, before the 1/M, 1/M, 1/Iz scaling (hot-path form, no validation).

    Row 2 holds the yaw moment arms x_i sin d_i - y_i cos d_i (d_i = delta front, 0 rear).

    :param p: vehicle parameters (l_f_m, l_s_m).
    :param cos_d: cos(delta), delta the front road-wheel angle.
    :param sin_d: sin(delta).
    :returns: three rows of four (fl, fr, rl, rr): [-, -, m].
    """
    lf, ls = p.l_f_m, p.l_s_m
    return ((cos_d, cos_d, 1.0, 1.0),
            (sin_d, sin_d, 0.0, 0.0),
            (lf * sin_d - ls * cos_d, lf * sin_d + ls * cos_d, -ls, ls))


def lateral_effectiveness_rows(p: VehicleParams, cos_d: float, sin_d: float
                               ) -> Tuple[Tuple[float, ...], Tuple[float, ...], Tuple[float, ...]]:
    """Geometry of By (eq. 3) in plain floats: body (Fx, Fy, Mz) per unit lateral tire force of
    each wheel, before the 1/M, 1/M, 1/Iz scaling (hot-path form, no validation).

    Row 2 holds the yaw moment arms x_i cos d_i + y_i sin d_i (d_i = delta front, 0 rear).

    :param p: vehicle parameters (l_f_m, l_r_m, l_s_m).
    :param cos_d: cos(delta), delta the front road-wheel angle.
    :param sin_d: sin(delta).
    :returns: three rows of four (fl, fr, rl, rr): [-, -, m].
    """
    lf, lr, ls = p.l_f_m, p.l_r_m, p.l_s_m
    return ((-sin_d, -sin_d, 0.0, 0.0),
            (cos_d, cos_d, 1.0, 1.0),
            (lf * cos_d + ls * sin_d, lf * cos_d - ls * sin_d, -lr, -lr))


def body_forces(bx_rows, by_rows, fx: Sequence[float], fy: Sequence[float]
                ) -> Tuple[float, float, float]:
    """Eq. 3 without the mass scaling: body Fx (N), Fy (N) and yaw moment Mz (N m) of the
    wheel-frame tire forces, Bx fx + By fy with the rows of :func:`effectiveness_rows` and
    :func:`lateral_effectiveness_rows`.

    :param bx_rows: effectiveness_rows(p, cos d, sin d).
    :param by_rows: lateral_effectiveness_rows(p, cos d, sin d).
    :param fx: longitudinal tire forces [4] (wheel frames), N.
    :param fy: lateral tire forces [4] (wheel frames), N.
    """
    out = []
    for bx, by in zip(bx_rows, by_rows):
        out.append(bx[0] * fx[0] + bx[1] * fx[1] + bx[2] * fx[2] + bx[3] * fx[3]
                   + by[0] * fy[0] + by[1] * fy[1] + by[2] * fy[2] + by[3] * fy[3])
    return out[0], out[1], out[2]
