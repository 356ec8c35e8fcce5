"""Motor-gain estimate (paper eq. 33), its normalised error (eq. 34) and bounds (eq. 36, 39).

k_hat = (I_w omega_dot_hat + R (Fx_hat(mu_bar) + Froll_hat)) / u, updated only while the
command carries information (|k0 u| >= min_torque_nm; held below), the raw quotient clamped to
[K_RAW_MIN, K_RAW_MAX] k0, then low-passed. e_k = (k_hat - k0) / k0; threshold 2 R d0 / |T0|
and detectability bound 4 R d0 / |T0| with T0 = k0 u.
"""

from __future__ import annotations

import math
from typing import Sequence

K_RAW_MIN = -1.0
"""Lower clamp of the raw eq. 33 quotient, in units of k0: a motor cannot deliver less."""
K_RAW_MAX = 3.0
"""Upper clamp of the raw eq. 33 quotient, in units of k0 (well outside any real gain error)."""


def update_gains(k_hat: list[float], g_k: float, abs_t0_nm: Sequence[float], min_t0_nm: float,
                 i_w_kgm2: float, omega_dot_hat: Sequence[float], r_eff_m: float,
                 fx_bar_n: Sequence[float], f_roll_n: Sequence[float], u: Sequence[float],
                 k0: float) -> list[float]:
    """Eq. 33 per wheel: low-pass k_hat (in place, gain g_k) towards the clamped raw quotient.

    k_raw = (I_w omega_dot_hat + R (Fx_hat(mu_bar) + Froll_hat)) / u, clamped to
    [K_RAW_MIN, K_RAW_MAX] k0; only where |T0| >= min_t0_nm (below, the quotient is noise over
    a small number and k_hat is held).

    :param k_hat: gain estimates (N m per unit u), updated in place.
    :param g_k: low-pass gain of this period (-).
    :param abs_t0_nm: |k0 u| per wheel (N m).
    :param min_t0_nm: least |T0| that updates (N m), > 0.
    :param i_w_kgm2: nominal wheel inertia (kg m^2).
    :param omega_dot_hat: observer angular accelerations (rad/s^2).
    :param r_eff_m: rolling radius (m).
    :param fx_bar_n: nominal tire forces at mu_bar (N).
    :param f_roll_n: rolling resistance, eq. 12 (N).
    :param u: applied control signals (-).
    :param k0: nominal gain (N m per unit u).
    :return: the normalised gain errors e_k = (k_hat - k0) / k0 of eq. 34 (-).
    """
    lo, hi = K_RAW_MIN * k0, K_RAW_MAX * k0
    e_k = [0.0] * len(k_hat)
    for i in range(len(k_hat)):
        if abs_t0_nm[i] >= min_t0_nm:
            k_raw = (i_w_kgm2 * omega_dot_hat[i] + r_eff_m * (fx_bar_n[i] + f_roll_n[i])) / u[i]
            k_raw = lo if k_raw < lo else (hi if k_raw > hi else k_raw)
            k_hat[i] += g_k * (k_raw - k_hat[i])
        e_k[i] = (k_hat[i] - k0) / k0   # eq. 34
    return e_k


def bounds(abs_t0_nm: Sequence[float], two_r_d0_nm: float) -> tuple[list[float], list[float]]:
    """Threshold eq. 36, 2 R d0 / |T0|, and detectability bound eq. 39, 4 R d0 / |T0|, per wheel.

    :param abs_t0_nm: |T0| = |k0 u| per wheel (N m).
    :param two_r_d0_nm: 2 R d0 (N m).
    :return: (threshold, detectability) lists (-); inf where T0 = 0.
    """
    thr = [math.inf] * len(abs_t0_nm)
    det = [math.inf] * len(abs_t0_nm)
    for i, at0 in enumerate(abs_t0_nm):
        if at0 > 0.0:
            thr[i] = two_r_d0_nm / at0
            det[i] = 2.0 * two_r_d0_nm / at0
    return thr, det
