"""fourwia_eval.campaign without a cluster: spec expansion, intervals, the fit's trace numbers
against the diagnosis' own decision, the tail fit, the store, rows and the parameter file."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from fourwia_diagnosis.config import load_diagnosis_config
from fourwia_diagnosis.decision import DecisionRules, DecisionState, decide
from fourwia_eval.campaign import fit as fitting
from fourwia_eval.campaign import stats, traces, worker
from fourwia_eval.campaign.spec import (
    CampaignError,
    load_campaign,
    parse_campaign,
    simulate_argv,
)
from fourwia_eval.campaign.store import Store

BASE = """
name: t
seed: 5
blocks:
  - name: f
    sample: random
    runs: 7
    cross: [controller]
    axes:
      scenario: [j-turn, straight-line]
      controller: [ftc, open-loop]
      fault_wheel: [fl, fr, rl, rr]
      severity: {uniform: [0.1, 0.9]}
      onset_s: {uniform: [1.0, 3.0]}
      mu: {uniform: [0.3, 1.0]}
      seed: {randint: [0, 50]}
  - name: h
    sample: grid
    axes:
      scenario: [j-turn, diag-unknown-mu]
      seed: [0, 1, 2]
      fault_wheel: [none, rr]     # rr with severity 0 is healthy: the same run
"""


def test_expansion_is_deterministic_crossed_and_deduplicated():
    a = parse_campaign(BASE).runs
    b = parse_campaign(BASE).runs
    assert a == b
    faults = [r for r in a if r['block'] == 'f']
    assert len(faults) == 14
    for i in range(0, 14, 2):   # each draw with both controllers, all else equal
        x, y = faults[i], faults[i + 1]
        assert {x['controller'], y['controller']} == {'ftc', 'open-loop'}
        assert {k: v for k, v in x.items() if k not in ('controller', 'key')} == \
            {k: v for k, v in y.items() if k not in ('controller', 'key')}
    for r in faults:
        assert 0.1 <= r['severity'] <= 0.9 and 1.0 <= r['onset_s'] <= 3.0
        assert 0.3 <= r['mu'] <= 1.0 and 0 <= r['seed'] <= 50
        assert r['severity'] == round(r['severity'], 3)
    healthy = [r for r in a if r['block'] == 'h']
    assert len(healthy) == 6 and all(r['fault_wheel'] == 'none' for r in healthy)
    assert len({r['key'] for r in a}) == len(a)
    other = parse_campaign(BASE.replace('seed: 5', 'seed: 6')).runs
    assert [r['key'] for r in other] != [r['key'] for r in a]


@pytest.mark.parametrize('change, msg', [
    ('runs: 7', 'runs: 0'), ('scenario: [j-turn, straight-line]', 'scenario: [nope]'),
    ('controller: [ftc, open-loop]', 'controller: [pid]'),
    ('severity: {uniform: [0.1, 0.9]}', 'severity: {uniform: [0.9, 0.1]}'),
    ('severity: {uniform: [0.1, 0.9]}', 'severity: 1.5'),
    ('mu: {uniform: [0.3, 1.0]}', 'mu: -1'), ('sample: random', 'sample: sobol'),
    ('fault_wheel: [fl, fr, rl, rr]', 'fault_wheel: [front]'),
    ('seed: {randint: [0, 50]}', 'colour: [red]'), ('cross: [controller]', 'cross: [mu]'),
])
def test_bad_campaigns_are_refused(change, msg):
    with pytest.raises(CampaignError):
        parse_campaign(BASE.replace(change, msg))


def test_packaged_campaigns_load():
    sizes = {name: len(load_campaign(name).runs) for name in ('smoke', 'standard', 'thresholds')}
    assert 40 <= sizes['smoke'] <= 60
    assert sizes['standard'] >= 500
    thr = load_campaign('thresholds').runs
    assert len(thr) >= 100 and all(r['fault_wheel'] == 'none' for r in thr)


def test_simulate_args_round_trip_through_the_parser():
    import importlib.util
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
    spec = importlib.util.spec_from_file_location(
        'simulate_script', os.path.join(root, 'scripts', 'simulate.py'))
    import sys
    sys.path.insert(0, os.path.join(root, 'scripts'))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for run in parse_campaign(BASE).runs:
        args = mod.build_parser().parse_args(simulate_argv(run))
        assert args.scenario == run['scenario'] and args.seed == run['seed']
        assert args.mu == run['mu'] and args.controller == run['controller']
        if run['fault_wheel'] == 'none':
            assert args.fault == ['none']
        else:
            wheel, rest = args.fault[0].split(':')
            factor, onset = rest.split('@')
            assert wheel == run['fault_wheel'] and float(onset) == run['onset_s']
            assert float(factor) == pytest.approx(1.0 - run['severity'], abs=1e-9)


def test_clopper_pearson_and_poisson_known_values():
    lo, hi = stats.clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10), rel=1e-9)
    lo, hi = stats.clopper_pearson(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 10), rel=1e-9)
    lo, hi = stats.clopper_pearson(5, 10)      # textbook: 0.1871, 0.8129
    assert lo == pytest.approx(0.18709, abs=1e-4) and hi == pytest.approx(0.81291, abs=1e-4)
    assert all(math.isnan(x) for x in stats.clopper_pearson(0, 0))
    rate, lo, hi = stats.poisson_rate(0, 2.0)
    assert rate == 0.0 and hi == pytest.approx(-math.log(0.05) / 2.0)
    rate, lo, hi = stats.poisson_rate(4, 2.0)   # exact Garwood interval for 4: 1.0899, 10.2416
    assert rate == 2.0 and lo == pytest.approx(1.0899 / 2, abs=1e-3)
    assert hi == pytest.approx(10.2416 / 2, abs=1e-3)


def _decide_alarms(ratio, excited, n, dt):
    """The diagnosis' own decision rule: is any wheel's flag raised, and when first."""
    state = DecisionState()
    rules = DecisionRules(n, 100, True, False)
    first = [math.nan] * 4
    for k in range(len(ratio)):
        decide(state, rules, k * dt, list(ratio[k]), list(excited[k]))
        for i in range(4):
            if state.wheels[i].faulty and math.isnan(first[i]):
                first[i] = k * dt
    return first


@pytest.mark.parametrize('seed', range(6))
def test_offline_statistics_match_the_decision_rule(seed):
    """For random residual streams the block maxima / crossings say exactly which d0 the
    diagnosis' decide() would alarm at, and when."""
    rng = np.random.default_rng(seed)
    dt, n_s, d0_run = 0.005, 800, 25.0
    ratio = np.abs(rng.normal(0.6, 0.35, (n_s, 4)))
    ratio[400:, 2] += np.linspace(0.0, 1.5, n_s - 400)      # a growing fault on wheel 2
    excited = rng.random((n_s, 4)) > 0.15
    t = np.arange(n_s) * dt
    onset = 400 * dt
    blocks, crossings = traces.fit_statistics(t, ratio, excited, d0_run, dt, 2, onset,
                                              debounces_s=(0.05,))
    n = 10
    for d0 in (15.0, 22.0, 30.0, 41.0):
        first = _decide_alarms(ratio * d0_run / d0, excited, n, dt)
        pre = min(first[i] if math.isfinite(first[i]) else math.inf for i in range(4))
        pre_alarm = pre < onset
        assert pre_alarm == any(b[3] > d0 for b in blocks), d0
        if not pre_alarm:
            row = [c for c in crossings if c[1] == d0]
            want = first[2] - onset if math.isfinite(first[2]) else None
            got = row[0][2] if row else None
            assert (got is None) == (want is None)
            if want is not None:
                assert got == pytest.approx(want, abs=1e-9)


def test_tail_fit_recovers_an_exponential_tail():
    rng = np.random.default_rng(1)
    x = 10.0 + rng.exponential(3.0, 20000)          # P(X > x) = exp(-(x - 10) / 3)
    hours = len(x) / 3600.0                          # one block per second
    tail = stats.fit_tail(x, hours)
    assert tail.scale == pytest.approx(3.0, rel=0.1)
    want = 10.0 + 3.0 * math.log(3600.0 / 0.01)     # rate 0.01/h
    assert tail.threshold_for_rate(0.01) == pytest.approx(want, rel=0.05)
    assert abs(tail.gpd_shape) < 0.1
    with pytest.raises(ValueError):
        stats.fit_tail(x[:5], 0.01)


def test_tail_fit_follows_a_heavy_tail_and_never_a_bounded_one():
    from scipy import stats as sps
    x = 10.0 + sps.genpareto.rvs(0.3, scale=2.0, size=20000, random_state=3)
    hours = len(x) / 3600.0
    tail = stats.fit_tail(x, hours)
    assert tail.shape == pytest.approx(0.3, abs=0.08)
    p = 0.01 / 3600.0                                  # rate 0.01/h at one block per second
    want = 10.0 + 2.0 / 0.3 * (p ** -0.3 - 1.0)
    got = tail.threshold_for_rate(0.01)
    assert got == pytest.approx(want, rel=0.3)
    expo = tail.u + np.mean(x[x > tail.u] - tail.u) * math.log(tail.p_u / p)
    assert got > 1.5 * expo                            # the exponential would be far too low
    bounded = 10.0 + sps.uniform.rvs(0, 5.0, size=5000, random_state=4)   # shape -1
    tb = stats.fit_tail(bounded, len(bounded) / 3600.0)
    assert tb.gpd_shape < -0.5 and tb.shape == 0.0
    assert tb.threshold_for_rate(0.01) > 15.0          # beyond the bounded tail's end point


def _fake_data():
    rng = np.random.default_rng(2)
    peaks = {d: 5.0 + rng.exponential(2.0 / (1 + 3 * d), 3000) for d in traces.DEBOUNCE_GRID_S}
    hours = {d: 3000 / 3600.0 for d in traces.DEBOUNCE_GRID_S}
    faults = []
    grid = np.asarray(traces.D0_GRID_N)
    for k in range(40):
        size = 10.0 + 2.0 * k             # the fault's residual (N)
        delay = {d: np.where(grid < size, 0.1 + d + grid / size, np.nan)
                 for d in traces.DEBOUNCE_GRID_S}
        other = {d: np.full(len(grid), np.nan) for d in traces.DEBOUNCE_GRID_S}
        faults.append(fitting.FaultRun(str(k), 'rr', 0.5, {d: 0.0 for d in delay}, delay,
                                       other))
    return fitting.FitData(peaks, hours, faults, 'synthetic')


def test_fit_meets_the_budget_and_tighter_budget_costs_detection():
    data = _fake_data()
    loose = fitting.fit(data, 1.0)
    tight = fitting.fit(data, 0.001)
    for res, budget in ((loose, 1.0), (tight, 0.001)):
        for e in res['per_debounce']:
            assert e['false_alarms']['predicted_per_h'] <= budget * 1.0001
        c = res['chosen']
        assert c['detection']['p_detect'] == max(e['detection']['p_detect']
                                                 for e in res['per_debounce'])
    assert tight['chosen']['d0_n'] > loose['chosen']['d0_n']
    for res, budget in ((loose, 1.0), (tight, 0.001)):     # never over budget on the data
        fa = res['chosen']['false_alarms']
        assert fa['alarms'] <= budget * fa['hours']
    assert tight['chosen']['detection']['p_detect'] <= loose['chosen']['detection']['p_detect']
    assert 'fitted' in fitting.fit_markdown(tight)
    with pytest.raises(ValueError):
        fitting.fit(data, 0.0)


def test_param_file_loads_in_the_diagnosis_config(tmp_path):
    path = os.path.join(tmp_path, 'd.yaml')
    fitting.write_param_file(path, 31.5, 0.2, 'note line')
    cfg = load_diagnosis_config(path)
    default = load_diagnosis_config()
    assert cfg.d0_n == 31.5 and cfg.debounce_s == 0.2
    assert cfg.replace(d0_n=default.d0_n, debounce_s=default.debounce_s) == default
    with open(path, encoding='utf-8') as fh:
        assert '/**:' in fh.read()


def _summary(detected=(), false_alarms=()):
    return {'mu': 0.8, 'duration_s': 6.0,
            'diagnosis': {'detected': list(detected), 'false_alarms': list(false_alarms),
                          'final': {'k_hat': [30.0, 30.0, 30.0, 9.0],
                                    'mu_hat': [0.8] * 4}},
            'tracking': {'lateral_error_max_m': 0.1, 'lateral_error_final_m': 0.05,
                         'lateral_offset_final_m': -0.05, 'vx_rms_error_mps': 0.1,
                         'yaw_rate_rms_error_radps': 0.01},
            'performance': {'fallbacks': 0}}


@pytest.mark.parametrize('fault, det, fa, want', [
    ('rr', [{'wheel': 'rr', 'time_s': 2.5, 'k_hat': 9.0}], [], 'correct'),
    ('rr', [], [{'wheel': 'fl', 'time_s': 2.4}], 'wrong'),
    ('rr', [], [{'wheel': 'fl', 'time_s': 1.0}], 'early'),
    ('rr', [], [], 'missed'),
    ('none', [], [], 'none'),
    ('none', [], [{'wheel': 'fr', 'time_s': 3.0}], 'false_alarm'),
])
def test_row_outcomes(fault, det, fa, want):
    run = {'fault_wheel': fault, 'onset_s': 2.0 if fault != 'none' else None}
    row = worker.row_from_summary(run, _summary(det, fa))
    assert row['isolation'] == want
    assert row['false_alarms'] == len(fa)
    if det or fa:
        first = min([*det, *fa], key=lambda e: e['time_s'])
        assert row['detected_wheel'] == first['wheel']
        assert row[f'flag_time_s_{first["wheel"]}'] == first['time_s']
    else:
        assert row['detected_wheel'] is None
    assert row['k_hat_final_rr'] == 9.0


def test_failing_run_is_recorded_and_stored(tmp_path, monkeypatch):
    run = parse_campaign(BASE).runs[0]

    def boom(_run):
        raise RuntimeError('simulated crash')
    monkeypatch.setattr(worker, 'simulate', boom)
    res = worker.run_one(run, 't')
    assert res['row']['status'] == 'failed' and 'simulated crash' in res['row']['error']
    store = Store(str(tmp_path))
    store.add([res])
    assert store.finished() == {run['key']: 'failed'}
    (row,) = store.rows()
    assert row['simulate_args'].startswith('--scenario')
    assert row['code_version'] == worker.code_version() != 'unknown'
    store.close()


def test_merged_halves_fit_like_the_whole():
    data = _fake_data()
    halves = []
    for part in (slice(0, 1500), slice(1500, 3000)):
        halves.append(fitting.FitData({d: v[part] for d, v in data.peaks.items()},
                                      {d: h / 2 for d, h in data.hours.items()},
                                      data.faults[:20] if part.start == 0 else data.faults[20:]))
    merged = fitting.merge(halves)
    a, b = fitting.fit(data, 0.1), fitting.fit(merged, 0.1)
    assert a['chosen']['d0_n'] == b['chosen']['d0_n']
    assert a['chosen']['detection'] == b['chosen']['detection']
