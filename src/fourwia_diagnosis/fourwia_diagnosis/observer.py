"""Wheel-speed observer with adaptive term (paper eq. 13, 17), exactly discretised.

Per wheel, with b = k0 u - R (Fx_hat + Froll_hat) the known torque balance (N m)::

    I_w d(omega_hat)/dt = b + l (omega - omega_hat) + phi      # eq. 13
    d(phi)/dt           = gamma (omega - omega_hat)            # eq. 17

The pair (omega_hat, phi) is linear, so it is stepped with its exact zero-order-hold
discretisation over the sample period (stable for any dt).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

_CACHE_SIZE = 16   # distinct sample periods whose coefficients are kept


def _expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices)."""
    norm = float(np.abs(a).sum(axis=1).max())
    squarings = max(0, int(math.ceil(math.log2(norm))) + 2) if norm > 0.25 else 0
    scaled = a / (2.0 ** squarings)
    eye = np.eye(a.shape[0])
    result = eye.copy()
    term = eye.copy()
    for k in range(1, 20):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def discretise_observer(i_w_kgm2: float, l_nms_per_rad: float, gamma_nm_per_rad: float,
                        dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of the eq. 13 / eq. 17 observer.

    Continuous state x = [omega_hat, phi], inputs w = [b, omega] with b the known torque balance
    k0 u - R (Fx_hat + Froll_hat) (N m) and omega the measured wheel speed (rad/s)::

        d(omega_hat)/dt = (-l omega_hat + phi + b + l omega) / I_w     # eq. 13
        d(phi)/dt       = -gamma omega_hat + gamma omega                # eq. 17

    :param i_w_kgm2: wheel inertia I_w (kg m^2).
    :param l_nms_per_rad: gain l (N m s/rad).
    :param gamma_nm_per_rad: gain gamma (N m/rad).
    :param dt_s: sample period (s).
    :return: (Ad, Bd), each 2x2, with x+ = Ad x + Bd w.
    :raises ValueError: on a non-finite or non-positive argument.
    """
    for name, value in (('i_w_kgm2', i_w_kgm2), ('l_nms_per_rad', l_nms_per_rad),
                        ('gamma_nm_per_rad', gamma_nm_per_rad), ('dt_s', dt_s)):
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f'discretise_observer: {name} must be finite and > 0, got {value}')
    aug = np.zeros((4, 4))
    aug[0, 0] = -l_nms_per_rad / i_w_kgm2
    aug[0, 1] = 1.0 / i_w_kgm2
    aug[1, 0] = -gamma_nm_per_rad
    aug[0, 2] = 1.0 / i_w_kgm2
    aug[0, 3] = l_nms_per_rad / i_w_kgm2
    aug[1, 3] = gamma_nm_per_rad
    m = _expm(aug * dt_s)
    return m[:2, :2].copy(), m[:2, 2:].copy()


@dataclass(frozen=True)
class ObserverStep:
    """The discrete observer of one sample period: x+ = Ad x + Bd w as plain floats."""

    a11: float
    a12: float
    a21: float
    a22: float
    b11: float
    b12: float
    b21: float
    b22: float


class WheelSpeedObservers:
    """The four wheels' observers (eq. 13, 17): state omega_hat[4] (rad/s), phi[4] (N m).

    :param i_w_kgm2: nominal wheel inertia I_w (kg m^2).
    :param l_nms_per_rad: gain l (N m s/rad).
    :param gamma_nm_per_rad: gain gamma (N m/rad).
    :param dt_s: nominal sample period (s): its discretisation is computed once.
    """

    def __init__(self, i_w_kgm2: float, l_nms_per_rad: float, gamma_nm_per_rad: float,
                 dt_s: float) -> None:
        self._i_w = i_w_kgm2
        self._l = l_nms_per_rad
        self._gamma = gamma_nm_per_rad
        self._dt = dt_s
        self._cache: dict[float, ObserverStep] = {}
        self._nominal = self._discretisation(dt_s)
        self.omega_hat = [0.0] * 4
        self.phi = [0.0] * 4

    def reset(self, phi0: Sequence[float]) -> None:
        """Restart with phi = phi0 (N m); omega_hat is set by :meth:`start`."""
        self.omega_hat = [0.0] * 4
        self.phi = [float(x) for x in phi0]

    def start(self, omega: Sequence[float]) -> None:
        """First sample of a run: omega_hat = the measured wheel speeds (rad/s)."""
        self.omega_hat = list(omega)

    def discretisation(self, dt_s: float | None = None) -> ObserverStep:
        """The discrete step for a sample period (s); None or within 1 ns of nominal: nominal."""
        if dt_s is None or abs(dt_s - self._dt) < 1e-9:
            return self._nominal
        return self._discretisation(dt_s)

    def step(self, c: ObserverStep, b: Sequence[float], omega: Sequence[float],
             dt_s: float) -> list[float]:
        """Advance the four observers by one sample (exact ZOH of eq. 13 / 17).

        :param c: the discrete step for this period (:meth:`discretisation`).
        :param b: known torque balance k0 u - R (Fx_hat + Froll_hat) per wheel (N m).
        :param omega: measured wheel speeds (rad/s).
        :param dt_s: the period (s).
        :return: observer angular accelerations (omega_hat+ - omega_hat) / dt (rad/s^2).
        """
        a11, a12, a21, a22 = c.a11, c.a12, c.a21, c.a22
        b11, b12, b21, b22 = c.b11, c.b12, c.b21, c.b22
        w_hat, phi = self.omega_hat, self.phi
        w_dot = [0.0] * 4
        for i in range(4):
            w_old = w_hat[i]
            w_new = a11 * w_old + a12 * phi[i] + b11 * b[i] + b12 * omega[i]
            phi[i] = a21 * w_old + a22 * phi[i] + b21 * b[i] + b22 * omega[i]
            w_hat[i] = w_new
            w_dot[i] = (w_new - w_old) / dt_s
        return w_dot

    def _discretisation(self, dt: float) -> ObserverStep:
        key = round(dt, 9)
        cached = self._cache.get(key)
        if cached is None:
            ad, bd = discretise_observer(self._i_w, self._l, self._gamma, dt)
            cached = ObserverStep(*(float(x) for x in ad.ravel()),
                                  *(float(x) for x in bd.ravel()))
            if len(self._cache) < _CACHE_SIZE:
                self._cache[key] = cached
        return cached
