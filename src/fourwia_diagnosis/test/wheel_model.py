"""A synthetic four-wheel test bench for the diagnoser's core (no vehicle model needed).

Each wheel spins on its own 'treadmill' moving at a prescribed ground speed: the wheel-spin
dynamics of eq. 11 with a Magic-Formula tire whose curves merge at small slip (the similarity
scaling F(s, mu) = mu Fz f(s / mu)). Wheel speed noise is optional. Used to test the observer,
the friction law and the decision logic in isolation.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math

import numpy as np

from fourwia_model.params import VehicleParams


class SimilarityTire:
    """Longitudinal Magic Formula, eq. 10, scaled by mu with constant slip stiffness."""

    def __init__(self, b: float = 10.0, c: float = 1.9, d: float = 1.0, e: float = 0.97) -> None:
        self.b, self.c, self.d, self.e = b, c, d, e
        # slope dFx/ds at s = 0 per unit load (N per unit slip per N), by forward difference
        self.slip_stiffness_per_fz = float(self.fx_pure(1e-5, 1.0, 1.0)) / 1e-5
        # the slip of the force peak at mu = 1, by a scan (the peak scales with mu)
        grid = np.linspace(1e-4, 1.0, 20001)
        self._s_peak = float(grid[np.argmax(self.fx_pure(grid, 1.0, 1.0))])

    def normalised_slip_scalar(self, slip: float, slip_angle_rad: float, mu: float) -> float:
        return abs(slip) / (self._s_peak * max(mu, 0.05))

    def fx_pure(self, slip, fz_n, mu):
        x = self.b * np.asarray(slip, dtype=float) / np.asarray(mu, dtype=float)
        return mu * fz_n * self.d * np.sin(self.c * np.arctan(x - self.e * (x - np.arctan(x))))

    def forces(self, slip, slip_angle_rad, fz_n, mu):
        fx = self.fx_pure(slip, fz_n, mu)
        return fx, np.zeros_like(fx)

    def forces_scalar(self, slip: float, slip_angle_rad: float, fz_n: float,
                      mu: float) -> tuple[float, float]:
        return float(self.fx_pure(slip, fz_n, mu)), 0.0


def nominal_params(**changes) -> VehicleParams:
    values = dict(i_w_kgm2=3.0, r_eff_m=0.33, k0=30.0, roll_a=0.012, roll_b=1e-6)
    values.update(changes)
    return dataclasses.replace(VehicleParams(), **values)


@dataclass
class BenchLog:
    t: np.ndarray
    outputs: list


def run_bench(diagnoser, *, mu: float = 0.4, v_mps: float = 4.2, u: float = 3.0,
              gains=(30.0, 30.0, 30.0, 30.0), fault_wheel=2, fault_factor=1.0,
              fault_t_s: float = 3.0, fault_end_s: float = math.inf, duration_s: float = 5.0,
              fz_n=1913.0, start_t_s: float = 0.0,
              noise_radps: float = 0.0, force_disturbance_n: float = 0.0, seed: int = 1,
              slip_offset: float = 0.0, slip_offset_t_s: float = 0.0,
              params: VehicleParams | None = None, tire: SimilarityTire | None = None,
              dt_s: float = 0.005, substeps: int = 5) -> BenchLog:
    """Simulate four wheels on treadmills and feed the diagnoser every dt_s.

    :param fault_wheel: wheel index, or a tuple of indices (with a tuple of factors).
    :param fault_end_s: the fault disappears at this time.
    :param start_t_s: time of the first step (to continue feeding a diagnoser).
    :param force_disturbance_n: amplitude of a bounded sinusoidal disturbance on the true force.
    :param slip_offset: offset added to all four measured slips from slip_offset_t_s on (the
        signature of a vehicle-speed measurement error).
    """
    wheels = fault_wheel if isinstance(fault_wheel, tuple) else (fault_wheel,)
    factors = fault_factor if isinstance(fault_factor, tuple) else (fault_factor,) * len(wheels)
    p = params or nominal_params()
    tire = tire or SimilarityTire()
    rng = np.random.default_rng(seed)
    r = p.r_eff_m
    v = np.full(4, v_mps)
    fz = np.broadcast_to(np.asarray(fz_n, dtype=float), (4,)).copy()
    # start at the free-rolling speed
    omega = v / r
    h = dt_s / substeps
    n = int(round(duration_s / dt_s))
    outputs = []
    ts = np.empty(n)
    u_vec = np.full(4, u)
    phase = np.array([0.0, 1.3, 2.1, 4.0])
    for k in range(n):
        t0 = start_t_s + k * dt_s
        k_true = np.array(gains, dtype=float)
        if fault_t_s <= t0 < fault_end_s:
            for w, f in zip(wheels, factors):
                k_true[w] *= f
        for j in range(substeps):
            tj = t0 + j * h
            s = (omega * r - v) / np.maximum(np.maximum(np.abs(v), np.abs(omega * r)), 0.5)
            both = tire.forces(np.concatenate((s, s + 1e-6)), 0.0, np.concatenate((fz, fz)),
                               mu)[0]
            fx = both[:4] + force_disturbance_n * np.sin(2.0 * math.pi * 0.7 * tj + phase)
            froll = fz * (p.roll_a + p.roll_b * v * v)
            # semi-implicit in the slip stiffness: linearise fx about omega
            ds_domega = r / np.maximum(np.maximum(np.abs(v), np.abs(omega * r)), 0.5)
            dfx = (both[4:] - both[:4]) / 1e-6 * ds_domega
            torque = k_true * u_vec - r * (fx + froll)
            omega = omega + h * torque / (p.i_w_kgm2 + h * r * np.maximum(dfx, 0.0))
        t = start_t_s + (k + 1) * dt_s
        meas = omega + noise_radps * rng.standard_normal(4)
        s_meas = (meas * r - v) / np.maximum(np.maximum(np.abs(v), np.abs(meas * r)), 0.5)
        if t >= slip_offset_t_s:
            s_meas = s_meas + slip_offset
        out = diagnoser.update_wheels(t, meas, s_meas, np.zeros(4), fz, v, u_vec)
        ts[k] = t
        outputs.append(out)
    return BenchLog(ts, outputs)


def stack(log: BenchLog, field: str) -> np.ndarray:
    return np.array([getattr(o, field) for o in log.outputs])
