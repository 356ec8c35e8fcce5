"""The statistics of a campaign directory: PNGs and a markdown summary (DIR/report/).

From the ``runs`` table (status ok), with exact intervals (:mod:`.stats`, 95 %):

* detection probability (the faulty wheel flagged, at any time after the onset) against
  severity, per wheel and per friction band; Clopper-Pearson intervals;
* false alarms per hour of healthy driving (flags on healthy wheels of healthy runs, and before
  the onset of fault runs), Poisson interval, upper bound when there are none; per scenario;
* detection delay (first flag on the faulty wheel minus onset) distribution per severity band;
* isolation confusion matrix: true faulty wheel (or none) against the first wheel flagged;
* max lateral error against severity for ftc / no-reconfig / open-loop.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from fourwia_model import WHEELS

from . import stats
from .store import Store

CONTROLLERS = ('ftc', 'no-reconfig', 'open-loop')


def bands(values: list[float], max_distinct: int = 8, n_bins: int = 5,
          lo: float | None = None, hi: float | None = None) -> list[tuple[float, float, str]]:
    """(low, high, label) bands: each distinct value when there are few, else equal bins."""
    vals = sorted(set(values))
    if not vals:
        return []
    if len(vals) <= max_distinct:
        return [(v, v, f'{v:g}') for v in vals]
    a = min(vals) if lo is None else lo
    b = max(vals) if hi is None else hi
    edges = np.linspace(a, b, n_bins + 1)
    return [(float(edges[i]), float(edges[i + 1]), f'{edges[i]:.2f}-{edges[i + 1]:.2f}')
            for i in range(n_bins)]


def in_band(x: float, band: tuple[float, float, str], last: bool) -> bool:
    lo, hi, _ = band
    if lo == hi:
        return abs(x - lo) < 1e-12
    return lo <= x < hi or (last and x == hi)


def _band_of(x: float, bs: list) -> int | None:
    for i, b in enumerate(bs):
        if in_band(x, b, i == len(bs) - 1):
            return i
    return None


def detected(row: dict) -> bool:
    """The faulty wheel was flagged after the onset."""
    t = row.get(f'flag_time_s_{row["fault_wheel"]}')
    return t is not None and t >= row['onset_s']


def healthy_alarm_time(rows: list[dict]) -> tuple[int, float]:
    """(flags raised on healthy wheels while healthy, hours of healthy driving)."""
    k, secs = 0, 0.0
    for r in rows:
        if r['fault_wheel'] == 'none':
            k += int(r['false_alarms'] or 0)
            secs += r['duration_s']
        else:
            secs += r['onset_s']
            k += sum(1 for w in WHEELS if r[f'flag_time_s_{w}'] is not None
                     and r[f'flag_time_s_{w}'] < r['onset_s'])
    return k, secs / 3600.0


def summarize(rows: list[dict]) -> dict[str, Any]:
    """Every table of the report as data."""
    ok = [r for r in rows if r['status'] == 'ok']
    faults = [r for r in ok if r['fault_wheel'] != 'none']
    out: dict[str, Any] = {'runs': len(rows), 'ok': len(ok),
                           'failed': len(rows) - len(ok), 'fault_runs': len(faults),
                           'healthy_runs': len(ok) - len(faults)}
    sev_b = bands([r['severity'] for r in faults], lo=0.0, hi=1.0)
    mu_b = bands([r['mu'] for r in faults], n_bins=3)
    out['severity_bands'] = [b[2] for b in sev_b]
    out['mu_bands'] = [b[2] for b in mu_b]

    def det_table(groups):
        table = {}
        for name, members in groups.items():
            cells = []
            for i, b in enumerate(sev_b):
                sel = [r for r in members if in_band(r['severity'], b, i == len(sev_b) - 1)]
                k = sum(detected(r) for r in sel)
                lo, hi = stats.clopper_pearson(k, len(sel))
                cells.append({'k': k, 'n': len(sel), 'p': k / len(sel) if sel else math.nan,
                              'ci': [lo, hi]})
            table[name] = cells
        return table

    out['detection_by_wheel'] = det_table(
        {w: [r for r in faults if r['fault_wheel'] == w] for w in WHEELS})
    out['detection_by_mu'] = det_table(
        {b[2]: [r for r in faults if _band_of(r['mu'], mu_b) == i] for i, b in enumerate(mu_b)})
    out['detection_all'] = det_table({'all': faults})['all'] if faults else []
    k, hours = healthy_alarm_time(ok)
    rate, lo, hi = stats.poisson_rate(k, hours)
    out['false_alarms'] = {'alarms': k, 'hours': hours, 'rate_per_h': rate, 'ci_per_h': [lo, hi]}
    per_scn = {}
    for scn in sorted({r['scenario'] for r in ok}):
        k, h = healthy_alarm_time([r for r in ok if r['scenario'] == scn])
        rate, lo, hi = stats.poisson_rate(k, h)
        per_scn[scn] = {'alarms': k, 'hours': h, 'rate_per_h': rate, 'ci_per_h': [lo, hi]}
    out['false_alarms_by_scenario'] = per_scn
    delays = {b[2]: [] for b in sev_b}
    for r in faults:
        i = _band_of(r['severity'], sev_b)
        t = r.get(f'flag_time_s_{r["fault_wheel"]}')
        if i is not None and t is not None and t >= r['onset_s']:
            delays[sev_b[i][2]].append(t - r['onset_s'])
    out['delays'] = {k: {'n': len(v), 'median_s': float(np.median(v)) if v else math.nan,
                         'p90_s': float(np.percentile(v, 90)) if v else math.nan,
                         'max_s': float(np.max(v)) if v else math.nan, 'values': v}
                     for k, v in delays.items()}
    labels = [*WHEELS, 'none']
    conf = np.zeros((5, 5), dtype=int)
    for r in ok:
        truth = labels.index(r['fault_wheel'])
        got = r['detected_wheel']   # an early alarm counts under the wheel it flagged
        conf[truth, labels.index(got) if got in WHEELS else 4] += 1
    out['confusion'] = {'labels': labels, 'matrix': conf.tolist()}
    out['isolation'] = {c: sum(r['isolation'] == c for r in ok)
                        for c in ('correct', 'wrong', 'early', 'missed', 'none', 'false_alarm')}
    lat = {}
    for c in CONTROLLERS:
        cells = []
        for i, b in enumerate(sev_b):
            v = [r['lateral_error_max_m'] for r in faults if r['controller'] == c
                 and in_band(r['severity'], b, i == len(sev_b) - 1)
                 and r['lateral_error_max_m'] is not None]
            cells.append({'n': len(v), 'median_m': float(np.median(v)) if v else math.nan,
                          'p90_m': float(np.percentile(v, 90)) if v else math.nan})
        lat[c] = cells
    out['lateral_error'] = lat
    walls = [r['wall_time_s'] for r in rows if r['wall_time_s'] is not None]
    out['wall_time_s_sum'] = float(np.sum(walls)) if walls else 0.0
    out['code_versions'] = sorted({r['code_version'] or '?' for r in rows})
    out['errors'] = sorted({(r['error'] or '').splitlines()[0] for r in rows
                            if r['status'] != 'ok'})[:10]
    return out


def _figures(s: dict[str, Any], rows: list[dict], out: str) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    files = []
    x = np.arange(len(s['severity_bands']))

    def det_plot(table, title, name):
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for j, (label, cells) in enumerate(table.items()):
            p = np.array([c['p'] for c in cells])
            lo = np.array([c['ci'][0] for c in cells])
            hi = np.array([c['ci'][1] for c in cells])
            off = (j - (len(table) - 1) / 2) * 0.06
            ok = np.isfinite(p)
            ax.errorbar(x[ok] + off, p[ok], yerr=[p[ok] - lo[ok], hi[ok] - p[ok]], fmt='o-',
                        capsize=3, label=label)
        ax.set_xticks(x, s['severity_bands'])
        ax.set_xlabel('severity (lost fraction of the motor gain)')
        ax.set_ylabel('detection probability (95 % CI)')
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = os.path.join(out, name)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)

    if s['fault_runs']:
        det_plot(s['detection_by_wheel'], 'Detection vs severity, per wheel',
                 'detection_by_wheel.png')
        det_plot(s['detection_by_mu'], 'Detection vs severity, per friction band',
                 'detection_by_mu.png')
        fig, ax = plt.subplots(figsize=(7, 4.2))
        data = [s['delays'][b]['values'] for b in s['severity_bands']]
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=s['severity_bands'])
        ax.set_xlabel('severity')
        ax.set_ylabel('detection delay after onset (s)')
        ax.set_title('Detection delay')
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = os.path.join(out, 'delays.png')
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for c in CONTROLLERS:
            med = np.array([cell['median_m'] for cell in s['lateral_error'][c]])
            p90 = np.array([cell['p90_m'] for cell in s['lateral_error'][c]])
            ok = np.isfinite(med)
            if ok.any():
                ax.plot(x[ok], med[ok], 'o-', label=f'{c} median')
                ax.plot(x[ok], p90[ok], ':', color=ax.lines[-1].get_color(), label=f'{c} p90')
        ax.set_xticks(x, s['severity_bands'])
        ax.set_xlabel('severity')
        ax.set_ylabel('max lateral error (m)')
        ax.set_yscale('log')
        ax.set_title('Path error by controller')
        ax.grid(alpha=0.3, which='both')
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = os.path.join(out, 'lateral_error.png')
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    conf = np.array(s['confusion']['matrix'])
    fig, ax = plt.subplots(figsize=(5, 4.4))
    ax.imshow(conf, cmap='Blues')
    labels = s['confusion']['labels']
    ax.set_xticks(range(5), labels)
    ax.set_yticks(range(5), labels)
    for i in range(5):
        for j in range(5):
            ax.text(j, i, str(conf[i, j]), ha='center', va='center',
                    color='white' if conf[i, j] > conf.max() / 2 else 'black')
    ax.set_xlabel('first wheel flagged')
    ax.set_ylabel('true faulty wheel')
    ax.set_title('Isolation confusion matrix')
    fig.tight_layout()
    path = os.path.join(out, 'confusion.png')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    return files


def markdown(s: dict[str, Any], meta: dict[str, str]) -> str:
    """The summary as markdown."""
    fa = s['false_alarms']
    lines = [f'# Campaign {meta.get("campaign", "?")}', '',
             f'Code version {", ".join(s["code_versions"]) or "?"}; {s["runs"]} runs stored: '
             f'{s["ok"]} ok ({s["fault_runs"]} with a fault, {s["healthy_runs"]} healthy), '
             f'{s["failed"]} failed. Sum of run wall times {s["wall_time_s_sum"]:.0f} s.', '',
             '## False alarms per hour of healthy driving', '',
             f'{fa["alarms"]} in {fa["hours"]:.3f} h: {fa["rate_per_h"]:.3g}/h, 95 % interval '
             f'{fa["ci_per_h"][0]:.3g}-{fa["ci_per_h"][1]:.3g}/h'
             + (' (upper bound: none seen)' if fa['alarms'] == 0 else '') + '.', '',
             '| scenario | alarms | hours | rate /h | 95 % interval /h |', '|---|---|---|---|---|']
    for scn, v in s['false_alarms_by_scenario'].items():
        lines.append(f'| {scn} | {v["alarms"]} | {v["hours"]:.3f} | {v["rate_per_h"]:.3g} | '
                     f'{v["ci_per_h"][0]:.3g}-{v["ci_per_h"][1]:.3g} |')
    if s['fault_runs']:
        head = '| | ' + ' | '.join(f'sev {b}' for b in s['severity_bands']) + ' |'
        sep = '|---|' + '---|' * len(s['severity_bands'])

        def cell(c):
            if not c['n']:
                return '-'
            return f'{c["k"]}/{c["n"]} = {c["p"]:.2f} [{c["ci"][0]:.2f}, {c["ci"][1]:.2f}]'

        lines += ['', '## Detection probability vs severity (95 % Clopper-Pearson)', '',
                  head, sep, '| all | ' + ' | '.join(cell(c) for c in s['detection_all']) + ' |']
        for w, cells in s['detection_by_wheel'].items():
            lines.append(f'| {w} | ' + ' | '.join(cell(c) for c in cells) + ' |')
        lines += ['', 'Per friction band (mu):', '', head, sep]
        for m, cells in s['detection_by_mu'].items():
            lines.append(f'| mu {m} | ' + ' | '.join(cell(c) for c in cells) + ' |')
        lines += ['', '## Detection delay after onset (s)', '',
                  '| severity | n | median | p90 | max |', '|---|---|---|---|---|']
        for b, v in s['delays'].items():
            lines.append(f'| {b} | {v["n"]} | {v["median_s"]:.3f} | {v["p90_s"]:.3f} | '
                         f'{v["max_s"]:.3f} |')
        lines += ['', '## Max lateral error (m): median / p90', '', head.replace('| |',
                                                                             '| controller |'),
                  sep]
        for c, cells in s['lateral_error'].items():
            lines.append(f'| {c} | ' + ' | '.join(
                f'{x["median_m"]:.3f} / {x["p90_m"]:.3f}' if x['n'] else '-' for x in cells)
                + ' |')
    labels = s['confusion']['labels']
    lines += ['', '## Isolation (rows: true faulty wheel, columns: first wheel flagged)', '',
              '| true \\ flagged | ' + ' | '.join(labels) + ' |', '|---|' + '---|' * 5]
    for lab, row in zip(labels, s['confusion']['matrix']):
        lines.append(f'| {lab} | ' + ' | '.join(str(v) for v in row) + ' |')
    lines += ['', 'Outcomes: ' + ', '.join(f'{k} {v}' for k, v in s['isolation'].items()) + '.']
    if s['errors']:
        lines += ['', '## Failed runs (first line of each distinct error)', '']
        lines += [f'- `{e}`' for e in s['errors']]
    lines += ['', 'Figures: detection_by_wheel.png, detection_by_mu.png, delays.png, '
              'lateral_error.png, confusion.png.']
    return '\n'.join(lines) + '\n'


def make_report(out_dir: str) -> dict[str, Any]:
    """Write DIR/report/summary.md, summary.json and the PNGs; returns the summary data."""
    import json

    path = os.path.join(out_dir, 'campaign.sqlite')
    if not os.path.isfile(path):
        raise FileNotFoundError(f'{path}: no campaign store')
    store = Store(out_dir)
    try:
        rows = store.rows()
        meta = store.meta()
    finally:
        store.close()
    s = summarize(rows)
    rep = os.path.join(out_dir, 'report')
    os.makedirs(rep, exist_ok=True)
    s['figures'] = _figures(s, rows, rep)
    with open(os.path.join(rep, 'summary.md'), 'w', encoding='utf-8') as fh:
        fh.write(markdown(s, meta))
    slim = {k: v for k, v in s.items() if k != 'delays'}
    slim['delays'] = {k: {a: b for a, b in v.items() if a != 'values'}
                      for k, v in s['delays'].items()}
    with open(os.path.join(rep, 'summary.json'), 'w', encoding='utf-8') as fh:
        json.dump(slim, fh, indent=1, default=float)
    return s
