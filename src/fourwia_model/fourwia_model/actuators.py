"""Actuator conversions shared by the controller, the simulator and the vehicle bridge.

Control signal u (dimensionless, eq. 4: T = k u) <-> torque in N m at the nominal gain k0,
clipping to the motor-driver input range [u_min, u_max], the safe torque ramp (hold, then every
torque ramps to zero), and the speed-following driver's equal torque split (the uncontrolled
baseline of the paper, from nominal parameters only).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .params import VehicleParams


def torque_to_u(torque_nm, k0: float) -> np.ndarray:
    """Control signal for a torque command at the nominal gain: u = T / k0 (eq. 4), unclipped.

    :param torque_nm: torque per wheel, N m.
    :param k0: nominal motor gain, N m per unit u (> 0).
    :returns: u, same shape.
    """
    return np.asarray(torque_nm, dtype=float) / k0


def u_to_torque(u, k0: float) -> np.ndarray:
    """Torque command for a control signal at the nominal gain: T = k0 u (eq. 4), N m.

    :param u: control signals (-).
    :param k0: nominal motor gain, N m per unit u.
    """
    return k0 * np.asarray(u, dtype=float)


def clip_u(u, u_min: float, u_max: float) -> np.ndarray:
    """Control signals clipped to the motor-driver input range [u_min, u_max] (-)."""
    return np.clip(u, u_min, u_max)


def applied_u(torque_nm, k0: float, u_min: float, u_max: float) -> np.ndarray:
    """What the motor driver applies for a torque command: clip(T / k0, u_min, u_max) (-).

    :param torque_nm: torque command per wheel, N m.
    :param k0: nominal motor gain, N m per unit u.
    :param u_min: lower limit of the control signal (-).
    :param u_max: upper limit of the control signal (-).
    """
    return clip_u(torque_to_u(torque_nm, k0), u_min, u_max)


def clip_torque(torque_nm, k0: float, u_min: float, u_max: float) -> np.ndarray:
    """Torque command clipped to the motor range [k0 u_min, k0 u_max], N m."""
    return np.clip(torque_nm, k0 * u_min, k0 * u_max)


SAFE_RAMP_NM_PER_S = 2000.0
"""Default rate of the safe torque ramp, N m/s (300 N m to zero in 0.15 s)."""

SAFE_HOLD_S = 0.05
"""Default time the controller holds its last good command before the ramp, s."""


def _toward_zero(x: np.ndarray, amount: float) -> np.ndarray:
    """Each |x| reduced by amount (>= 0), sign kept, stopping at zero."""
    return np.sign(x) * np.maximum(np.abs(x) - amount, 0.0)


@dataclass(frozen=True)
class SafeRamp:
    """The safe torque command: the last good command is held for hold_s, then every torque
    ramps to zero at rate_nm_per_s (a motor that loses its command must not jump to zero
    torque at speed, nor keep driving).

    :ivar rate_nm_per_s: ramp rate, N m/s (> 0).
    :ivar hold_s: hold time before the ramp starts, s (>= 0).
    """

    rate_nm_per_s: float
    hold_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_nm_per_s) and self.rate_nm_per_s > 0.0):
            raise ValueError(f'rate_nm_per_s must be > 0, got {self.rate_nm_per_s!r}')
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0.0):
            raise ValueError(f'hold_s must be >= 0, got {self.hold_s!r}')

    def torque_after(self, torque_nm, elapsed_s: float) -> np.ndarray:
        """Safe torque elapsed_s after the last good command torque_nm was sent, N m."""
        drop = self.rate_nm_per_s * max(0.0, elapsed_s - self.hold_s)
        return _toward_zero(np.asarray(torque_nm, dtype=float), drop)

    def step_u(self, u, dt_s: float, k0: float) -> np.ndarray:
        """One period dt_s of the ramp applied to control signals u (k0: N m per unit u) (-).

        Used by a loop that steps the ramp each tick from the signal it applied last; the hold
        is the caller's command timeout.
        """
        return _toward_zero(np.asarray(u, dtype=float), self.rate_nm_per_s * dt_s / k0)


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
