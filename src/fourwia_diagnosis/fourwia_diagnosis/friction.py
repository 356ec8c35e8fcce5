"""Friction estimate per wheel (paper eq. 24 with a scheduled gain) and mu_bar (eq. 33).

Eq. 24 is d(mu_hat)/dt = -L phi. The gain is scheduled on the sensitivity S = R dFx_hat/dmu
(N m per unit mu) as L = rate S / (S^2 + S0^2), so phi decays at ``rate`` where |S| >> S0, the
update fades as (S / S0)^2 where the force says little about mu, and the sign follows dFx/dmu
(right when braking too). mu_hat is clamped to [mu_min, mu_max]; mu_hat is the integrator
state itself, so the clamp is the anti-windup.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Sequence

DMU = 1e-3
"""Forward-difference step of dFx/dmu (-)."""

FxFunction = Callable[[float, float, float, float], float]
"""Nominal longitudinal tire force Fx(slip, slip_angle_rad, fz_n, mu) in N."""


@dataclass(frozen=True)
class FrictionLaw:
    """The eq. 24 update with the scheduled gain.

    :param rate_per_s: convergence rate of phi where |S| >> S0 (1/s).
    :param s0_sq: squared sensitivity floor S0^2 ((N m)^2).
    :param mu_min: lower bound of mu_hat (-).
    :param mu_max: upper bound of mu_hat (-).
    """

    rate_per_s: float
    s0_sq: float
    mu_min: float
    mu_max: float

    def update(self, fx: FxFunction, slip: Sequence[float], alpha_rad: Sequence[float],
               fz_n: Sequence[float], mu: Sequence[float], fx_at_mu: Sequence[float],
               phi: Sequence[float], r_eff_m: float, dt_s: float,
               sens_out: list[float] | None = None) -> list[float]:
        """One step of eq. 24 for every wheel: mu - L phi dt, L = rate S / (S^2 + S0^2), clamped.

        S = R dFx_hat/dmu is taken by forward difference (step :data:`DMU`) of the nominal tire.

        :param fx: nominal tire force function.
        :param slip: slip ratio per wheel (-).
        :param alpha_rad: slip angle per wheel (rad).
        :param fz_n: normal load per wheel (N).
        :param mu: current mu_hat per wheel (-).
        :param fx_at_mu: fx(slip, alpha, fz, mu) per wheel, already computed (N).
        :param phi: adaptive term of each wheel's observer (N m).
        :param r_eff_m: rolling radius R (m).
        :param dt_s: sample period (s).
        :param sens_out: when given, receives S per wheel (N m per unit mu) in place.
        :return: the new mu_hat per wheel (-).
        """
        rate, s0_sq, lo, hi = self.rate_per_s, self.s0_sq, self.mu_min, self.mu_max
        out = []
        for i in range(len(mu)):
            sens = r_eff_m * (fx(slip[i], alpha_rad[i], fz_n[i], mu[i] + DMU) - fx_at_mu[i]) / DMU
            if sens_out is not None:
                sens_out[i] = sens
            m = mu[i] - rate * sens / (sens * sens + s0_sq) * phi[i] * dt_s   # eq. 24
            out.append(lo if m < lo else (hi if m > hi else m))
        return out


def select_mu_bar(mu_hat: Sequence[float], slip: Sequence[float]) -> tuple[float, int]:
    """mu_bar of eq. 33: the three estimates that agree best, then the largest-slip wheel's.

    :param mu_hat: four friction estimates.
    :param slip: four slip ratios (their magnitude ranks the wheels).
    :return: (mu_bar, index of the wheel it came from).
    """
    n = len(mu_hat)
    best_spread = math.inf
    best_excluded = 0
    for excluded in range(n):
        trio = [mu_hat[j] for j in range(n) if j != excluded]
        spread = max(trio) - min(trio)
        if spread < best_spread:
            best_spread = spread
            best_excluded = excluded
    ref = -1
    ref_slip = -1.0
    for j in range(n):
        if j != best_excluded and abs(slip[j]) > ref_slip:
            ref_slip = abs(slip[j])
            ref = j
    return float(mu_hat[ref]), ref


def largest_slip_wheel(slip: Sequence[float]) -> int:
    """Index of the wheel with the largest |slip| (the reference wheel when mu is known)."""
    return max(range(len(slip)), key=lambda j: abs(slip[j]))
