"""Sliding-mode high-level controller of paper Sec. 4.1 (eqs. 40-45).

The virtual control v is the generalised acceleration [ax (m/s^2), ay (m/s^2), yaw accel
(rad/s^2)] that the wheel torques must produce, i.e. v = B U with B of eq. 6. The plant is
written (eq. 6/40) as  x_dot = f(x) + v  with

    f(x) = [vy r - c vx^2 / M, -vx r, 0] + B_y F_y - B_x (I_w omega_dot / R_eff + F_roll)

and per channel n (eq. 41-45):

    S_n = x_n - x_nr
    v_n = -f_hat_n(x) + x_nr_dot - K_n sat(S_n / Phi_n)

f_hat uses only measurements and nominal models: slip angles and slip ratios from the measured
vehicle speeds, yaw rate, steering and wheel speeds (eqs. 7-9, derived from the wheel positions),
normal loads with load transfer from the measured accelerations, F_y-hat from the nominal tire
model at the friction the controller believes in (combined slip: the friction ellipse reduces
F_y-hat when the wheel also drives, the conservative estimate the paper asks for), rolling
resistance of eq. 12, aerodynamic drag, and a dirty derivative of the measured wheel speeds.
"""

from __future__ import annotations

import math

import numpy as np

from fourwia_model.kinematics import (
    body_forces,
    effectiveness_rows,
    lateral_effectiveness_rows,
    normal_loads_scalar,
    rolling_resistance_scalar,
    slip_angle_scalar,
    slip_ratio_scalar,
    wheel_velocities_scalar,
)

from .config import ControllerConfig


def sat(x: float) -> float:
    """Saturation function replacing sgn in the boundary layer (eq. 45)."""
    return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)


class VehicleTerms:
    """Per-wheel quantities and the drift f_hat(x) of eq. 40 from measurements + nominal models.

    :param params: nominal VehicleParams
    :param tire: nominal TireModel (forces_scalar or forces)
    :param config: ControllerConfig
    :param dt_s: controller period, s
    """

    def __init__(self, params, tire, config: ControllerConfig, dt_s: float) -> None:
        self.p = params
        self.tire = tire
        self.cfg = config
        self.dt_s = float(dt_s)
        self.m = float(params.mass_kg)
        self.iz = float(params.i_z_kgm2)
        self.iw = float(params.i_w_kgm2)
        self.r = float(params.r_eff_m)
        self._wx = tuple(float(x) for x in params.wheel_x_m)
        self._wy = tuple(float(y) for y in params.wheel_y_m)
        self.c_drag = float(params.aero_drag_coeff)
        self.roll_a = float(params.roll_a)
        self.roll_b = float(params.roll_b)
        self._forces = tire.forces_scalar
        self._alpha = math.exp(-self.dt_s / config.smc_wheel_accel_tau_s)
        self._accel_gain = (1.0 - self._alpha) / (self._alpha * self.dt_s)
        self.reset()

    def reset(self) -> None:
        """Forget the wheel-speed filter."""
        self._omega_f: list[float] | None = None

    def wheel_accel(self, omega: list[float]) -> list[float]:
        """Dirty derivative of the wheel speeds: (omega - lowpass(omega)) / ~tau, rad/s^2."""
        # gain (1 - a) / (a dt) ~ 1/tau makes a ramp give its exact slope in steady state
        gain = self._accel_gain
        if self._omega_f is None:
            self._omega_f = list(omega)
            return [0.0, 0.0, 0.0, 0.0]
        a = self._alpha
        out = []
        for i in range(4):
            f = a * self._omega_f[i] + (1.0 - a) * omega[i]
            self._omega_f[i] = f
            out.append((omega[i] - f) * gain)
        return out

    def normal_loads(self, ax: float, ay: float) -> tuple[float, float, float, float]:
        """Normal loads with longitudinal and lateral load transfer, N (fl, fr, rl, rr)."""
        return normal_loads_scalar(self.p, ax, ay)

    def free_rolling_omega(self, vx: float, vy: float, yaw_rate: float,
                           delta: float) -> list[float]:
        """Wheel speeds at zero slip from the body motion (eq. 8, v_long / R), rad/s."""
        v_long, _ = wheel_velocities_scalar(self._wx, self._wy, vx, vy, yaw_rate,
                                            math.cos(delta), math.sin(delta))
        return [v / self.r for v in v_long]

    def evaluate(self, vx: float, vy: float, yaw_rate: float, delta: float, omega: list[float],
                 ax: float, ay: float, mu: float) -> dict:
        """Drift f_hat (eq. 40 without v) and per-wheel quantities.

        :return: dict with f_hat [3], fz [4], fy [4] (wheel frame), froll [4], omega_dot [4],
            v_long [4], slip [4], alpha [4]
        """
        c = math.cos(delta)
        s = math.sin(delta)
        v_long, v_lat = wheel_velocities_scalar(self._wx, self._wy, vx, vy, yaw_rate, c, s)
        v_min = self.cfg.reference_v_min_mps
        fz = self.normal_loads(ax, ay)
        omega_dot = self.wheel_accel(omega)
        fy = [0.0] * 4
        froll = [0.0] * 4
        slip = [0.0] * 4
        alpha = [0.0] * 4
        for i in range(4):
            vl = v_long[i]
            wr = omega[i] * self.r
            si = slip_ratio_scalar(wr, vl, v_min)[0]               # eq. 9, regularised
            ai = slip_angle_scalar(v_lat[i], vl, v_min)            # eq. 7 from geometry
            slip[i] = si
            alpha[i] = ai
            fy[i] = self._forces(si, ai, fz[i], mu)[1]
            froll[i] = rolling_resistance_scalar(fz[i], vl, wr, self.roll_a, self.roll_b)
        # longitudinal forces not produced by the motors: -(I_w omega_dot / R) - F_roll (eq. 5)
        fxn = [-(self.iw * omega_dot[i] / self.r) - froll[i] for i in range(4)]
        # B_x fxn + B_y fy of eq. 3 (moment arms derived from geometry)
        fx_body, fy_body, mz = body_forces(effectiveness_rows(self.p, c, s),
                                           lateral_effectiveness_rows(self.p, c, s), fxn, fy)
        f_hat = (vy * yaw_rate - self.c_drag * vx * abs(vx) / self.m + fx_body / self.m,  # eq. 40
                 -vx * yaw_rate + fy_body / self.m,
                 mz / self.iz)
        return {'f_hat': f_hat, 'fz': fz, 'fy': fy, 'froll': froll, 'omega_dot': omega_dot,
                'v_long': v_long, 'slip': slip, 'alpha': alpha}


class SlidingModeController:
    """Per-channel sliding-mode law with boundary layer (eqs. 41-45).

    The yaw surface may carry an integral term (smc_yaw_integral_gain_1ps = lambda > 0):
    S_3 = e_r + lambda * E, E = int e_r dt (clamped, anti-windup), e_r = r - r_ref; its
    equivalent control then adds -lambda * e_r so that dS_3/dt = -K_3 sat(S_3 / Phi_3).
    lambda = 0 is the paper's S_3 = r - r_ref.

    :param config: ControllerConfig (smc_k, smc_phi, smc_equivalent_control, yaw integral)
    :param dt_s: control period, s
    """

    def __init__(self, config: ControllerConfig, dt_s: float = 0.005) -> None:
        self.k = tuple(float(x) for x in config.smc_k)
        self.phi = tuple(float(x) for x in config.smc_phi)
        self.use_eq = bool(config.smc_equivalent_control)
        self.lam = float(config.smc_yaw_integral_gain_1ps)
        self.int_lim = float(config.smc_yaw_integral_limit_radps)
        self.dt_s = float(dt_s)
        self.reset()

    def reset(self) -> None:
        """Forget the integral state."""
        self.yaw_integral_rad = 0.0

    def control(self, x: tuple, x_ref: tuple, dx_ref: tuple, f_hat: tuple
                ) -> tuple[np.ndarray, tuple]:
        """Virtual control v and sliding surfaces S.

        :param x: measured [vx (m/s), vy (m/s), yaw rate (rad/s)]
        :param x_ref: reference, same units
        :param dx_ref: reference derivative, [m/s^2, m/s^2, rad/s^2]
        :param f_hat: drift estimate of eq. 40, same units as dx_ref
        :return: (v [3], S [3])
        """
        e_r = x[2] - x_ref[2]
        s3 = e_r
        extra = 0.0
        if self.lam > 0.0:
            lim = self.int_lim / self.lam
            e_int = self.yaw_integral_rad + e_r * self.dt_s
            self.yaw_integral_rad = min(max(e_int, -lim), lim)
            s3 = e_r + self.lam * self.yaw_integral_rad
            extra = -self.lam * e_r
        surf = (x[0] - x_ref[0], x[1] - x_ref[1], s3)                       # eq. 41
        v = np.empty(3)
        for n in range(3):
            eq = -f_hat[n] if self.use_eq else 0.0
            v[n] = eq + dx_ref[n] - self.k[n] * sat(surf[n] / self.phi[n])    # eqs. 44, 45
        v[2] += extra
        return v, surf
