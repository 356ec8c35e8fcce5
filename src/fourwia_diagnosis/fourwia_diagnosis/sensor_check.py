"""Wheel-speed sensor checks: a sensor fault is not a motor fault (not in the paper).

The per-wheel estimators of Sec. 3 trust the wheel-speed reading: a reading that is offset, scaled,
frozen or lost turns into a tire-force error, and the gain estimate of eq. 33 calls it a motor
fault. Three checks, per wheel and sample, tell the sensor apart from the motor before the motor
decision's debounce (0.1 s) can fire. Each uses a bound that a torque loss, however large, cannot
reach, so a real motor fault is never called a sensor fault:

* **step** (bias, scale, dropout): the one-sample change of the reading, minus what the observer's
  acceleration and the change of the commanded torque predict, is larger than the whole torque
  range could cause in one period (``step_bound``: 1.5 k0 u_max dt / I_w + 6 noise sigma; 0.9
  rad/s for the nominal car at 200 Hz). A wheel's speed is continuous (inertia); a sensor can
  jump. A lost sample reading 0 at speed is a jump of the whole reading.
* **frozen** (stuck): the reading has not changed at all for ``frozen_s`` while the other
  wheels' readings changed on nearly every sample (a noisy sensor never repeats itself: a
  repeated value among changing ones is a frozen signal), or, for quantised readings that may
  repeat, while the wheel-centre speed moved by more than ``frozen_delta_radps`` (as angular
  speed) since it froze. A frozen reading of a coarse sensor at steady speed equals the truth
  and is harmless; it is found once the car's speed changes.
* **implausible**: the reading implies a slip ratio below -``slip_max`` at more than 3 m/s while
  the motor drives or is idle (u >= 0): only braking torque can slow a wheel that far below the
  road speed, and these motors do not brake (u_min = 0). A wheel spinning up (slip > 0) on a
  slippery road is physical and not checked.

A sensor fault is latched for the wheel until reset (the kind of the first check that fired is
kept). The diagnoser then says "cannot tell" for that wheel's motor (no motor flag, a flag it
had is withdrawn: the sensor explains it) and leaves it out of everything the wheels share (the
common-slip median, the stiffness consensus). What is not found: a bias or scale error that
builds up slower than the step bound per sample (a drifting sensor) looks like a tire-model
error of that wheel; with ``loss_only`` it can raise a motor flag only when it reads slower than
the wheel turns while driving.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

KINDS = ('step', 'frozen', 'implausible')


@dataclass(frozen=True)
class SensorCheckRules:
    """Bounds of the checks (see the module doc).

    :param step_bound_radps: one-sample unexplained change that only a sensor can make (rad/s).
    :param frozen_s: time a reading must stay exactly constant (s).
    :param frozen_delta_radps: wheel-centre speed change (as R omega) since the freeze (rad/s).
    :param slip_max: |slip| beyond which a reading is implausible while driving (-).
    :param v_min_mps: below this wheel-centre speed the slip check is off (m/s).
    """

    step_bound_radps: float
    frozen_s: float = 0.05
    frozen_delta_radps: float = 0.5
    slip_max: float = 0.5
    v_min_mps: float = 3.0

    @staticmethod
    def for_vehicle(k0: float, u_max: float, i_w_kgm2: float, dt_s: float,
                    noise_radps: float = 0.02) -> SensorCheckRules:
        """Rules for a car: step bound 1.5 k0 u_max dt / I_w + 6 sqrt(2) noise."""
        bound = 1.5 * abs(k0 * u_max) * dt_s / i_w_kgm2 + 6.0 * math.sqrt(2.0) * noise_radps
        return SensorCheckRules(step_bound_radps=bound)


@dataclass
class _Wheel:
    prev: float | None = None
    frozen_since: float | None = None
    v_at_freeze: float = 0.0
    others_moved: list[bool] = field(default_factory=lambda: [False] * 4)
    frozen_n: int = 0          # samples since the freeze
    noisy_n: int = 0           # of those, samples where every other wheel changed
    kind: str = ''


class SensorChecks:
    """The checks of the four wheels (state between samples).

    :param rules: the bounds
    :param r_eff_m: rolling radius (m)
    :param i_w_kgm2: wheel inertia (kg m^2)
    :param k0: nominal motor gain (N m per unit u)
    """

    def __init__(self, rules: SensorCheckRules, r_eff_m: float, i_w_kgm2: float,
                 k0: float) -> None:
        self.rules = rules
        self._r = r_eff_m
        self._i_w = i_w_kgm2
        self._k0 = k0
        self.reset()

    def reset(self) -> None:
        """Forget everything (no sensor fault)."""
        self._w = [_Wheel() for _ in range(4)]
        self._u_prev: list[float] | None = None
        self._t_prev: float | None = None
        self.detected_at = [math.nan] * 4

    @property
    def faulty(self) -> list[bool]:
        """Per wheel: a sensor fault was found (latched)."""
        return [bool(w.kind) for w in self._w]

    @property
    def kinds(self) -> list[str]:
        """Per wheel: '' or the check that found the fault (one of KINDS)."""
        return [w.kind for w in self._w]

    def update(self, t_s: float, omega: Sequence[float], v_long: Sequence[float],
               u: Sequence[float], omega_dot_hat: Sequence[float]) -> list[bool]:
        """Check one sample.

        :param t_s: sample time (s)
        :param omega: wheel-speed readings (rad/s)
        :param v_long: wheel-centre speeds along each wheel (m/s), from the vehicle speed
        :param u: commands applied over the period ending at t_s (-)
        :param omega_dot_hat: the observer's accelerations of the previous step (rad/s^2)
        :return: the latched sensor-fault flags
        """
        rules = self.rules
        dt = None if self._t_prev is None else t_s - self._t_prev
        changed = [False] * 4
        for i in range(4):
            w = self._w[i]
            if w.prev is not None:
                changed[i] = omega[i] != w.prev
        for i in range(4):
            w = self._w[i]
            if w.kind:
                w.prev = omega[i]
                continue
            if w.prev is not None and dt is not None and dt > 0.0:
                du = 0.0 if self._u_prev is None else u[i] - self._u_prev[i]
                predicted = dt * (omega_dot_hat[i] + self._k0 * du / self._i_w)
                if abs(omega[i] - w.prev - predicted) > rules.step_bound_radps:
                    self._flag(i, 'step', t_s)
            if not w.kind:
                self._frozen(i, t_s, changed, v_long[i])
            if not w.kind and v_long[i] > rules.v_min_mps and u[i] >= 0.0 and \
                    (omega[i] * self._r - v_long[i]) / v_long[i] < -rules.slip_max:
                self._flag(i, 'implausible', t_s)
            w.prev = omega[i]
        self._u_prev = list(u)
        self._t_prev = t_s
        return self.faulty

    def _frozen(self, i: int, t_s: float, changed: list[bool], v_long: float) -> None:
        w = self._w[i]
        if changed[i] or w.prev is None:
            w.frozen_since = None
            return
        if w.frozen_since is None:
            w.frozen_since = t_s
            w.v_at_freeze = v_long
            w.others_moved = [False] * 4
            w.frozen_n = w.noisy_n = 0
        w.frozen_n += 1
        if all(changed[j] for j in range(4) if j != i):
            w.noisy_n += 1
        for j in range(4):
            w.others_moved[j] = w.others_moved[j] or changed[j]
        if t_s - w.frozen_since + 1e-9 < self.rules.frozen_s:
            return
        noisy = w.noisy_n >= 0.8 * w.frozen_n
        others = all(w.others_moved[j] for j in range(4) if j != i)
        moved = abs(v_long - w.v_at_freeze) / self._r > self.rules.frozen_delta_radps
        if noisy or (others and moved):
            self._flag(i, 'frozen', t_s)

    def _flag(self, i: int, kind: str, t_s: float) -> None:
        self._w[i].kind = kind
        self.detected_at[i] = t_s
