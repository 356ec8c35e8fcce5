"""Choose d0 and the debounce from healthy data for a false-alarm budget (alarms per hour).

Data (:mod:`.traces`): the healthy driving cut into 1 s blocks, each with its largest debounced
residual ``max m_n`` (N) for every debounce value n of the grid; a block raises an alarm at
threshold d0 exactly when d0 < its maximum. So the false-alarm rate of (d0, n) is the rate of
blocks whose maximum exceeds d0. Within the data it is counted; beyond it (a budget of one alarm
in hundreds of hours from a campaign of a few hours) the tail of the block maxima is fitted
(:func:`.stats.fit_tail`: generalised Pareto excesses over the 90 % quantile, shape >= 0) and
extrapolated. For each debounce the fit takes the smallest d0 (rounded up to 0.5 N) whose
predicted rate meets the budget and that the data do not already show over it (no more than
budget x hours blocks above it), then reads off the fault runs the detection probability
(faulty wheel crossing d0 after the onset, before any other wheel, with no alarm before the
onset) and delays that d0 gives; the debounce with the highest detection probability (then
the shortest median delay) is chosen.

The same data come from recorded bags of healthy drives (fourwia_bringup.calibration
re-diagnoses each bag in-process and gives the same per-block numbers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
import sqlite3
from typing import Any, Iterable

import numpy as np
import yaml

from fourwia_diagnosis.config import default_config_path
from fourwia_model.params import read_param_file

from . import stats
from .traces import D0_GRID_N, DEBOUNCE_GRID_S

CURRENT_D0_N = 25.0
CURRENT_DEBOUNCE_S = 0.1
ROC_D0_N = (10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0, 60.0, 80.0)


@dataclass
class FaultRun:
    """What the fit needs of one fault run."""

    key: str
    wheel: str
    severity: float
    pre_peak: dict[float, float]                 # debounce -> largest pre-onset block max
    delay: dict[float, np.ndarray]               # debounce -> delay per D0_GRID_N (nan: none)
    other: dict[float, np.ndarray]               # debounce -> first other-wheel crossing
    grid_max_n: float = max(D0_GRID_N)           # largest d0 its store holds crossings for


@dataclass
class FitData:
    """Healthy block maxima per debounce, their driving hours, and the fault runs."""

    peaks: dict[float, np.ndarray]
    hours: dict[float, float]
    faults: list[FaultRun] = field(default_factory=list)
    source: str = ''


def load_store(out_dir: str, *, with_healthy: bool = True, where: str = '') -> FitData:
    """Fit data of a campaign directory's store (healthy blocks of every ok run, fault runs).

    :param where: an SQL condition on the runs table selecting the runs used (e.g.
        ``tire_mismatch = 'none'``); empty: all
    """
    path = os.path.join(out_dir, 'campaign.sqlite')
    if not os.path.isfile(path):
        raise FileNotFoundError(f'{path}: no campaign store')
    db = sqlite3.connect(path)
    try:
        cond = f' AND ({where})' if where else ''
        ok = f"SELECT key FROM runs WHERE status = 'ok'{cond}"
        peaks: dict[float, list] = {}
        hours: dict[float, float] = {}
        pre: dict[tuple, float] = {}
        for key, deb, blen, peak in db.execute(
                f'SELECT key, debounce_s, block_len_s, peak_n FROM healthy_blocks '
                f'WHERE key IN ({ok})'):
            if with_healthy:
                peaks.setdefault(deb, []).append(peak)
                hours[deb] = hours.get(deb, 0.0) + blen / 3600.0
            pre[(key, deb)] = max(pre.get((key, deb), 0.0), peak)
        grid = {d: i for i, d in enumerate(D0_GRID_N)}
        meta = dict(db.execute('SELECT name, value FROM meta'))
        grid_max = float(meta.get('d0_grid_max_n', 80.0))   # stores before the meta key: 80
        faults = []
        runs = db.execute("SELECT key, fault_wheel, severity FROM runs WHERE status = 'ok' "
                          f"AND fault_wheel != 'none'{cond}").fetchall()
        cross: dict[str, list] = {}
        for row in db.execute('SELECT key, debounce_s, d0_n, delay_s, other_s FROM crossings'):
            cross.setdefault(row[0], []).append(row[1:])
        for key, wheel, sev in runs:
            delay = {d: np.full(len(D0_GRID_N), np.nan) for d in DEBOUNCE_GRID_S}
            other = {d: np.full(len(D0_GRID_N), np.nan) for d in DEBOUNCE_GRID_S}
            for deb, d0, dl, ot in cross.get(key, []):
                if deb in delay and d0 in grid:
                    delay[deb][grid[d0]] = np.nan if dl is None else dl
                    other[deb][grid[d0]] = np.nan if ot is None else ot
            faults.append(FaultRun(key, wheel, float(sev),
                                   {d: pre.get((key, d), 0.0) for d in DEBOUNCE_GRID_S},
                                   delay, other, grid_max))
    finally:
        db.close()
    return FitData({d: np.asarray(v) for d, v in peaks.items()}, hours, faults,
                   f'campaign store {path}' + (f' where {where}' if where else ''))


def merge(parts: list[FitData]) -> FitData:
    """Several campaigns' fit data as one (healthy blocks and fault runs together)."""
    peaks: dict[float, list] = {}
    hours: dict[float, float] = {}
    faults: list[FaultRun] = []
    for p in parts:
        for d, v in p.peaks.items():
            peaks.setdefault(d, []).extend(v.tolist())
            hours[d] = hours.get(d, 0.0) + p.hours[d]
        faults += p.faults
    return FitData({d: np.asarray(v) for d, v in peaks.items()}, hours, faults,
                   '; '.join(p.source for p in parts))


def from_blocks(blocks: Iterable[tuple], source: str = '') -> FitData:
    """Fit data from healthy block tuples (debounce_s, block_start_s, block_len_s, peak_n)."""
    peaks: dict[float, list] = {}
    hours: dict[float, float] = {}
    for deb, _, blen, peak in blocks:
        peaks.setdefault(deb, []).append(peak)
        hours[deb] = hours.get(deb, 0.0) + blen / 3600.0
    return FitData({d: np.asarray(v) for d, v in peaks.items()}, hours, [], source)


def _grid_index(d0: float) -> int | None:
    """Index of the smallest grid d0 >= d0 (the conservative side), None above the grid."""
    for i, g in enumerate(D0_GRID_N):
        if g >= d0 - 1e-9:
            return i
    return None


def detection(faults: list[FaultRun], d0: float, debounce_s: float) -> dict[str, Any]:
    """Detection of the fault runs at (d0, debounce): counts, interval, delays."""
    j = _grid_index(d0)
    if j is None or any(d0 > f.grid_max_n for f in faults):   # above the stored grid: unknown
        return {'detected': 0, 'runs': len(faults), 'p_detect': math.nan,
                'ci': [math.nan, math.nan], 'delay_median_s': math.nan,
                'delay_p90_s': math.nan}
    delays = []
    n_det = 0
    for f in faults:
        if f.pre_peak.get(debounce_s, 0.0) > d0:
            continue
        dl, ot = f.delay[debounce_s][j], f.other[debounce_s][j]
        if math.isfinite(dl) and not (math.isfinite(ot) and ot <= dl):
            n_det += 1
            delays.append(dl)
    n = len(faults)
    lo, hi = stats.clopper_pearson(n_det, n)
    return {'detected': n_det, 'runs': n, 'p_detect': n_det / n if n else math.nan,
            'ci': [lo, hi], 'delay_median_s': float(np.median(delays)) if delays else math.nan,
            'delay_p90_s': float(np.percentile(delays, 90)) if delays else math.nan}


def false_alarms(data: FitData, d0: float, debounce_s: float,
                 tail: stats.TailFit | None) -> dict[str, Any]:
    """Counted and predicted false alarms per hour at (d0, debounce)."""
    peaks = data.peaks.get(debounce_s, np.empty(0))
    hours = data.hours.get(debounce_s, 0.0)
    k = int(np.sum(peaks > d0))
    rate, lo, hi = stats.poisson_rate(k, hours)
    pred = float(tail.rate_per_hour(d0, peaks)) if tail is not None else math.nan
    return {'alarms': k, 'hours': hours, 'rate_per_h': rate, 'ci_per_h': [lo, hi],
            'predicted_per_h': pred}


def fit(data: FitData, budget_per_h: float, debounces_s=DEBOUNCE_GRID_S) -> dict[str, Any]:
    """The fit (see the module docstring): per debounce, the chosen one, today's setting."""
    if not budget_per_h > 0:
        raise ValueError(f'budget must be > 0 alarms per hour, got {budget_per_h!r}')
    per: dict[float, dict] = {}
    tails: dict[float, stats.TailFit] = {}
    for deb in debounces_s:
        peaks = data.peaks.get(deb)
        if peaks is None or len(peaks) == 0:
            continue
        tail = stats.fit_tail(peaks, data.hours[deb])
        tails[deb] = tail
        d0 = math.ceil(tail.threshold_for_rate(budget_per_h) * 2.0) / 2.0
        # never a d0 the data already show over budget: k blocks above it in T hours
        k_allowed = int(math.floor(budget_per_h * data.hours[deb]))
        top = np.sort(peaks)[::-1]
        if k_allowed < len(top):
            d0 = max(d0, math.floor(top[k_allowed] * 2.0) / 2.0 + 0.5)
        d0 = max(d0, 0.5)
        entry = {'debounce_s': deb, 'd0_n': d0,
                 'tail': {'u_n': tail.u, 'scale_n': tail.scale, 'p_u': tail.p_u,
                          'blocks': tail.n_blocks, 'excesses': tail.n_excess,
                          'gpd_shape': tail.gpd_shape, 'shape_used': tail.shape,
                          'blocks_per_h': tail.blocks_per_hour},
                 'false_alarms': false_alarms(data, d0, deb, tail),
                 'detection': detection(data.faults, d0, deb) if data.faults else None,
                 'roc': []}
        for x in sorted(set(ROC_D0_N) | {d0}):
            entry['roc'].append({'d0_n': x, **{k: v for k, v in false_alarms(
                data, x, deb, tail).items() if k in ('rate_per_h', 'predicted_per_h',
                                                      'alarms')},
                'p_detect': (detection(data.faults, x, deb)['p_detect']
                             if data.faults else math.nan)})
        per[deb] = entry
    if not per:
        raise ValueError('no healthy blocks to fit (run a campaign with healthy driving)')

    def score(e):
        det = e['detection']
        if det is None or not math.isfinite(det['p_detect']):
            return (-1.0, -e['d0_n'])
        md = det['delay_median_s']
        return (det['p_detect'], -(md if math.isfinite(md) else 1e9))

    best = max(per.values(), key=score)
    cur_tail = tails.get(CURRENT_DEBOUNCE_S)
    current = {'d0_n': CURRENT_D0_N, 'debounce_s': CURRENT_DEBOUNCE_S,
               'false_alarms': (false_alarms(data, CURRENT_D0_N, CURRENT_DEBOUNCE_S, cur_tail)
                                if cur_tail else None),
               'detection': (detection(data.faults, CURRENT_D0_N, CURRENT_DEBOUNCE_S)
                             if data.faults else None)}
    return {'budget_per_h': budget_per_h, 'source': data.source, 'chosen': best,
            'current': current, 'per_debounce': [per[d] for d in sorted(per)]}


def write_param_file(path: str, d0_n: float, debounce_s: float, note: str = '') -> None:
    """A complete diagnosis parameter file (keyed ``/**:``): config/diagnosis.yaml's values with
    model.d0_n and decision.debounce_s replaced, so diagnosis_node ``--params-file`` and
    fourwia_diagnosis.config.load_diagnosis_config both load it."""
    flat = read_param_file(default_config_path())
    flat['model.d0_n'] = float(d0_n)
    flat['decision.debounce_s'] = float(debounce_s)
    nested: dict[str, Any] = {}
    for key, value in flat.items():
        node = nested
        *parents, leaf = key.split('.')
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    header = ('# Diagnosis parameters fitted by scripts/campaign.py fit '
              '(fourwia_eval.campaign.fit)\n'
              '# from config/diagnosis.yaml with model.d0_n and decision.debounce_s replaced.\n')
    header += ''.join(f'# {line}\n' for line in note.splitlines())
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write(header)
        yaml.safe_dump({'/**': {'ros__parameters': nested}}, fh, sort_keys=False)


def fit_markdown(res: dict[str, Any]) -> str:
    """The fit as markdown: chosen setting vs today's, per debounce, the ROC table."""
    def fa(x):
        if not x:
            return 'n/a'
        lo, hi = x['ci_per_h']
        return (f'{x["alarms"]} in {x["hours"]:.2f} h = {x["rate_per_h"]:.3g}/h '
                f'(95 % CI {lo:.3g}-{hi:.3g}); predicted {x["predicted_per_h"]:.3g}/h')

    def det(x):
        if not x:
            return 'n/a (no fault runs)'
        lo, hi = x['ci']
        return (f'{x["detected"]}/{x["runs"]} = {x["p_detect"]:.3f} (95 % CI {lo:.3f}-{hi:.3f}),'
                f' delay median {x["delay_median_s"]:.3f} s, p90 {x["delay_p90_s"]:.3f} s')

    c, cur = res['chosen'], res['current']
    lines = [f'# Threshold fit ({res["source"]})', '',
             f'Budget: {res["budget_per_h"]:g} false alarms per hour of healthy driving.', '',
             '| setting | d0 (N) | debounce (s) | false alarms | detection |',
             '|---|---|---|---|---|',
             f'| fitted | {c["d0_n"]:g} | {c["debounce_s"]:g} | {fa(c["false_alarms"])} | '
             f'{det(c["detection"])} |',
             f'| today | {cur["d0_n"]:g} | {cur["debounce_s"]:g} | {fa(cur["false_alarms"])} | '
             f'{det(cur["detection"])} |', '',
             '## Per debounce', '',
             '| debounce (s) | d0 for budget (N) | tail u (N) | scale (N) | excesses | GPD shape |'
             ' shape used | false alarms | detection |', '|---|---|---|---|---|---|---|---|---|']
    for e in res['per_debounce']:
        t = e['tail']
        lines.append(f'| {e["debounce_s"]:g} | {e["d0_n"]:g} | {t["u_n"]:.2f} | '
                     f'{t["scale_n"]:.2f} | {t["excesses"]} | {t["gpd_shape"]:.2f} | '
                     f'{t["shape_used"]:.2f} | '
                     f'{fa(e["false_alarms"])} | {det(e["detection"])} |')
    lines += ['', '## ROC (false alarms per hour: counted / predicted; detection probability)',
              '', '| debounce (s) | d0 (N) | counted /h | predicted /h | P(detect) |',
              '|---|---|---|---|---|']
    for e in res['per_debounce']:
        for r in e['roc']:
            lines.append(f'| {e["debounce_s"]:g} | {r["d0_n"]:g} | {r["rate_per_h"]:.3g} | '
                         f'{r["predicted_per_h"]:.3g} | {r["p_detect"]:.3f} |')
    return '\n'.join(lines) + '\n'


def roc_figure(data: FitData, res: dict[str, Any], path: str) -> str:
    """P(detect) against predicted false alarms per hour over the d0 grid, per debounce."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    grid = np.asarray(D0_GRID_N)
    for e in res['per_debounce']:
        deb = e['debounce_s']
        tail = stats.fit_tail(data.peaks[deb], data.hours[deb])
        rate = tail.rate_per_hour(grid, data.peaks[deb])
        pdet = [detection(data.faults, x, deb)['p_detect'] for x in grid]
        ax.plot(np.maximum(rate, 1e-6), pdet, '-', label=f'debounce {deb:g} s')
    c, cur = res['chosen'], res['current']
    for s, mk, name in ((c, 'o', 'fitted'), (cur, 's', 'today')):
        if s.get('detection') and s.get('false_alarms'):
            ax.plot(max(s['false_alarms']['predicted_per_h'], 1e-6), s['detection']['p_detect'],
                    mk, ms=9, mfc='none', label=f'{name}: d0 {s["d0_n"]:g} N, '
                    f'{s["debounce_s"]:g} s')
    ax.axvline(res['budget_per_h'], color='k', lw=0.8, ls='--', label='budget')
    ax.set_xscale('log')
    ax.set_xlabel('predicted false alarms per hour of healthy driving')
    ax.set_ylabel('detection probability (fault runs)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
