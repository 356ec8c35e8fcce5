"""Reproductions of paper Sec. 5.2 in closed loop (plant + diagnosis + controller cores)."""

import numpy as np
import pytest

from fourwia_eval.closed_loop import cross_track, parse_faults, run_scenario

CONTROLLERS = ('ftc', 'no-reconfig', 'open-loop')


@pytest.fixture(scope='module')
def jturn():
    return {c: run_scenario('j-turn', c) for c in CONTROLLERS}


@pytest.fixture(scope='module')
def lanechange():
    return {c: run_scenario('lane-change', c) for c in CONTROLLERS}


def _check_manoeuvre(runs):
    s = {c: runs[c][1] for c in CONTROLLERS}
    lat = {c: s[c]['tracking']['lateral_error_max_m'] for c in CONTROLLERS}
    # ftc follows the path: at most a fifth of the uncontrolled car's error, below no-reconfig's
    assert lat['ftc'] <= lat['open-loop'] / 5.0
    assert lat['ftc'] < lat['no-reconfig']
    # ... and speed and yaw rate
    tr = s['ftc']['tracking']
    assert tr['vx_rms_error_mps'] < 0.05
    assert tr['yaw_rate_rms_error_radps'] < 0.005
    assert tr['vx_rms_error_mps'] < s['open-loop']['tracking']['vx_rms_error_mps'] / 5.0
    # the diagnosis isolates rr after the onset, no false alarm
    det = s['ftc']['diagnosis']['detected']
    assert [d['wheel'] for d in det] == ['rr']
    assert 2.3 < det[0]['time_s'] < 3.3
    assert s['ftc']['diagnosis']['false_alarms'] == []
    # Figs. 7 / 12: after detection the healthy same-side wheel (fr) takes up the loss
    log = runs['ftc'][0]
    after = log['t_s'] > det[0]['time_s'] + 0.2
    torque = log['torque_nm'][after]
    assert np.mean(torque[:, 1]) > 1.8 * np.mean(torque[:, 0])
    u_after = log['u'][after][:-1]
    frac = np.mean(u_after[:, 1] > u_after[:, 0])
    print('share of samples with u_fr > u_fl after detection:', frac)
    assert frac > 0.9
    # no-reconfig keeps the nominal split; nothing fell back; commands inside the limits
    nor = runs['no-reconfig'][0]
    assert np.all(nor['gains_used'][:-1] == 30.0)
    assert s['ftc']['performance']['fallbacks'] == 0
    u = log['u'][:-1]
    assert np.all(u >= -1e-9) and np.all(u <= 10.0 + 1e-9)


def test_j_turn_reproduction(jturn):
    _check_manoeuvre(jturn)
    # healthy-vehicle reference: the fault-free path the lateral error is measured against
    assert jturn['ftc'][1]['tracking']['reference_path'].startswith('fault-free ftc run')


def test_lane_change_reproduction(lanechange):
    _check_manoeuvre(lanechange)


@pytest.fixture(scope='module')
def straight():
    return {
        'lag1': run_scenario('straight-line', 'open-loop', driver_lag_s=1.0)[1],
        'lag2': run_scenario('straight-line', 'open-loop', driver_lag_s=2.0)[1],
        'ftc': run_scenario('straight-line', 'ftc')[1],
    }


def test_straight_line_driver_lag_and_ftc(straight):
    e1 = straight['lag1']['tracking']['lateral_error_max_m']
    e2 = straight['lag2']['tracking']['lateral_error_max_m']
    # the lateral error grows with the driver's lag (paper Fig. 17: 0.7 m at 1 s, 2.3 m at 2 s)
    assert e2 > 2.0 * e1
    assert 0.35 < e1 < 1.4 and 1.2 < e2 < 4.6   # within a factor 2 of the paper's figures
    # the driver corrects: the car comes back towards the line
    assert straight['lag2']['tracking']['lateral_error_final_m'] < 0.5 * e2
    # ftc without any driver correction stays within 0.2 m of the line
    assert straight['ftc']['tracking']['reference_path'] == 'line y = 0'
    assert straight['ftc']['tracking']['lateral_error_max_m'] <= 0.2


def test_summary_keys_and_fault_free_run():
    log, s = run_scenario('straight-line', 'ftc', 'none', duration_s=1.5)
    for key in ('scenario', 'controller', 'mu', 'duration_s', 'faults', 'diagnosis', 'tracking',
                'performance'):
        assert key in s
    assert s['faults'] == [] and s['diagnosis']['detected'] == []
    assert s['diagnosis']['false_alarms'] == []
    for key in ('mu_hat', 'k_hat', 'phi', 'e_k', 'faulty'):
        assert len(s['diagnosis']['final'][key]) == 4
    for key in ('vx_rms_error_mps', 'yaw_rate_rms_error_radps', 'lateral_error_max_m',
                'lateral_error_final_m', 'lateral_offset_final_m'):
        assert np.isfinite(s['tracking'][key])
    assert s['performance']['realtime_factor'] > 1.0
    assert s['duration_s'] == 1.5 and log['t_s'][-1] == pytest.approx(1.5)


def test_constant_torque_scenario_ignores_controller():
    _, s = run_scenario('diag-known-mu', 'ftc', duration_s=0.5)
    assert s['controller'] == 'constant-torque'


def test_bad_options_raise_value_error():
    with pytest.raises(ValueError, match='unknown scenario'):
        run_scenario('nope')
    with pytest.raises(ValueError, match='controller'):
        run_scenario('j-turn', 'pid')
    with pytest.raises(ValueError, match='driver'):
        run_scenario('j-turn', 'ftc', driver_lag_s=1.0)
    with pytest.raises(ValueError):
        run_scenario('j-turn', 'ftc', ['rr:0@2', 'none'])
    with pytest.raises(ValueError):
        run_scenario('j-turn', 'ftc', duration_s=-1.0)
    assert parse_faults('none').faults == []
    assert parse_faults(['rr:0.3@2.3', 'fl:0.5@1']).faults[1].wheel == 0


def test_cross_track_sign_and_distance():
    ref = np.column_stack([np.linspace(0.0, 10.0, 11), np.zeros(11)])
    pts = np.array([[2.5, 1.0], [7.0, -0.5]])
    np.testing.assert_allclose(cross_track(pts, ref), [1.0, -0.5])


def test_both_left_wheels_lost_yaw_has_priority():
    """fl and rl -> 0 (beyond the paper's single fault; diagnosis allowed to flag several wheels).

    Once B knows both left wheels are gone, ax and yaw can only be produced together by the right
    wheels; yaw has priority, so the allocator stops pushing (the car coasts) instead of turning.
    """
    import dataclasses

    from fourwia_diagnosis.config import DiagnosisConfig
    dcfg = dataclasses.replace(DiagnosisConfig(), single_fault=False)
    faults = ['fl:0@2', 'rl:0@2']
    log, s = run_scenario('straight-line', 'ftc', faults, diagnosis_config=dcfg)
    _, s_ol = run_scenario('straight-line', 'open-loop', faults, diagnosis_config=dcfg)
    assert {d['wheel'] for d in s['diagnosis']['detected']} == {'fl', 'rl'}
    assert s['performance']['fallbacks'] == 0
    late = (log['t_s'] > 6.0) & (log['t_s'] < 9.9)
    assert np.all(log['u'][late][:, [1, 3]] < 0.05)          # right wheels stop pushing
    assert np.all(np.abs(log['yaw_rate_radps'][late]) < 0.02)  # no spin
    assert s['tracking']['lateral_error_max_m'] < 0.5 * s_ol['tracking']['lateral_error_max_m']
    assert np.min(log['vx_mps']) > 15.0                       # open-loop ends up spinning


def test_gain_estimate_of_a_dead_motor_stays_physical(lanechange):
    # rr -> 0 at 2.3 s: the allocator then gives rr little or no command, where eq. 33's quotient
    # is noise over a small number. The estimate is held there and never leaves [-k0, 3 k0].
    log = lanechange['ftc'][0]
    k_hat = log['k_hat'][np.isfinite(log['k_hat']).all(axis=1)]
    assert np.all(k_hat >= -30.0) and np.all(k_hat <= 90.0)
    late = log['t_s'] > 4.0
    rr = log['k_hat'][late, 3]
    assert np.all(np.abs(rr) < 6.0), (rr.min(), rr.max())   # true gain 0: stays near it


def test_fault_memory_keeps_a_fault_the_diagnosis_forgets(monkeypatch):
    """The in-process loop runs the controller node's fault memory: a diagnosis that stops
    flagging rr (as a restarted diagnosis node would) does not give the controller k0 back."""
    from fourwia_diagnosis.estimator import FaultDiagnoser

    update = FaultDiagnoser.update

    def forgetting(self, sample, u_prev):
        out = update(self, sample, u_prev)
        if sample.t_s >= 4.0:
            out.faulty = np.zeros(4, dtype=bool)          # "cannot tell", no flags
            out.excited = np.zeros(4, dtype=bool)
            out.isolated_wheel = -1
            out.k_hat = np.full(4, 30.0)
        return out
    monkeypatch.setattr(FaultDiagnoser, 'update', forgetting)
    log, summary = run_scenario('j-turn', 'ftc', duration_s=5.0, reference_path=None)
    assert [d['wheel'] for d in summary['diagnosis']['detected']] == ['rr']
    late = log['t_s'] > 4.1
    assert not log['faulty'][late].any()                  # the log is the diagnosis' own output
    k0 = log['gains_used'][0, 0]
    assert np.all(log['gains_used'][late & np.isfinite(log['gains_used'][:, 3]), 3] < 0.6 * k0)
