"""A controller that answers one period late: the diagnosis takes u from what the sample says
was applied (fourwia_diagnosis.pairing.applied_control), not from an assumed command.

The loop below is the in-process closed loop reduced to what matters here: PlantSim, the
fault-tolerant controller and two diagnosers fed the same samples, one the way diagnosis_node
does now (the sample's applied torque), one by the old rule (the command answering the
previous sample, reproduced by hand). With ``delay`` periods the plant applies the command
answering sample k over the period ending at k + 1 + delay, as plant_node's
``command_delay_periods`` and run_scenario's ``command_delay_periods`` do.

What is measured on this 200 Hz loop (4 wheels x severities 0.5, 1 x straight-line, j-turn):
the applied-torque rule's final k_hat one period late equals the on-time run's within 0.02 N m
per unit (the estimator's window noise is 0.3-1 N m per unit); the old rule pairs each sample
with a command 3-5 N m away from the one applied, and its healthy-wheel k_hat is shifted by a
systematic +0.02-0.05 N m per unit (a one-period shift of a smooth command is a small error
for this low-passed estimator: it grows with the delay, about +0.3 at 8 periods, and the
applied rule also covers holds and the plant's safe ramp, which no command describes).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fourwia_diagnosis.config import load_diagnosis_config
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_diagnosis.pairing import applied_control
from fourwia_eval.closed_loop import run_scenario
from fourwia_ftc.config import load_controller_config
from fourwia_ftc.controller import FaultTolerantController
from fourwia_model.params import load_vehicle_params
from fourwia_model.tire import load_tire_model
from fourwia_plant.motors import FaultSchedule, parse_fault
from fourwia_plant.scenarios import load_scenario
from fourwia_plant.sim import PlantSim

DT = 0.005
WHEELS = ('fl', 'fr', 'rl', 'rr')
CASES = [(scn, onset, w, sev) for scn, onset in (('straight-line', 2.0), ('j-turn', 2.3))
         for w in WHEELS for sev in (1.0, 0.5)]


def _run(scenario: str, fault: str, delay: int, duration_s: float = 3.5) -> dict:
    scn = dataclasses.replace(load_scenario(scenario), driver=None)
    p, tire = load_vehicle_params(), load_tire_model()
    sim = PlantSim(scn, None, None, None, 0, DT, faults=FaultSchedule([parse_fault(fault)]))
    ctrl = FaultTolerantController(p, tire, load_controller_config(), DT, mode='ftc')
    applied_rule = FaultDiagnoser(p, tire, load_diagnosis_config(), DT)
    old_rule = FaultDiagnoser(p, tire, load_diagnosis_config(), DT)
    sample = sim.reset()
    previous_command = np.zeros(4)         # the command answering the previous sample
    not_applied = [np.zeros(4)] * delay    # commands on their way to the plant
    k_new, k_old, pairing_error = [], [], []
    diag_before = None   # the controller at t_k uses the diagnosis of t_{k-1}, as the graph's
    for _ in range(int(round(duration_s / DT))):
        u_applied, why = applied_control(sample, p.k0, p.u_min, p.u_max)
        assert why == ''
        diag = applied_rule.update(sample, u_applied)
        k_new.append(diag.k_hat.copy())
        k_old.append(old_rule.update(sample, previous_command).k_hat.copy())
        pairing_error.append(p.k0 * np.abs(previous_command - u_applied))
        v_des, delta = sim.driver_reference()
        u = ctrl.update(sample, v_des, delta, diag_before).u
        diag_before = diag
        previous_command = u
        not_applied.append(u)
        sample = sim.step(not_applied.pop(0))
    return {'k_new': np.array(k_new), 'k_old': np.array(k_old), 'diag': diag,
            'pairing_error_nm': np.array(pairing_error)}


@pytest.fixture(scope='module')
def grid() -> list[dict]:
    out = []
    for scn, onset, wheel, severity in CASES:
        fault = f'{wheel}:{1.0 - severity:g}@{onset}'
        on_time, late = _run(scn, fault, 0), _run(scn, fault, 1)
        out.append({'case': (scn, fault), 'wheel': WHEELS.index(wheel), 'on': on_time,
                    'late': late})
    return out


def _final(k: np.ndarray) -> np.ndarray:
    return k[-100:].mean(axis=0)      # the last 0.5 s


def test_late_controller_gives_the_on_time_k_hat_with_the_applied_torque(grid):
    for run in grid:
        on, late = run['on'], run['late']
        noise = on['k_new'][-100:].std(axis=0)      # the estimator's own window noise
        diff = np.abs(_final(late['k_new']) - _final(on['k_new']))
        assert np.all(diff <= 0.1), (run['case'], diff)       # N m per unit, k0 = 30
        assert np.all(diff < 0.5 * noise), (run['case'], diff, noise)
        # the same wheel flagged, at most two periods apart
        assert np.array_equal(late['diag'].faulty, on['diag'].faulty), run['case']
        assert late['diag'].faulty[run['wheel']], run['case']
        assert abs(late['diag'].detection_time_s - on['diag'].detection_time_s) <= 2 * DT + 1e-9


def test_old_rule_pairs_the_wrong_command_and_shifts_k_hat(grid):
    """The old rule on the same late run: every sample paired with a command the plant had not
    applied yet, and a systematic k_hat shift on the healthy wheels that the applied rule does
    not have."""
    shift_old, shift_new = [], []
    for run in grid:
        on, late = run['on'], run['late']
        # on time the old rule is exact (sample k was produced by the command of k-1) ...
        assert np.max(on['pairing_error_nm'][1:]) < 1e-9, run['case']
        # ... one period late it is a command 1+ N m away on average, on every wheel
        assert np.all(late['pairing_error_nm'][20:].mean(axis=0) > 1.0), run['case']
        healthy = [i for i in range(4) if i != run['wheel']]
        shift_old += list((_final(late['k_old']) - _final(on['k_new']))[healthy])
        shift_new += list((_final(late['k_new']) - _final(on['k_new']))[healthy])
    mean_old, mean_new = float(np.mean(shift_old)), float(np.mean(shift_new))
    print(f'healthy-wheel k_hat shift one period late: old rule {mean_old:+.4f}, applied rule '
          f'{mean_new:+.4f} N m per unit (grid of {len(grid)})')
    assert mean_old > 0.01
    assert mean_old > 3.0 * abs(mean_new)
    assert np.mean(np.array(shift_old) > 0) > 0.8       # the same sign nearly everywhere


def test_in_process_loop_delay_matches_this_loop():
    """run_scenario(command_delay_periods=1) is the late plant of the graph test: its k_hat is
    this loop's applied-rule k_hat (the same samples, the same u) up to its fault memory and
    safe-command supervision, which a clean run never uses."""
    log, summary = run_scenario('straight-line', faults='rr:0@2', duration_s=3.0,
                                command_delay_periods=1)
    mine = _run('straight-line', 'rr:0@2', 1, duration_s=3.0)
    n = len(mine['k_new'])
    assert np.max(np.abs(log['k_hat'][:n] - mine['k_new'])) < 1e-9
    assert [d['wheel'] for d in summary['diagnosis']['detected']] == ['rr']


def test_command_delay_is_checked():
    with pytest.raises(ValueError, match='command_delay_periods'):
        run_scenario('straight-line', duration_s=0.1, command_delay_periods=-1)
