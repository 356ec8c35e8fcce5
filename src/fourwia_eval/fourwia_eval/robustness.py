"""Robustness grids of the diagnosis beyond the paper's accurate-model case.

Each grid runs the in-process closed loop (:func:`fourwia_eval.closed_loop.run_scenario`, default
sensor noise, seeded) over a set of cases and returns one row (a dict) per run. The tests in
``fourwia_eval/test/test_robustness_grids.py`` assert on the rows; ``scripts/robustness.py``
prints them as markdown tables and plots them.

* :func:`mismatch_grid`: the plant's true tire B, C, D scaled in [0.8, 1.2] (one at a time and
  combined) x the paper's faults (straight-line rr:0@2, j-turn rr:0.3@2.3, lane-change rr) and
  other wheels / severities: detection, delay against the accurate-model run, false alarms.
* :func:`healthy_grid`: the same mismatches without a fault: no false alarm.
* :func:`two_fault_grid`: all six wheel pairs x factors, both at the same onset.
* :func:`sensor_fault_grid`: wheel-speed sensor bias / scale / stuck / dropout x wheel.
* :func:`friction_grid`: mu_hat and its observability against the true friction.
"""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import math
from typing import Callable, Iterable, Sequence

import numpy as np

from fourwia_eval.closed_loop import run_scenario
from fourwia_model import WHEELS

# The paper's fault cases: scenario -> (fault template with {w} and {f}, onset_s, default factor)
PAPER_CASES = {
    'straight-line': ('{w}:{f}@2', 0.0),
    'j-turn': ('{w}:{f}@2.3', 0.3),
    'lane-change': ('{w}:{f}@2.3', 0.0),
}
ONE_AT_A_TIME = ('B=0.8', 'B=1.2', 'C=0.8', 'C=1.2', 'D=0.8', 'D=1.2')
COMBINED = ('B=1.2,C=1.2,D=1.2', 'B=0.8,C=0.8,D=0.8', 'B=1.2,C=0.8,D=1.2', 'B=0.8,D=1.2',
            'front.B=0.8,rear.B=1.2')
MISMATCHES = ONE_AT_A_TIME + COMBINED
SENSOR_KINDS = ('bias:1.5', 'bias:-1.5', 'scale:1.05', 'scale:0.95', 'stuck:hold', 'stuck:0',
                'dropout:0.2', 'dropout:1')

Progress = Callable[[int, int, dict], None] | None


@dataclass(frozen=True)
class Case:
    """One run of a grid."""

    scenario: str
    faults: tuple = ()
    plant_tire: str | None = None
    sensor_faults: tuple = ()
    mu: float | None = None
    seed: int = 0


def run_case(case: Case) -> dict:
    """Run one case; the row: inputs, detections, false alarms, sensor faults, tracking."""
    log, summary = run_scenario(case.scenario, 'ftc', list(case.faults) or 'none',
                                mu=case.mu, rng_seed=case.seed, plant_tire=case.plant_tire,
                                sensor_faults=list(case.sensor_faults) or None)
    diag = summary['diagnosis']
    final = diag['final']
    t = log['t_s']
    half = len(t) // 2
    obs = log['mu_observable'][half:]
    err = np.abs(log['mu_hat'][half:] - summary['mu'])
    return {
        'scenario': case.scenario, 'faults': ';'.join(case.faults) or 'none',
        'plant_tire': case.plant_tire or 'nominal',
        'sensor_faults': ';'.join(case.sensor_faults) or 'none', 'mu': summary['mu'],
        'seed': case.seed,
        'detected': {d['wheel']: d['time_s'] for d in diag['detected']},
        'false_alarms': [d['wheel'] for d in diag['false_alarms']],
        'sensor_found': {d['wheel']: d['kind'] for d in diag['sensor_faults']},
        'lateral_error_max_m': summary['tracking']['lateral_error_max_m'],
        'lateral_error_max_own_m': summary['tracking'].get('lateral_error_max_own_m',
                                                           summary['tracking'][
                                                               'lateral_error_max_m']),
        'stiffness_factor': final['stiffness_factor'],
        'mu_hat': final['mu_hat'], 'mu_observable': final['mu_observable'],
        'mu_observable_fraction': [float(x) for x in obs.mean(axis=0)],
        'mu_error_observable_max': [float(err[obs[:, i], i].max()) if obs[:, i].any()
                                    else None for i in range(4)],
    }


def run_cases(cases: Iterable[Case], progress: Progress = None) -> list[dict]:
    """Run the cases in order (serially: each is a few seconds); progress(i, n, row)."""
    cases = list(cases)
    rows = []
    for i, case in enumerate(cases):
        rows.append(run_case(case))
        if progress is not None:
            progress(i + 1, len(cases), rows[-1])
    return rows


def _fault(scenario: str, wheel: str, factor: float | None = None) -> str:
    template, default = PAPER_CASES[scenario]
    return template.format(w=wheel, f=f'{default if factor is None else factor:g}')


def mismatch_cases(mismatches: Sequence[str] = MISMATCHES, wheels: Sequence[str] = ('rr',),
                   factors: Sequence[float | None] = (None,),
                   scenarios: Sequence[str] = tuple(PAPER_CASES)) -> list[Case]:
    """Fault cases under tire mismatch, plus the accurate-model run of each (plant_tire None)."""
    out = []
    for scn, wheel, factor in itertools.product(scenarios, wheels, factors):
        fault = (_fault(scn, wheel, factor),)
        out.append(Case(scn, fault))
        out.extend(Case(scn, fault, tire) for tire in mismatches)
    return out


def with_delays(rows: list[dict]) -> list[dict]:
    """Add to each fault row the accurate-model detection time and the delay against it."""
    base = {(r['scenario'], r['faults']): r for r in rows if r['plant_tire'] == 'nominal'}
    for r in rows:
        ref = base.get((r['scenario'], r['faults']))
        wheels = [f.split(':')[0] for f in r['faults'].split(';') if f != 'none']
        r['delay_vs_nominal_s'] = None
        if ref is None or not wheels:
            continue
        t_ref = ref['detected'].get(wheels[0])
        t = r['detected'].get(wheels[0])
        r['nominal_detection_s'] = t_ref
        if t is not None and t_ref is not None:
            r['delay_vs_nominal_s'] = t - t_ref
    return rows


def mismatch_grid(progress: Progress = None, **kwargs) -> list[dict]:
    """Run :func:`mismatch_cases` (same keywords) and add the delays."""
    return with_delays(run_cases(mismatch_cases(**kwargs), progress))


def healthy_cases(mismatches: Sequence[str] = (None,) + MISMATCHES,
                  scenarios: Sequence[str] = tuple(PAPER_CASES),
                  seeds: Sequence[int] = (0,)) -> list[Case]:
    """Fault-free runs under each mismatch."""
    return [Case(scn, (), tire, seed=seed)
            for scn, tire, seed in itertools.product(scenarios, mismatches, seeds)]


def healthy_grid(progress: Progress = None, **kwargs) -> list[dict]:
    """Run :func:`healthy_cases`."""
    return run_cases(healthy_cases(**kwargs), progress)


def two_fault_cases(factors: Sequence[float] = (0.0, 0.5),
                    scenarios: Sequence[tuple[str, float]] = (('straight-line', 2.5),
                                                              ('j-turn', 2.3))) -> list[Case]:
    """Every wheel pair x factor, both faults at the same onset."""
    return [Case(scn, (f'{a}:{f:g}@{onset:g}', f'{b}:{f:g}@{onset:g}'))
            for (scn, onset), (a, b), f in itertools.product(
                scenarios, itertools.combinations(WHEELS, 2), factors)]


def two_fault_grid(progress: Progress = None, **kwargs) -> list[dict]:
    """Run :func:`two_fault_cases`."""
    return run_cases(two_fault_cases(**kwargs), progress)


def sensor_fault_cases(kinds: Sequence[str] = SENSOR_KINDS, wheels: Sequence[str] = WHEELS,
                       scenarios: Sequence[str] = ('straight-line', 'j-turn'),
                       onset_s: float = 2.5) -> list[Case]:
    """One wheel-speed sensor fault per run, no motor fault."""
    return [Case(scn, (), None, (f'{w}:{k}@{onset_s:g}',))
            for scn, w, k in itertools.product(scenarios, wheels, kinds)]


def sensor_fault_grid(progress: Progress = None, **kwargs) -> list[dict]:
    """Run :func:`sensor_fault_cases`."""
    return run_cases(sensor_fault_cases(**kwargs), progress)


def friction_cases(mus: Sequence[float] = (0.3, 0.4, 0.6, 0.8),
                   scenarios: Sequence[str] = ('diag-unknown-mu', 'j-turn', 'lane-change',
                                               'straight-line')) -> list[Case]:
    """Fault-free runs on several roads (the friction estimate's honesty)."""
    return [Case(scn, (), None, (), mu) for scn, mu in itertools.product(scenarios, mus)]


def friction_grid(progress: Progress = None, **kwargs) -> list[dict]:
    """Run :func:`friction_cases`."""
    return run_cases(friction_cases(**kwargs), progress)


def markdown_table(rows: list[dict], columns: Sequence[str]) -> str:
    """Rows as a markdown table of the given columns (floats to 3 digits)."""
    def cell(v) -> str:
        if isinstance(v, float):
            return 'nan' if math.isnan(v) else f'{v:.3f}'
        if isinstance(v, dict):
            return ', '.join(f'{k} {x:.2f}' if isinstance(x, float) else f'{k} {x}'
                             for k, x in v.items()) or '-'
        if isinstance(v, (list, tuple)):
            return ', '.join(cell(x) for x in v) or '-'
        return '-' if v is None else str(v)
    lines = ['| ' + ' | '.join(columns) + ' |', '|' + '---|' * len(columns)]
    lines += ['| ' + ' | '.join(cell(r.get(c)) for c in columns) + ' |' for r in rows]
    return '\n'.join(lines) + '\n'


def plot_robustness(name: str, rows: list[dict], path: str) -> str:
    """One PNG per grid: what a reader would otherwise dig out of the table.

    mismatch: detection delay against the accurate-model run per case (0.5 s target band);
    healthy / two-fault / sensor: false alarms and lateral error per case; friction: mu_hat
    against the truth, observable estimates filled, the others hollow.
    """
    from fourwia_eval.plots import _plt
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 4.5))
    labels = [f"{r['scenario'][:8]} {r['faults'] if r['faults'] != 'none' else ''} "
              f"{r['plant_tire'] if r['plant_tire'] != 'nominal' else ''} "
              f"{r['sensor_faults'] if r['sensor_faults'] != 'none' else ''}".strip()
              for r in rows]
    x = np.arange(len(rows))
    if name == 'mismatch':
        delay = [r.get('delay_vs_nominal_s') for r in rows]
        ys = [d if d is not None else np.nan for d in delay]
        miss = [i for i, d in enumerate(delay) if d is None and r_is_fault(rows[i])]
        ax.bar(x, ys, color='tab:blue')
        ax.scatter(miss, [0.0] * len(miss), marker='x', color='tab:red', zorder=3,
                   label='not detected')
        ax.axhline(0.5, color='tab:red', lw=0.8, ls='--', label='+0.5 s target')
        ax.axhline(-0.5, color='tab:red', lw=0.8, ls='--')
        ax.set_ylabel('detection time - accurate-model detection, s')
    elif name == 'friction':
        for i, r in enumerate(rows):
            for w, (m, ok) in enumerate(zip(r['mu_hat'], r['mu_observable'])):
                ax.scatter(i + (w - 1.5) * 0.12, m, color=f'C{w}',
                           facecolors=f'C{w}' if ok else 'none',
                           label=WHEELS[w] if i == 0 else None)
            ax.hlines(r['mu'], i - 0.3, i + 0.3, color='k')
        ax.set_ylabel('final mu_hat (filled: observable), true mu (line)')
    else:
        lat = [r['lateral_error_max_m'] for r in rows]
        colors = ['tab:red' if r['false_alarms'] else 'tab:green' for r in rows]
        ax.bar(x, lat, color=colors)
        ax.set_ylabel('max lateral error, m (red: a false motor alarm)')
        ax.set_yscale('symlog', linthresh=0.1)
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=90, fontsize=6)
    ax.set_title(f'diagnosis robustness: {name} ({len(rows)} runs, default sensor noise)')
    ax.grid(True, axis='y', alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def r_is_fault(row: dict) -> bool:
    """True when the row injected a motor fault."""
    return row['faults'] != 'none'
