"""The fault decision of paper Sec. 3: excitation, common-slip rejection, debounce, isolation.

Per wheel and sample: the residual (k_hat - k0) u = e_k T0 (N m) is tested against 2 R d0 (the
eq. 36 threshold |e_k| > 2 R d0 / |T0|), only on *excited* samples (otherwise "cannot tell":
counters hold, nothing is raised or cleared). A residual above the bound on ``debounce_s`` of
consecutive excited samples raises the flag; with ``latch`` it stays until reset, otherwise
``clear_s`` of excited samples inside the bound clear it. Single-fault isolation: the first
wheel through the debounce (largest residual / bound on a tie) is the isolated wheel.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

FURTHER_DEBOUNCE = 3
"""A wheel flagged after another one (in an earlier sample) needs this many debounce times."""


@dataclass(frozen=True)
class DecisionRules:
    """The decision's rules, counted in samples.

    :param n_debounce: consecutive excited samples above the bound that raise a flag.
    :param n_clear: consecutive excited samples inside it that clear one (without latch).
    :param latch: True: a raised flag stays until reset.
    :param single_fault: True: only the isolated wheel is flagged, others are ``exceeding``.
    """

    n_debounce: int
    n_clear: int
    latch: bool
    single_fault: bool

    @staticmethod
    def for_period(debounce_s: float, clear_s: float, latch: bool, single_fault: bool,
                   dt_s: float) -> DecisionRules:
        """Rules for a sample period dt_s (s): the times rounded to >= 1 sample."""
        return DecisionRules(max(1, int(round(debounce_s / dt_s))),
                             max(1, int(round(clear_s / dt_s))), bool(latch),
                             bool(single_fault))


@dataclass
class WheelDecision:
    """Decision state of one wheel: consecutive excited samples above / inside the bound."""

    above: int = 0
    below: int = 0
    faulty: bool = False


@dataclass
class DecisionState:
    """Decision state of the four wheels and the isolation result."""

    wheels: list[WheelDecision] = field(
        default_factory=lambda: [WheelDecision() for _ in range(4)])
    isolated: int = -1            # isolated wheel, -1 if none
    since_first: int = 0          # decisions since the first flag was raised (0 before it)
    t_detect_s: float = math.nan  # when the isolated wheel's flag was raised, nan if none

    @property
    def faulty(self) -> list[bool]:
        """The four fault flags."""
        return [w.faulty for w in self.wheels]


def excited_wheels(warm: bool, reference_ok: bool, abs_t0_nm: Sequence[float],
                   u: Sequence[float], min_torque_nm: float) -> list[bool]:
    """Per wheel: can a decision be made (False = "cannot tell")?

    :param warm: the warm-up after reset is over.
    :param reference_ok: mu_bar has converged (known friction: always True).
    :param abs_t0_nm: |k0 u| per wheel (N m).
    :param u: applied control signals (-).
    :param min_torque_nm: least |T0| that excites (N m).
    """
    return [warm and reference_ok and abs_t0_nm[i] >= min_torque_nm and abs(u[i]) > 1e-9
            for i in range(len(u))]


def reject_common_slip(resid_nm: Sequence[float], k_slip_nm: Sequence[float],
                       use: Sequence[bool] | None = None) -> list[float]:
    """Remove from each residual the slip offset common to the other wheels.

    A vehicle-speed error shifts all four slips by the same ds and each residual by about
    R K_i ds (K_i = dFx/ds at small slip, ``k_slip_nm`` = R K_i). The median of the other
    wheels' residuals, expressed as slip offsets, estimates ds. Wheels already flagged faulty
    (``use`` False) are left out of the estimate: their residual carries their fault.

    :param resid_nm: residuals (k_hat - k0) u (N m).
    :param k_slip_nm: small-slip stiffness R dFx/ds per wheel (N m per unit slip), > 0.
    :param use: per wheel, True: may enter the others' estimate (None: all).
    :return: the residuals minus R K_i times the median offset of the others (N m); a wheel
        with no usable other keeps its residual.
    """
    n = len(resid_nm)
    offs = [resid_nm[i] / k_slip_nm[i] for i in range(n)]
    out = []
    for i in range(n):
        others = sorted(offs[j] for j in range(n) if j != i and (use is None or use[j]))
        m = len(others)
        if m == 0:
            out.append(resid_nm[i])
            continue
        med = others[m // 2] if m % 2 else 0.5 * (others[m // 2 - 1] + others[m // 2])
        out.append(resid_nm[i] - k_slip_nm[i] * med)
    return out


def loss_only(ratio: Sequence[float], resid_nm: Sequence[float],
              u: Sequence[float]) -> list[float]:
    """Keep the decision ratio only where the residual says the wheel lost torque.

    A motor/driver fault lowers the gain (k <= k0, paper Sec. 2), so (k_hat - k0) u has the
    sign of -u. A residual of the other sign (the wheel seems to give more than commanded) is a
    model or sensor error, not a motor fault; it also is what a healthy wheel shows when faults
    on other wheels pull the common-slip median (faults pull it towards loss, so the healthy
    wheel's remainder points the other way): those wheels get ratio 0 here.
    """
    return [ratio[i] if resid_nm[i] * u[i] < 0.0 else 0.0 for i in range(len(ratio))]


def decide(state: DecisionState, rules: DecisionRules, t_s: float, ratio: Sequence[float],
           excited: Sequence[bool], confirm: Sequence[bool] | None = None) -> list[bool]:
    """Debounce, latch / clear and isolate (updates ``state``).

    :param state: the decision state (modified).
    :param rules: the rules.
    :param t_s: sample time (s), recorded as the detection time.
    :param ratio: |residual| / (2 R d0) per wheel: > 1 exceeds eq. 36.
    :param excited: per wheel, False = "cannot tell" (the counters hold).
    :param confirm: without single_fault: per wheel, whether the loss holds for every plausible
        friction too; a wheel is flagged beside an already flagged one (or beside the first
        flag of the same sample) only when True. None: no such condition.
    :return: the debounced ``exceeding`` flags (flagged or not).
    """
    wheels = state.wheels
    n = len(wheels)
    if any(w.faulty for w in wheels):
        state.since_first += 1
    for i in range(n):
        if not excited[i]:
            continue                       # cannot tell: hold the counters
        w = wheels[i]
        if ratio[i] > 1.0:
            w.above += 1
            w.below = 0
        else:
            w.below += 1
            w.above = 0
    exceeding = [w.above >= rules.n_debounce for w in wheels]
    if not rules.latch:
        for i in range(n):
            w = wheels[i]
            if w.faulty and w.below >= rules.n_clear:
                w.faulty = False
                if state.isolated == i:
                    state.isolated = -1
                    state.t_detect_s = math.nan
    candidates = [i for i in range(n) if exceeding[i] and not wheels[i].faulty]
    if candidates:
        if rules.single_fault:
            if state.isolated < 0:
                best = max(candidates, key=lambda j: ratio[j] if excited[j] else 0.0)
                wheels[best].faulty = True
                state.isolated = best
                state.t_detect_s = t_s
        else:
            for i in sorted(candidates, key=lambda j: -(ratio[j] if excited[j] else 0.0)):
                if any(w.faulty for w in wheels):
                    # a further fault must hold for any plausible mu, and for FURTHER_DEBOUNCE
                    # times the debounce (one fault changes the torques of all the others)
                    # unless its evidence began before the first flag (faults together)
                    if confirm is not None and not confirm[i]:
                        continue
                    before_first = wheels[i].above > state.since_first
                    if wheels[i].above < FURTHER_DEBOUNCE * rules.n_debounce and \
                            not before_first:
                        continue
                wheels[i].faulty = True
                if state.isolated < 0:
                    state.isolated = i
                    state.t_detect_s = t_s
    return exceeding


def withdraw_flags(state: DecisionState, wheels: Sequence[bool]) -> None:
    """Clear the motor flags (and counters) of the given wheels, e.g. those with a sensor fault.

    :param state: the decision state (modified)
    :param wheels: per wheel, True: withdraw
    """
    for i, drop in enumerate(wheels):
        if not drop:
            continue
        w = state.wheels[i]
        w.faulty = False
        w.above = w.below = 0
        if state.isolated == i:
            state.isolated = -1
            state.t_detect_s = math.nan
            flagged = [j for j, other in enumerate(state.wheels) if other.faulty]
            if flagged:
                state.isolated = flagged[0]
