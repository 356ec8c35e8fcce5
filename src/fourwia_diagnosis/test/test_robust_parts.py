"""The diagnosis parts beyond the paper: stiffness factor, sensor checks, multi-fault decision."""

import math

import pytest

from fourwia_diagnosis.decision import (
    FURTHER_DEBOUNCE,
    DecisionRules,
    DecisionState,
    decide,
    loss_only,
    reject_common_slip,
    withdraw_flags,
)
from fourwia_diagnosis.sensor_check import SensorCheckRules, SensorChecks
from fourwia_diagnosis.stiffness import StiffnessLaw

LAW = StiffnessLaw(rate_per_s=2.0, floor_sq=20.0 ** 2, mu_floor_sq=5.0 ** 2, kappa_min=0.5,
                   kappa_max=2.0)


def _converge(kappa_true, phi_fault=None, steps=2000, dt=0.005):
    """kappa under a plant kappa_true: phi = -(kappa_true/kappa - 1) R Fx (linear range)."""
    kappa = 1.0
    fx_unit = [400.0, 420.0, 380.0, 410.0]     # N at kappa = 1 (same slip)
    for _ in range(steps):
        fx = [f * kappa for f in fx_unit]
        phi = [-0.33 * (f * kappa_true / kappa - f) for f in fx]
        if phi_fault is not None:
            phi[3] += phi_fault
        kappa = LAW.update(kappa, fx, phi, [0.0] * 4, [True] * 4, 0.33, dt)
    return kappa


@pytest.mark.parametrize('kappa_true', [0.6, 0.8, 1.0, 1.2, 1.7])
def test_kappa_converges_to_the_plant_stiffness(kappa_true):
    assert _converge(kappa_true) == pytest.approx(kappa_true, rel=0.01)


@pytest.mark.parametrize('kappa_true', [0.8, 1.2])
def test_one_faulty_wheel_does_not_move_kappa(kappa_true):
    # a dead motor's phi (-90 N m) on one wheel: the median ignores it
    assert _converge(kappa_true, phi_fault=-90.0) == pytest.approx(kappa_true, rel=0.03)


def test_kappa_holds_where_mu_is_observable_and_with_few_wheels():
    fx, phi = [400.0] * 4, [-20.0] * 4
    k = LAW.update(1.0, fx, phi, [500.0] * 4, [True] * 4, 0.33, 0.005)
    assert abs(k - 1.0) < 1e-4                       # w = S0^2 / (S_mu^2 + S0^2) ~ 1e-4
    assert LAW.update(1.0, fx, phi, [0.0] * 4, [True, False, False, False], 0.33, 0.005) == 1.0
    off = StiffnessLaw(0.0, 1.0, 1.0, 0.5, 2.0)
    assert off.update(1.3, fx, phi, [0.0] * 4, [True] * 4, 0.33, 0.005) == 1.3


def _checks():
    return SensorChecks(SensorCheckRules.for_vehicle(30.0, 10.0, 3.0, 0.005), 0.33, 3.0, 30.0)


def _feed(checks, readings, u=(2.0,) * 4, v=20.0, t0=0.0, dt=0.005, w_dot=(0.0,) * 4):
    t = t0
    for r in readings:
        checks.update(t, r, [v] * 4, list(u), list(w_dot))
        t += dt
    return t


def test_step_bound_is_above_any_torque_loss():
    rules = SensorCheckRules.for_vehicle(30.0, 10.0, 3.0, 0.005)
    full_loss = 30.0 * 10.0 * 0.005 / 3.0          # all 300 N m gone in one period: 0.5 rad/s
    assert rules.step_bound_radps > 1.5 * full_loss


def test_a_torque_loss_is_not_a_sensor_fault():
    checks = _checks()
    om = 20.0 / 0.33
    # the wheel decelerates at the full 300 N m / 3 kg m^2 = 100 rad/s^2 the observer does not
    # know of: 0.5 rad/s per sample, for 0.2 s
    readings = [[om, om, om, om - 0.5 * k] for k in range(40)]
    _feed(checks, readings)
    assert checks.faulty == [False] * 4


@pytest.mark.parametrize('change,kind', [(1.5, 'step'), (-1.5, 'step'), (-60.0, 'step'),
                                         ('freeze', 'frozen')])
def test_sensor_faults_are_found_on_the_right_wheel(change, kind):
    import random
    rnd = random.Random(1)
    checks = _checks()
    om = 20.0 / 0.33
    readings = []
    held = None
    for k in range(80):
        row = [om + rnd.gauss(0.0, 0.02) for _ in range(4)]
        if k >= 40:
            if change == 'freeze':
                held = row[1] if held is None else held
                row[1] = held
            else:
                row[1] += change
        readings.append(row)
    _feed(checks, readings)
    assert checks.faulty == [False, True, False, False]
    assert checks.kinds[1] == kind
    assert 0.2 - 1e-9 <= checks.detected_at[1] <= 0.2 + 0.06


def test_implausible_slip_while_driving():
    checks = _checks()
    om = 20.0 / 0.33
    # the reading sinks slowly (below the step bound) to 40 % of the road speed
    readings = [[om, om, om - 0.3 * k, om] for k in range(140)]
    _feed(checks, readings, u=(2.0, 2.0, 0.0, 2.0))
    assert checks.faulty == [False, False, True, False] and checks.kinds[2] == 'implausible'


def test_quantised_steady_readings_are_not_frozen():
    checks = _checks()
    # all four readings repeat exactly (a coarse sensor at steady speed): nothing to say
    _feed(checks, [[60.0, 60.0, 60.0, 60.0]] * 100)
    assert checks.faulty == [False] * 4


def test_loss_only_and_rejection_without_flagged_wheels():
    assert loss_only([2.0, 2.0], [-10.0, 10.0], [1.0, 1.0]) == [2.0, 0.0]
    assert loss_only([2.0], [10.0], [-1.0]) == [2.0]           # braking: a loss is positive
    k = [100.0] * 4
    # two faults (wheels 2, 3) pull the median of the others of wheel 0 towards loss: the
    # healthy wheel's remainder is a gain, never a loss
    out = reject_common_slip([0.0, 0.0, -80.0, -80.0], k)
    assert out[0] > 0.0 and out[1] > 0.0 and out[2] < -40.0 and out[3] < -40.0
    out = reject_common_slip([0.0, 0.0, -80.0, -80.0], k, [True, True, False, True])
    assert out[0] > 0.0 and out[3] < -70.0
    assert reject_common_slip([5.0, 1.0, 1.0, 1.0], k, [False] * 4) == [5.0, 1.0, 1.0, 1.0]


def test_decide_flags_several_and_confirms_further_ones():
    rules = DecisionRules(n_debounce=2, n_clear=5, latch=True, single_fault=False)
    excited = [True] * 4
    # two wheels through the debounce together: the larger first, the other only if confirmed
    state = DecisionState()
    for t in (0.0, 0.005):
        decide(state, rules, t, [0.0, 2.0, 3.0, 0.0], excited,
               confirm=[False, False, True, False])
    assert state.faulty == [False, False, True, False] and state.isolated == 2
    decide(state, rules, 0.01, [0.0, 2.0, 3.0, 0.0], excited, confirm=[False, True, True, False])
    assert state.faulty == [False, True, True, False]      # its evidence predates the flag
    # evidence that starts after a flag needs FURTHER_DEBOUNCE debounce times
    state = DecisionState()
    for t in (0.0, 0.005):
        decide(state, rules, t, [0.0, 0.0, 3.0, 0.0], excited)
    assert state.faulty == [False, False, True, False]
    for k in range(2 * FURTHER_DEBOUNCE - 1):
        decide(state, rules, 0.01 + 0.005 * k, [0.0, 2.0, 3.0, 0.0], excited,
               confirm=[False, True, True, False])
    assert state.faulty == [False, False, True, False]
    decide(state, rules, 0.1, [0.0, 2.0, 3.0, 0.0], excited, confirm=[False, True, True, False])
    assert state.faulty == [False, True, True, False]
    withdraw_flags(state, [False, False, True, False])
    assert state.faulty == [False, True, False, False] and state.isolated == 1
    assert math.isnan(state.t_detect_s)
