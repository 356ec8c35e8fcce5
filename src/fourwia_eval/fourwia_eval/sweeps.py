"""Closed-loop sweeps of fault severity: lateral error per controller, wheel and severity.

Each point is one in-process run (``closed_loop.run_scenario``, default sensor noise, seed 0
unless given) with one motor fault ``WHEEL:FACTOR@ONSET``; the rows carry both lateral-error
figures of the summary (against the ftc fault-free path, and against the controller's own) and
whether the diagnosis found the fault, so a table or plot shows the band below the detectable
bound beside the detected one.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

from .closed_loop import run_scenario

SEVERITIES = (0.95, 0.9, 0.8, 0.7, 0.5, 0.3, 0.0)
ONSETS_S = {'straight-line': 2.0, 'j-turn': 2.3, 'lane-change': 2.3}


def severity_sweep(scenarios: Sequence[str] = ('straight-line', 'j-turn'),
                   controllers: Sequence[str] = ('ftc', 'no-reconfig', 'open-loop'),
                   wheels: Sequence[str] = ('rr', 'fl'),
                   severities: Sequence[float] = SEVERITIES, *, rng_seed: int = 0,
                   progress: Callable[[dict], None] | None = None, **run_kwargs) -> list[dict]:
    """Run the grid; one row per run.

    :param scenarios: scenario names (onset from ONSETS_S, else 2.0 s)
    :param severities: gain factors of the faulty motor (1 = healthy, 0 = dead)
    :param progress: called with each row as it is done
    :param run_kwargs: passed to run_scenario (e.g. controller_config)
    :return: rows {scenario, controller, wheel, factor, onset_s, lateral_error_max_m,
        lateral_error_max_own_m, detected, detection_time_s, false_alarms}
    """
    rows = []
    for scenario in scenarios:
        onset = ONSETS_S.get(scenario, 2.0)
        for controller in controllers:
            for wheel in wheels:
                for factor in severities:
                    _, s = run_scenario(scenario, controller, [f'{wheel}:{factor:g}@{onset:g}'],
                                        rng_seed=rng_seed, **run_kwargs)
                    tr = s['tracking']
                    det = [d for d in s['diagnosis']['detected'] if d['wheel'] == wheel]
                    row = {'scenario': scenario, 'controller': controller, 'wheel': wheel,
                           'factor': float(factor), 'onset_s': onset,
                           'lateral_error_max_m': tr['lateral_error_max_m'],
                           'lateral_error_max_own_m': tr['lateral_error_max_own_m'],
                           'detected': bool(det),
                           'detection_time_s': det[0]['time_s'] if det else math.nan,
                           'false_alarms': [a['wheel'] for a in s['diagnosis']['false_alarms']]}
                    rows.append(row)
                    if progress is not None:
                        progress(row)
    return rows


def severity_markdown(rows: list[dict], key: str = 'lateral_error_max_own_m') -> str:
    """Markdown table: one line per scenario, controller and wheel, one column per severity;
    an undetected fault's figure is marked with a star."""
    factors = sorted({r['factor'] for r in rows}, reverse=True)
    lines = ['| scenario | controller | wheel | ' + ' | '.join(f'x{f:g}' for f in factors) + ' |',
             '|---|---|---|' + '---|' * len(factors)]
    groups: dict[tuple, dict] = {}
    for r in rows:
        groups.setdefault((r['scenario'], r['controller'], r['wheel']), {})[r['factor']] = r
    for (scenario, controller, wheel), by_f in groups.items():
        cells = []
        for f in factors:
            r = by_f.get(f)
            cells.append('' if r is None else
                         f"{r[key]:.3f}{'' if r['detected'] else '*'}")
        lines.append(f'| {scenario} | {controller} | {wheel} | ' + ' | '.join(cells) + ' |')
    lines.append('')
    lines.append(f'{key}, m; * = not detected by the diagnosis.')
    return '\n'.join(lines)
