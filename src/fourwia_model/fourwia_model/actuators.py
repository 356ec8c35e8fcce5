"""Actuator conversions shared by the controller, the simulator and the vehicle bridge.

Control signal u (dimensionless, eq. 4: T = k u) <-> torque in N m at the nominal gain k0,
clipping to the motor limits, and the speed-following driver's equal torque split (the
uncontrolled baseline of the paper, from nominal parameters only).
"""

from __future__ import annotations

import math

import numpy as np

from .params import VehicleParams

SPEED_KP_N_PER_MPS = 800.0
"""Default proportional gain of the speed-following driver, N per m/s (about 1 s time constant)."""


def speed_following_torques(v_des_mps: float, vx_mps: float, params: VehicleParams,
                            a_des_mps2: float = 0.0,
                            kp_n_per_mps: float = SPEED_KP_N_PER_MPS) -> np.ndarray:
    """Equal control signals from a simple speed-following driver (the uncontrolled baseline).

    F = m a_des + c vx^2 + a m g (feed-forward: inertia, aero drag, rolling, eq. 12)
    + Kp (v_des - vx); u_i = F R / (4 k0), clipped to [u_min, u_max]. Uses nominal parameters only.

    :param v_des_mps: desired speed, m/s.
    :param vx_mps: measured speed, m/s.
    :param params: nominal vehicle parameters.
    :param a_des_mps2: desired acceleration (profile slope), m/s^2.
    :param kp_n_per_mps: speed-error gain, N per m/s.
    :returns: u[4], equal on all wheels.
    :raises ValueError: on non-finite input.
    """
    vals = (v_des_mps, vx_mps, a_des_mps2, kp_n_per_mps)
    if not all(isinstance(v, (int, float, np.floating)) and math.isfinite(v) for v in vals):
        raise ValueError(f'speed_following_torques: inputs must be finite numbers, got {vals!r}')
    m = params.mass_kg
    force = (m * a_des_mps2 + params.aero_drag_coeff * vx_mps * abs(vx_mps)
             + params.roll_a * m * params.g_mps2 + kp_n_per_mps * (v_des_mps - vx_mps))
    u = force * params.r_eff_m / (4.0 * params.k0)
    u = min(max(u, params.u_min), params.u_max)
    return np.full(4, u)
