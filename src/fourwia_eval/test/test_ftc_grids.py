"""Closed-loop grids of the controller side of issue 17 (plant + diagnosis + controller cores,
default sensor noise, seed 0): faults of every severity incl. those below the detectable bound
(path feedback), fair scoring against each controller's own fault-free path, and two
simultaneous motor faults with an oracle diagnosis (so that the controller side is tested
whatever the diagnosis finds)."""

import itertools

import numpy as np
import pytest

from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_eval.closed_loop import parse_faults, run_scenario
from fourwia_model import WHEELS

SEVERITIES = (0.95, 0.9, 0.8, 0.7, 0.5, 0.3, 0.0)
ONSET = {'straight-line': 2.0, 'j-turn': 2.3}
LIMIT_M = 0.2


def _lateral(scenario, wheel, factor, controller='ftc'):
    _, s = run_scenario(scenario, controller, [f'{wheel}:{factor}@{ONSET[scenario]}'])
    tr = s['tracking']
    return tr['lateral_error_max_m'], tr['lateral_error_max_own_m'], s


@pytest.mark.parametrize('scenario', ('straight-line', 'j-turn'))
def test_faults_below_the_detectable_bound_stay_on_path(scenario):
    """rr x0.9 / x0.8 are not detected on the straight line (the SMC alone handles them); with
    the path feedback they stay within 0.2 m like the detected ones (without it: 0.19 / 0.43 m
    on this machine)."""
    for factor in (0.9, 0.8, 0.0):
        lat, own, s = _lateral(scenario, 'rr', factor)
        assert lat < LIMIT_M and own < LIMIT_M, (scenario, factor, lat, own)
        if scenario == 'straight-line' and factor > 0.7:
            assert s['diagnosis']['detected'] == []     # really the undetected band


@pytest.mark.slow
@pytest.mark.parametrize('scenario', ('straight-line', 'j-turn'))
def test_severity_grid_every_wheel_within_0p2_m(scenario):
    rows = []
    for wheel in WHEELS:
        for factor in SEVERITIES:
            lat, own, s = _lateral(scenario, wheel, factor)
            # false alarms are the diagnosis grids' business; the controller must hold the path
            rows.append((wheel, factor, lat, own, bool(s['diagnosis']['detected'])))
    print('\n'.join(f'{scenario} {w} x{f}: {lat:.3f} / own {own:.3f} m, detected {d}'
                    for w, f, lat, own, d in rows))
    bad = [r for r in rows if not (r[2] < LIMIT_M and r[3] < LIMIT_M)]
    assert bad == []
    assert any(not r[4] for r in rows) and any(r[4] for r in rows)   # both bands in the grid


def test_the_path_feedback_is_what_keeps_the_undetected_fault_on_path():
    import dataclasses

    from fourwia_ftc.config import load_controller_config
    off = dataclasses.replace(load_controller_config(), path_feedback=False)
    _, s_off = run_scenario('straight-line', 'ftc', ['rr:0.8@2'], controller_config=off)
    _, s_on = run_scenario('straight-line', 'ftc', ['rr:0.8@2'])
    assert s_off['tracking']['lateral_error_max_m'] > 2.0 * LIMIT_M
    assert s_on['tracking']['lateral_error_max_m'] < LIMIT_M / 2.0


def test_each_controller_is_scored_against_its_own_fault_free_path():
    """j-turn: the open-loop car's fault-free path is not the ftc car's; scored against the ftc
    path a left-front fault that turns it less looks like an improvement."""
    _, free = run_scenario('j-turn', 'open-loop', 'none')
    _, fl = run_scenario('j-turn', 'open-loop', ['fl:0.5@2.3'])
    tr0, tr = free['tracking'], fl['tracking']
    assert tr0['lateral_error_max_own_m'] == 0.0                 # its own path: itself
    assert tr0['lateral_error_max_m'] > 1.0                     # far from the ftc path
    assert tr['lateral_error_max_m'] < tr0['lateral_error_max_m']   # the unfair figure
    assert tr['lateral_error_max_own_m'] > 0.5                  # the fault does hurt
    assert tr['reference_path_own'].startswith('fault-free open-loop run')
    # for ftc (and on the y = 0 line) both keys are one figure
    _, f = run_scenario('j-turn', 'ftc', ['fl:0.5@2.3'])
    assert f['tracking']['lateral_error_max_own_m'] == f['tracking']['lateral_error_max_m']
    _, st = run_scenario('straight-line', 'no-reconfig', ['rr:0@2'])
    assert st['tracking']['lateral_error_max_own_m'] == st['tracking']['lateral_error_max_m']


# ------------------------------------------------------------------ two faults, oracle diagnosis
def _oracle_run(monkeypatch, scenario, faults, delay_s=0.15):
    """Run with a diagnosis that flags each faulty wheel delay_s after its onset with the true
    gain (what a diagnosis that finds both faults gives the controller). Lateral error against
    the fault-free ftc path of the real loop."""
    ref = None
    if scenario != 'straight-line':
        ref_log, _ = run_scenario(scenario, 'ftc', 'none', reference_path=None)
        ref = np.column_stack([ref_log['x_m'], ref_log['y_m']])
    schedule = parse_faults(faults)
    update = FaultDiagnoser.update

    def oracle(self, sample, u_prev):
        out = update(self, sample, u_prev)
        out.faulty = np.zeros(4, dtype=bool)
        out.excited = np.ones(4, dtype=bool)
        out.k_hat = np.full(4, 30.0)
        out.e_k = np.zeros(4)
        out.isolated_wheel = -1
        for f in schedule.faults:
            if sample.t_s >= f.onset_s + delay_s:
                out.faulty[f.wheel] = True
                out.k_hat[f.wheel] = 30.0 * f.factor
                out.e_k[f.wheel] = f.factor - 1.0
                out.isolated_wheel = f.wheel
        return out
    with monkeypatch.context() as m:
        m.setattr(FaultDiagnoser, 'update', oracle)
        return run_scenario(scenario, 'ftc', faults, reference_path=ref)


def _no_spin(log, onset_s):
    late = log['t_s'] > onset_s + 1.0
    r_err = log['yaw_rate_radps'][late] - log['yaw_rate_score_ref_radps'][late]
    return float(np.max(np.abs(r_err)))


def test_both_left_motors_lost_the_car_coasts_straight(monkeypatch):
    """fl:0 + rl:0 at 2.5 s on the straight line, both flagged: yaw has priority, the right
    wheels stop pushing, the car coasts on the heading the 0.15 s before the flags left it (no
    braking: u >= 0, nothing can turn it back). Measured: 1.99 m, vx >= 22.9 m/s."""
    log, s = _oracle_run(monkeypatch, 'straight-line', ['fl:0@2.5', 'rl:0@2.5'])
    assert _no_spin(log, 2.5) < 0.01
    assert np.nanmin(log['vx_mps']) > 20.0
    assert s['tracking']['lateral_error_max_m'] < 3.0
    late = log['t_s'] > 4.0
    assert np.all(log['u'][late][:-1][:, [1, 3]] < 0.05)
    assert s['performance']['fallbacks'] == 0


def test_two_faults_on_different_sides_j_turn_stays_on_path(monkeypatch):
    log, s = _oracle_run(monkeypatch, 'j-turn', ['rr:0.3@2.3', 'fl:0.5@2.3'])
    assert s['tracking']['lateral_error_max_m'] < LIMIT_M
    assert _no_spin(log, 2.3) < 0.01
    k = log['gains_used'][log['t_s'] > 3.0][:-1]
    np.testing.assert_allclose(k[:, [0, 3]], np.tile([15.0, 9.0], (len(k), 1)), atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize('scenario', ('straight-line', 'j-turn'))
def test_all_wheel_pairs_with_an_oracle_diagnosis(monkeypatch, scenario):
    onset = 2.5 if scenario == 'straight-line' else 2.3
    for a, b in itertools.combinations(WHEELS, 2):
        for factor in (0.0, 0.5):
            log, s = _oracle_run(monkeypatch, scenario, [f'{a}:{factor}@{onset}',
                                                         f'{b}:{factor}@{onset}'])
            lat = s['tracking']['lateral_error_max_m']
            one_side_lost = factor == 0.0 and a[1] == b[1]
            print(f'{scenario} {a}+{b} x{factor}: {lat:.3f} m')
            assert _no_spin(log, onset) < 0.01, (a, b, factor)
            assert lat < (3.0 if one_side_lost else LIMIT_M), (a, b, factor, lat)


def test_severity_sweep_table_and_plot(tmp_path):
    from fourwia_eval.plots import plot_severity_sweep
    from fourwia_eval.sweeps import severity_markdown, severity_sweep
    rows = severity_sweep(('straight-line',), ('ftc', 'open-loop'), ('rr',), (0.9, 0.0),
                          duration_s=4.0)
    assert len(rows) == 4
    by = {(r['controller'], r['factor']): r for r in rows}
    assert not by[('ftc', 0.9)]['detected'] and by[('ftc', 0.0)]['detected']
    assert by[('open-loop', 0.0)]['lateral_error_max_own_m'] > \
        10.0 * by[('ftc', 0.0)]['lateral_error_max_own_m']
    table = severity_markdown(rows)
    assert '| straight-line | ftc | rr |' in table and '*' in table   # undetected marked
    path = plot_severity_sweep(rows, str(tmp_path / 'sev' / 'severity.png'))
    with open(path, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('faults', (['fl:0@2.5', 'rl:0@2.5'], ['fr:0@2.5', 'rr:0@2.5']))
def test_both_motors_of_one_side_lost_with_the_real_diagnosis(faults):
    """The same with the diagnosis itself (it flags both 0.15 s after the onset, with gain
    estimates that pass through 6-15 N m per u on the way to 0): the gain of a flagged wheel
    falls at once and does not rise while the yaw loop is out of its layer, so the car coasts
    like with the oracle (measured 2.69 / 2.74 m; 6.54 / 3.36 m with the symmetric filter)."""
    log, s = run_scenario('straight-line', 'ftc', faults)
    assert {d['wheel'] for d in s['diagnosis']['detected']} == {f[:2] for f in faults}
    assert _no_spin(log, 2.5) < 0.01
    assert np.nanmin(log['vx_mps']) > 20.0
    assert s['tracking']['lateral_error_max_m'] < 3.5
