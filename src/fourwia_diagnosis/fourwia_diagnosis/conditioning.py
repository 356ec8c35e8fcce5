"""Input conditioning of the diagnosis: vehicle-speed fusion and the per-wheel low-pass.

The slip ratio divides by the wheel-centre speed, so speed noise of a few cm/s is tens of
newtons of apparent force at low speed: the measured vx is fused with the integrated
d(vx)/dt = ax + vy r (complementary filter), and the per-wheel quantities fed to the tire model
pass a first-order low-pass.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence


@dataclass
class SpeedFusion:
    """Complementary filter of the measured vx (m/s) with the integrated ax + vy r.

    :param tau_s: time constant (s); <= 0 passes the measurement through.
    """

    tau_s: float
    vx_hat: float | None = None   # fused speed (m/s), None before the first sample
    n: int = 0                    # samples since reset (start-up running mean)
    t_s: float | None = None      # time of the last sample (s)

    def reset(self) -> None:
        """Forget the state."""
        self.vx_hat = None
        self.n = 0
        self.t_s = None

    def update(self, t_s: float, vx_meas: float, dvx_dt: float) -> float:
        """Fuse one sample.

        :param t_s: sample time (s).
        :param vx_meas: measured vx (m/s).
        :param dvx_dt: d(vx)/dt = ax + vy r from the inertial sensors (m/s^2).
        :return: the fused vx (m/s).
        """
        tau = self.tau_s
        if self.vx_hat is None or self.t_s is None or tau <= 0.0:
            self.vx_hat = vx_meas
            self.n = 1
        else:
            dt = t_s - self.t_s
            pred = self.vx_hat + dt * dvx_dt
            # running mean (gain 1/n) until the steady gain is reached, so the start-up error
            # decays as 1/sqrt(n) instead of with tau
            self.n += 1
            gain = max(1.0 - math.exp(-dt / tau), 1.0 / self.n)
            self.vx_hat = pred + gain * (vx_meas - pred)
        self.t_s = t_s
        return self.vx_hat


@dataclass
class WheelInputs:
    """The per-wheel quantities the tire model sees (lists of 4, wheel order fl, fr, rl, rr).

    :param slip: slip ratio, eq. 9 (-).
    :param alpha_rad: slip angle, eq. 7 (rad).
    :param fz_n: normal load (N).
    :param v_long_mps: wheel-centre longitudinal speed (m/s).
    """

    slip: list[float]
    alpha_rad: list[float]
    fz_n: list[float]
    v_long_mps: list[float]


class InputFilter:
    """First-order low-pass of :class:`WheelInputs` (time constant tau_s; <= 0: no filter)."""

    def __init__(self, tau_s: float) -> None:
        self.tau_s = tau_s
        self.value: WheelInputs | None = None

    def reset(self) -> None:
        """Forget the state (the next sample is taken as it is)."""
        self.value = None

    def update(self, slip: Sequence[float], alpha: Sequence[float], fz: Sequence[float],
               v_long: Sequence[float], dt_s: float) -> WheelInputs:
        """Filter one sample taken dt_s (s) after the previous one; returns the filtered value."""
        f = self.value
        if f is None:
            f = WheelInputs(list(slip), list(alpha), list(fz), list(v_long))
            self.value = f
            return f
        tau = self.tau_s
        g = 1.0 - math.exp(-dt_s / tau) if tau > 0.0 else 1.0
        for row, new in ((f.slip, slip), (f.alpha_rad, alpha), (f.fz_n, fz),
                         (f.v_long_mps, v_long)):
            for i in range(4):
                row[i] += g * (new[i] - row[i])
        return f
