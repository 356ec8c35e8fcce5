"""What a Dask worker runs: one group of campaign runs in-process, each scored into a store row.

``run_group`` is the task function (importable by every worker: a module, not a script). It
never raises for a run: a run that raises is returned as a row with ``status = 'failed'`` and the
error text, so nothing is silently dropped. The row's columns are :data:`ROW_COLUMNS`; the
summary-derived ones come from :func:`row_from_summary`, the function the reproduction test
applies to ``scripts/simulate.py``'s summary for the same arguments.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import time
import traceback
from typing import Any

from fourwia_model import WHEELS

from . import traces
from .spec import fault_factor, fault_strings, simulate_args

WHEEL_COLUMNS = tuple(f'{what}_{w}' for what in ('flag_time_s', 'k_hat_at_flag', 'k_hat_final')
                      for w in WHEELS)
ROW_COLUMNS = (
    # inputs
    'key', 'campaign', 'block', 'scenario', 'controller', 'fault', 'fault_wheel', 'severity',
    'fault_factor', 'onset_s', 'mu', 'speed_scale', 'tire_mismatch', 'seed', 'duration_s',
    'simulate_args', 'code_version',
    # outcome
    'status', 'error', 'detected_wheel', 'detected_time_s', 'detection_delay_s', 'isolation',
    'false_alarms', 'first_false_alarm_s', *WHEEL_COLUMNS,
    'lateral_error_max_m', 'lateral_error_final_m', 'lateral_offset_final_m',
    'lateral_error_max_own_m', 'vx_rms_error_mps', 'yaw_rate_rms_error_radps',
    'mu_hat_final', 'fallbacks',
    # bookkeeping
    'wall_time_s', 'realtime_factor', 'worker', 'finished_at')
"""Columns of the store's ``runs`` table, in order."""


_VERSION: str | None = None


def code_version() -> str:
    """``git describe --always --dirty`` of the source tree this module runs from, else the
    package version (cached per process: a worker records the code it really ran)."""
    global _VERSION
    if _VERSION is not None:
        return _VERSION
    _VERSION = _describe()
    return _VERSION


def _describe() -> str:
    here = os.path.dirname(os.path.realpath(__file__))
    try:
        out = subprocess.run(['git', 'describe', '--always', '--dirty', '--tags'], cwd=here,
                             capture_output=True, text=True, timeout=10, check=True)
        if out.stdout.strip():
            return 'git ' + out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        from importlib.metadata import version
        return 'fourwia_eval ' + version('fourwia_eval')
    except Exception:  # noqa: BLE001
        return 'unknown'


def _num(x: Any) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def input_columns(run: dict, campaign: str = '', code_version: str = '') -> dict:
    """The row's input columns for a run dict of :mod:`.spec`."""
    return {
        'key': run['key'], 'campaign': campaign, 'block': run.get('block', ''),
        'scenario': run['scenario'], 'controller': run['controller'],
        'fault': ';'.join(fault_strings(run)), 'fault_wheel': run['fault_wheel'],
        'severity': run['severity'], 'fault_factor': fault_factor(run),
        'onset_s': run['onset_s'], 'mu': run['mu'], 'speed_scale': run['speed_scale'],
        'tire_mismatch': run['tire_mismatch'], 'seed': run['seed'],
        'duration_s': run['duration_s'], 'simulate_args': simulate_args(run),
        'code_version': code_version,
    }


def row_from_summary(run: dict, summary: dict) -> dict:
    """The outcome columns a run's summary gives (scripts/simulate.py's summary = the same).

    detected_wheel / detected_time_s: the first wheel flagged (whatever the truth) and when;
    isolation: 'correct' (first flag on the faulty wheel after onset), 'wrong' (another wheel
    first), 'early' (a flag before the onset), 'missed' (none), for healthy runs 'none' or
    'false_alarm'. false_alarms counts flags raised on a healthy wheel (summary's
    ``diagnosis.false_alarms``).
    """
    diag = summary['diagnosis']
    flags = [(e['time_s'], e['wheel'], e.get('k_hat')) for e in diag['detected']]
    flags += [(e['time_s'], e['wheel'], None) for e in diag['false_alarms']]
    flags.sort(key=lambda f: f[0])
    out: dict[str, Any] = {}
    first_per_wheel: dict[str, tuple] = {}
    for f in flags:
        first_per_wheel.setdefault(f[1], f)
    final_k = diag['final']['k_hat']
    for i, w in enumerate(WHEELS):
        f = first_per_wheel.get(w)
        out[f'flag_time_s_{w}'] = None if f is None else float(f[0])
        out[f'k_hat_at_flag_{w}'] = None if f is None else _num(f[2])
        out[f'k_hat_final_{w}'] = _num(final_k[i])
    first = flags[0] if flags else None
    out['detected_wheel'] = first[1] if first else None
    out['detected_time_s'] = float(first[0]) if first else None
    healthy = run['fault_wheel'] == 'none'
    if healthy:
        out['isolation'] = 'false_alarm' if first else 'none'
        out['detection_delay_s'] = None
    elif first is None:
        out['isolation'] = 'missed'
        out['detection_delay_s'] = None
    elif first[0] < run['onset_s']:
        out['isolation'] = 'early'
        out['detection_delay_s'] = None
    else:
        out['isolation'] = 'correct' if first[1] == run['fault_wheel'] else 'wrong'
        out['detection_delay_s'] = float(first[0] - run['onset_s'])
    out['false_alarms'] = len(diag['false_alarms'])
    out['first_false_alarm_s'] = (min(e['time_s'] for e in diag['false_alarms'])
                                  if diag['false_alarms'] else None)
    tr = summary['tracking']
    for k in ('lateral_error_max_m', 'lateral_error_final_m', 'lateral_offset_final_m',
              'vx_rms_error_mps', 'yaw_rate_rms_error_radps'):
        out[k] = _num(tr.get(k))
    out['lateral_error_max_own_m'] = _num(tr.get('lateral_error_max_own_m'))
    mu_hat = diag['final'].get('mu_hat') or []
    out['mu_hat_final'] = _num(sum(mu_hat) / len(mu_hat)) if mu_hat else None
    out['fallbacks'] = summary.get('performance', {}).get('fallbacks')
    return out


def _kwargs(run: dict) -> dict:
    kw: dict[str, Any] = {'rng_seed': run['seed']}
    if run['speed_scale'] != 1.0:
        kw['speed_scale'] = run['speed_scale']
    if run['tire_mismatch'] != 'none':
        kw['plant_tire'] = run['tire_mismatch']
    return kw


def simulate(run: dict) -> tuple[dict, dict]:
    """Run one campaign run in-process: run_scenario as scripts/simulate.py calls it."""
    from fourwia_eval.closed_loop import run_scenario

    return run_scenario(run['scenario'], run['controller'], fault_strings(run), None,
                        run['duration_s'], run['mu'], **_kwargs(run))


def run_one(run: dict, campaign: str = '', with_traces: bool = True) -> dict:
    """One run -> {'row': dict, 'blocks': [...], 'crossings': [...]} (never raises); the
    row's code_version is this process's."""
    row = input_columns(run, campaign, code_version())
    row['worker'] = f'{socket.gethostname()}:{os.getpid()}'
    t0 = time.perf_counter()
    blocks: list = []
    crossings: list = []
    try:
        log, summary = simulate(run)
        row.update(row_from_summary(run, summary))
        row['mu'] = summary['mu']
        row['duration_s'] = summary['duration_s']
        row['realtime_factor'] = _num(summary['performance'].get('realtime_factor'))
        row['status'] = 'ok'
        row['error'] = None
        if with_traces and 'decision_ratio' in log:
            from fourwia_diagnosis.config import load_diagnosis_config
            d0 = load_diagnosis_config().d0_n
            wheel = None if run['fault_wheel'] == 'none' else WHEELS.index(run['fault_wheel'])
            dt = summary['performance'].get('control_dt_s', 0.005)
            blocks, crossings = traces.fit_statistics(
                log['t_s'], log['decision_ratio'], log['excited'], d0, dt, wheel,
                run['onset_s'])
    except Exception as err:  # noqa: BLE001 - every failure is recorded, never dropped
        row['status'] = 'failed'
        tb = traceback.format_exc(limit=6)
        row['error'] = f'{type(err).__name__}: {err}\n{tb}'[-4000:]
    row['wall_time_s'] = time.perf_counter() - t0
    row['finished_at'] = time.time()
    return {'row': row, 'blocks': blocks, 'crossings': crossings}


def run_group(runs: list[dict], campaign: str = '') -> list[dict]:
    """The Dask task: the runs of one group, in order (see spec.group_runs)."""
    return [run_one(r, campaign) for r in runs]
