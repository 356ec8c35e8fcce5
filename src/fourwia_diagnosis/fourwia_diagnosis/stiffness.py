"""Common tire-stiffness factor kappa: the model-mismatch estimate beside mu (not in the paper).

Why: the paper's diagnoser assumes the tire model is right up to the friction mu. A real tire's
small-slip stiffness drifts from any fixed model with wear, pressure, temperature and load
(+-20 % is an ordinary spread), and mu cannot absorb it: at small slip the Magic Formula curves
for all mu merge (the slope B C D does not depend on mu), so a stiffer tire leaves every wheel's
observer residual phi at about -(kappa - 1) R Fx, mu_hat runs into its clamp, and the reference
wheel never converges. The diagnoser therefore models the true force as

    Fx = Fx_nominal(kappa s, kappa alpha, Fz, mu)        (the slope scaled by kappa, eq. 10)

with one kappa for the car. kappa is adapted where mu is not observable (small slip) and mu where
it is (near the peak), so the two do not fight:

    d(kappa)/dt = -rate * median_i( w_i * S_i phi_i / (S_i^2 + S_0^2) ),
    S_i = R Fx_i / kappa (the sensitivity R dFx/dkappa in the linear range),
    w_i = Smu0^2 / (Smu_i^2 + Smu0^2)  (Smu_i = R dFx/dmu: w -> 0 where mu is observable).

The median over the wheels is the consensus: one wheel with a motor fault (its phi carries
(k - k0) u) does not move it, nor does a wheel already flagged faulty or with a sensor fault
(both are left out). Two faulty wheels among four would: with two wheels excluded by their flags
the update uses the remaining two, and before both are flagged the consensus can lean towards
the faults for the debounce time (0.1 s at 0.5 /s moves kappa by at most a few per cent).

Limits: one factor for the car, so a mismatch between the axles (front B 0.8x, rear 1.2x) is
absorbed only on average; the factor needs slip to be seen, which a driven or braked wheel has;
a kappa error also biases mu_hat near the peak (mu absorbs what is left).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence


def _median(values: list[float]) -> float:
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


@dataclass(frozen=True)
class StiffnessLaw:
    """The kappa update (see the module doc).

    :param rate_per_s: adaptation rate (1/s); 0 disables (kappa stays where it is).
    :param floor_sq: squared sensitivity floor S_0^2 ((N m)^2).
    :param mu_floor_sq: squared mu-sensitivity scale Smu0^2 ((N m)^2): the weight w_i.
    :param kappa_min: lower bound of kappa (-).
    :param kappa_max: upper bound of kappa (-).
    """

    rate_per_s: float
    floor_sq: float
    mu_floor_sq: float
    kappa_min: float
    kappa_max: float

    def update(self, kappa: float, fx_hat_n: Sequence[float], phi_nm: Sequence[float],
               mu_sensitivity_nm: Sequence[float], use: Sequence[bool], r_eff_m: float,
               dt_s: float) -> float:
        """One step of the kappa law.

        :param kappa: current factor (-).
        :param fx_hat_n: nominal forces at kappa and mu_hat per wheel (N).
        :param phi_nm: observer adaptive terms (N m).
        :param mu_sensitivity_nm: R dFx/dmu per wheel (N m per unit mu).
        :param use: per wheel, False leaves it out of the consensus (flagged, sensor fault).
        :param r_eff_m: rolling radius (m).
        :param dt_s: sample period (s).
        :return: the new kappa (clamped); unchanged with fewer than 2 usable wheels.
        """
        if self.rate_per_s <= 0.0:
            return kappa
        steps = []
        for i in range(len(phi_nm)):
            if not use[i]:
                continue
            sens = r_eff_m * fx_hat_n[i] / kappa
            smu = mu_sensitivity_nm[i]
            weight = self.mu_floor_sq / (smu * smu + self.mu_floor_sq)
            steps.append(weight * sens * phi_nm[i] / (sens * sens + self.floor_sq))
        if len(steps) < 2:
            return kappa
        new = kappa - self.rate_per_s * _median(steps) * dt_s
        return self.kappa_min if new < self.kappa_min else (
            self.kappa_max if new > self.kappa_max else new)
