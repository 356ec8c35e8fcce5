"""Reference model of the healthy vehicle (paper Sec. 4.1: the x_nr of eq. 41).

Longitudinal: the driver's desired speed, with its time derivative (finite difference, rate
limited). Yaw rate and lateral speed: the steady-state linear bicycle model of the *healthy*
vehicle built from nominal parameters and the nominal tire's cornering stiffness, followed by a
first-order lag; the yaw-rate target is limited by what the friction allows, |r| <= margin*mu*g/vx.
"""

from __future__ import annotations

import math

import numpy as np

from fourwia_model.kinematics import normal_loads_scalar

from .config import ControllerConfig


def cornering_stiffness_n_per_rad(tire, fz_n: float, mu: float, d_alpha_rad: float = 1e-3
                                  ) -> float:
    """Cornering stiffness -dFy/dalpha at zero slip angle of the nominal tire, N/rad.

    The sign is taken so that the result is positive whatever the tire's sign convention.

    :param tire: nominal tire model with fy_pure(slip_angle_rad, fz_n, mu)
    :param fz_n: normal load, N
    :param mu: friction coefficient
    :param d_alpha_rad: finite-difference step, rad
    """
    if hasattr(tire, 'cornering_stiffness_n_per_rad'):
        c = float(tire.cornering_stiffness_n_per_rad(fz_n))
        if math.isfinite(c) and c > 0.0:
            return c
    fy_p = float(np.asarray(tire.fy_pure(d_alpha_rad, fz_n, mu)))
    fy_m = float(np.asarray(tire.fy_pure(-d_alpha_rad, fz_n, mu)))
    c = abs(fy_p - fy_m) / (2.0 * d_alpha_rad)
    if not (math.isfinite(c) and c > 0.0):
        raise ValueError(f'nominal tire gives no cornering stiffness (got {c!r})')
    return c


class ReferenceModel:
    """Desired [vx, vy, yaw rate] and their derivatives from the driver's inputs.

    :param params: nominal VehicleParams
    :param tire: nominal TireModel
    :param config: ControllerConfig
    :param dt_s: controller period, s
    """

    def __init__(self, params, tire, config: ControllerConfig, dt_s: float) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s must be > 0, got {dt_s!r}')
        self.dt_s = float(dt_s)
        self.cfg = config
        self.g = float(params.g_mps2)
        m = float(params.mass_kg)
        lf = float(params.l_f_m)
        lr = float(params.l_r_m)
        self.wheelbase_m = lf + lr
        # static wheel loads (no load transfer) for the linear model
        fz_f, _, fz_r, _ = normal_loads_scalar(params, 0.0, 0.0)
        mu0 = config.friction_mu_nominal
        self.c_front_n_per_rad = 2.0 * cornering_stiffness_n_per_rad(tire, fz_f, mu0)
        self.c_rear_n_per_rad = 2.0 * cornering_stiffness_n_per_rad(tire, fz_r, mu0)
        # understeer gradient K_us (rad per m/s^2): delta = L r / vx + K_us ay
        self.understeer_rad_per_mps2 = (m / self.wheelbase_m) * (
            lr / self.c_front_n_per_rad - lf / self.c_rear_n_per_rad)
        self._m = m
        self._lf = lf
        self._lr = lr
        self._a_yaw = 1.0 - math.exp(-self.dt_s / config.reference_yaw_lag_s)
        self._a_lat = 1.0 - math.exp(-self.dt_s / config.reference_lateral_lag_s)
        self.reset()

    def reset(self) -> None:
        """Forget the filter states (next update starts at the steady-state target)."""
        self._r_ref = None
        self._vy_ref = 0.0
        self._vd_prev = None

    def steady_state(self, vx_mps: float, delta_rad: float) -> tuple[float, float]:
        """Steady-state (yaw rate, lateral speed) of the healthy linear bicycle model.

        :param vx_mps: longitudinal speed, m/s
        :param delta_rad: front road-wheel angle, rad (+ left)
        :return: (yaw_rate_radps, vy_mps)
        """
        vx = max(vx_mps, self.cfg.reference_v_min_mps)
        r = vx * delta_rad / (self.wheelbase_m + self.understeer_rad_per_mps2 * vx * vx)
        # rear axle balance: F_yr = m vx r l_f / L, alpha_r = -F_yr / C_r, vy = l_r r + vx alpha_r
        vy = r * (self._lr - self._m * vx * vx * self._lf
                  / (self.wheelbase_m * self.c_rear_n_per_rad))
        return r, vy

    def update(self, vx_mps: float, desired_speed_mps: float, delta_rad: float, mu: float
               ) -> tuple[tuple[float, float, float], tuple[float, float, float], bool]:
        """Advance one period.

        :param vx_mps: measured longitudinal speed, m/s
        :param desired_speed_mps: driver's desired speed, m/s
        :param delta_rad: driver's road-wheel angle, rad
        :param mu: friction coefficient the controller believes in (never the true one)
        :return: ((vx_ref, vy_ref, r_ref), (d vx_ref, d vy_ref, d r_ref), friction_limited)
        """
        cfg = self.cfg
        vx = max(vx_mps, cfg.reference_v_min_mps)
        r_t, vy_t = self.steady_state(vx, delta_rad)
        r_lim = cfg.reference_friction_margin * mu * self.g / vx
        limited = abs(r_t) > r_lim
        if limited:
            scale = r_lim / abs(r_t)
            r_t *= scale
            vy_t *= scale
        if self._r_ref is None:
            self._r_ref = r_t
            self._vy_ref = vy_t
        self._r_ref += self._a_yaw * (r_t - self._r_ref)
        self._vy_ref += self._a_lat * (vy_t - self._vy_ref)
        dr = (r_t - self._r_ref) / cfg.reference_yaw_lag_s
        dvy = (vy_t - self._vy_ref) / cfg.reference_lateral_lag_s
        if self._vd_prev is None:
            dvx = 0.0
        else:
            dvx = (desired_speed_mps - self._vd_prev) / self.dt_s
            lim = cfg.reference_accel_limit_mps2
            dvx = min(max(dvx, -lim), lim)
        self._vd_prev = desired_speed_mps
        return (desired_speed_mps, self._vy_ref, self._r_ref), (dvx, dvy, dr), limited
