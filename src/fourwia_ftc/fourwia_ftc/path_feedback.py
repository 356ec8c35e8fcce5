"""Heading and lateral-offset feedback on the yaw-rate reference (beyond the paper's Sec. 4).

Why: the yaw surface of the SMC (eq. 41 with the integral term of smc.py) drives r - r_ref and
its integral to a boundary-layer equilibrium, not to zero. A persistent yaw disturbance d (a
motor that delivers less than the allocation believes, below the diagnosis' detectable bound)
leaves S_3 = d Phi_3 / K_3 and so a constant heading error E = d Phi_3 / (K_3 lambda) relative to
the reference, and a constant heading error is a lateral drift that grows with distance
(straight line, rr x0.8 never detected: 0.43 m after 8 s at 27 m/s). Nothing in the SMC sees the
path; this module does, from the GPS/INS pose of the sensor sample.

What: the controller keeps the *intended* pose of the car: a reference heading psi_r integrated
from the reference model's yaw rate r_ref (the driver's road-wheel angle through the healthy
bicycle model), and a reference position p_r integrated with the measured velocities (vx, vy)
along psi_r: the path the car would have driven with the intended heading at its own speed and
sideslip, so a speed deficit or a sideslip of the reference model is not counted as path error,
only the heading the car took. The measured pose is smoothed by a complementary filter (gyro and
velocities integrated, pulled to the GPS/INS x, y, psi with ``path.pose_filter_tau_s``; a
running mean of the pose at the start). For the first ``path.settle_s`` after a reset the
intended pose follows the filtered pose (no correction): anchoring it to one noisy sample would
fix a heading error of the size of the GPS/INS heading noise (0.002 rad: 1.2 m over the 10 s
straight line at 27 m/s). Errors,
in the frame of psi_r:

    e_psi = psi - psi_r,   e_y = (p - p_r) . (-sin psi_r, cos psi_r)     (+ = left, ISO 8855)

and the yaw-rate reference the SMC tracks becomes r_ref + r_c with

    r_c = -(k_psi e_psi + (omega_n^2 / v) e_y),  |r_c| <= path.correction_limit_radps

With the inner yaw loop fast, e_psi' = r_c and e_y' = v e_psi give s^2 + k_psi s + omega_n^2 = 0
whatever the speed v (hence the 1/v): the defaults k_psi 1.2 1/s, omega_n^2 0.36 1/s^2 (omega_n
0.6 rad/s, damping 1.0) sit below the inner loop's 1 1/s integral and 20 1/s layer. The SMC's
own yaw integral then absorbs the disturbance (r -> r_ref + r_c), so heading and lateral
offset both return to zero instead of staying at the boundary-layer equilibrium.

Bounded: the errors are clipped by moving the reference (|e_psi| <= path.heading_error_limit_rad,
|e_y| <= path.lateral_error_limit_m): a car that cannot follow (friction limit, both motors of a
side lost) never winds the loop up, and the reference forgets what lies beyond these bounds. The
correction is only a yaw-rate offset: the driver still steers, and the friction limit of the
reference model is applied to r_ref + r_c as well.

Limits: the pose must be a pose (GPS/INS): a position jump of a GPS fix moves p and so e_y
(clipped, rate-limited by the filter); heading and position are relative to where the
controller started (reset), not to a map.
"""

from __future__ import annotations

import math

from .config import ControllerConfig

_TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    return math.remainder(a, _TWO_PI)


class PathFeedback:
    """Heading / lateral-offset correction r_c of the yaw-rate reference (see the module doc).

    :param config: ControllerConfig (the path_* fields)
    :param dt_s: control period, s
    """

    def __init__(self, config: ControllerConfig, dt_s: float) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s must be > 0, got {dt_s!r}')
        self.dt_s = float(dt_s)
        self.k_psi = float(config.path_heading_gain_1ps)
        self.w2 = float(config.path_lateral_gain_1ps2)
        self.r_lim = float(config.path_correction_limit_radps)
        self.e_psi_lim = float(config.path_heading_error_limit_rad)
        self.e_y_lim = float(config.path_lateral_error_limit_m)
        self.v_min = float(config.path_v_min_mps)
        self._a = 1.0 - math.exp(-self.dt_s / float(config.path_pose_filter_tau_s))
        self.settle_s = float(config.path_settle_s)
        self.reset()

    def reset(self) -> None:
        """Forget the pose: the next update starts the reference where the car is."""
        self._pose = None          # filtered (x, y, psi)
        self._ref = None           # reference (x, y, psi)
        self._prev = None          # (vx, vy, r, r_ref) of the previous update
        self._n = 0                # updates since reset
        self.e_psi_rad = 0.0
        self.e_y_m = 0.0
        self.correction_radps = 0.0

    def update(self, x_m: float, y_m: float, psi_rad: float, vx_mps: float, vy_mps: float,
               yaw_rate_radps: float, r_ref_radps: float) -> float:
        """Advance one period and return the yaw-rate correction r_c, rad/s.

        :param x_m: measured position x, m
        :param y_m: measured position y, m
        :param psi_rad: measured heading, rad
        :param vx_mps: measured longitudinal speed, m/s
        :param vy_mps: measured lateral speed, m/s
        :param yaw_rate_radps: measured yaw rate, rad/s
        :param r_ref_radps: the reference model's yaw rate (without any correction), rad/s
        """
        vals = (x_m, y_m, psi_rad, vx_mps, vy_mps, yaw_rate_radps, r_ref_radps)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError('path feedback input is not finite')
        dt = self.dt_s
        if self._pose is None:
            self._pose = [x_m, y_m, psi_rad]
            self._ref = [x_m, y_m, psi_rad]
        else:
            vx0, vy0, r0, rr0 = self._prev
            pose = self._pose
            # complementary filter: predict with the previous rates, pull to the measured pose
            c, s = math.cos(pose[2]), math.sin(pose[2])
            pose[0] += dt * (vx0 * c - vy0 * s)
            pose[1] += dt * (vx0 * s + vy0 * c)
            pose[2] += dt * r0
            self._n += 1
            a = max(self._a, 1.0 / (self._n + 1))   # running mean until the filter has settled
            pose[0] += a * (x_m - pose[0])
            pose[1] += a * (y_m - pose[1])
            pose[2] += a * _wrap(psi_rad - pose[2])
            # intended pose: reference heading, the car's own velocity along it
            ref = self._ref
            c, s = math.cos(ref[2]), math.sin(ref[2])
            ref[0] += dt * (vx0 * c - vy0 * s)
            ref[1] += dt * (vx0 * s + vy0 * c)
            ref[2] += dt * rr0
        self._prev = (vx_mps, vy_mps, yaw_rate_radps, r_ref_radps)
        pose, ref = self._pose, self._ref
        if self._n * dt < self.settle_s:
            # the first samples anchor the intended pose: follow the filtered pose until it has
            # averaged the measurement noise (a single noisy psi would fix a wrong heading)
            ref[:] = pose
        e_psi = _wrap(pose[2] - ref[2])
        if abs(e_psi) > self.e_psi_lim:           # forget beyond the bound (no wind-up)
            ref[2] = _wrap(pose[2] - math.copysign(self.e_psi_lim, e_psi))
            e_psi = math.copysign(self.e_psi_lim, e_psi)
        nx, ny = -math.sin(ref[2]), math.cos(ref[2])
        e_y = (pose[0] - ref[0]) * nx + (pose[1] - ref[1]) * ny
        if abs(e_y) > self.e_y_lim:
            shift = e_y - math.copysign(self.e_y_lim, e_y)
            ref[0] += shift * nx
            ref[1] += shift * ny
            e_y = math.copysign(self.e_y_lim, e_y)
        v = max(abs(vx_mps), self.v_min)
        r_c = -(self.k_psi * e_psi + self.w2 / v * e_y)
        r_c = min(max(r_c, -self.r_lim), self.r_lim)
        self.e_psi_rad = e_psi
        self.e_y_m = e_y
        self.correction_radps = r_c
        return r_c
