"""Part lockstep: the graph in lockstep with scripts/bringup.py's monitor load, x real time.

At 100, 200, 500 and 1000 Hz (1 s simulated with --quick, else 3 s; at 200 Hz as long as the
inprocess part's run, whose summary it is compared with: detections, tracking figures), beside
the in-process loop; CPU per step of each process. Then A/B at 200 Hz, interleaved rounds: the
nodes' executor (single / events) x wire format (rclpy / cdr), chosen by bringup's
``--executor`` / ``--wire`` options; the process layout (split / composed, ``--process``); and
what the streams beside the loop cost per step (no monitor, so the plant's truth can be off):
every stream / ``truth/plant`` off (plant ``publish_truth:=false``) / ``controller/status``
for every 10th cycle (controller ``status_every:=10``) / ``/clock`` every 10th step (plant
``clock_every:=10``) / all three.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

from . import inprocess
from .common import dig, say
from .graph import default_executor, run_graph

RATES = (100, 200, 500, 1000)
AB_COMBOS = (('single', 'rclpy'), ('events', 'rclpy'), ('single', 'cdr'), ('events', 'cdr'))
PROCESSES = ('split', 'composed')
STREAM_AB = {
    'all': {},
    'no_truth': {'plant_node': {'publish_truth': False}},
    'status_every_10': {'controller_node': {'status_every': 10}},
    'clock_every_10': {'plant_node': {'clock_every': 10}},
    'lean': {'plant_node': {'publish_truth': False, 'clock_every': 10},
             'controller_node': {'status_every': 10}},
}
"""Variant -> extra node parameters of the streams A/B."""
_KEEP = ('rate_hz', 'duration_s', 'executor', 'wire', 'wall_s', 'ready_s', 'realtime_factor',
         'cpu_us_per_step', 'cpu_share_of_wall', 'vmrss_max_kb', 'warnings', 'exit_codes',
         'tracebacks', 'messages', 'monitor_lost')


def _entry(g: dict[str, Any]) -> dict[str, Any]:
    return {k: g[k] for k in _KEEP if k in g}


def equivalence(graph: dict[str, Any], inproc: dict[str, Any]) -> dict[str, Any]:
    """Graph run's summary against the in-process one: detections and tracking figures."""
    def det(summary):
        return [(d['wheel'], round(d['time_s'], 6)) for d in summary['diagnosis']['detected']]

    diffs = {k: abs(v - inproc['tracking'][k]) for k, v in graph['tracking'].items()
             if isinstance(v, float) and isinstance(inproc['tracking'].get(k), float)}
    k_g = graph['diagnosis']['final']['k_hat']
    k_i = inproc['diagnosis']['final']['k_hat']
    out = {'detected_graph': det(graph), 'detected_inprocess': det(inproc),
           'same_detections': det(graph) == det(inproc),
           'tracking_max_abs_diff': max(diffs.values()) if diffs else math.nan,
           'tracking_diffs': diffs,
           'final_k_hat_max_abs_diff': max(abs(a - b) for a, b in zip(k_g, k_i)),
           'lateral_error_max_m': graph['tracking'].get('lateral_error_max_m')}
    out['equivalent'] = bool(out['same_detections'] and out['tracking_max_abs_diff'] < 1e-6)
    return out


def _medians(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Median figures of repeated runs of one variant (x real time, CPU per step per process
    and in all), with the runs."""
    return {'realtime_factor': [e['realtime_factor'] for e in runs],
            'realtime_factor_median': statistics.median(e['realtime_factor'] for e in runs),
            'cpu_us_per_step_median': {
                name: statistics.median(e['cpu_us_per_step'][name] for e in runs)
                for name in runs[0]['cpu_us_per_step']},
            'cpu_us_per_step_total_median': statistics.median(
                sum(e['cpu_us_per_step'].values()) for e in runs),
            'runs': runs}


def run(quick: bool, results: dict[str, Any]) -> dict[str, Any]:
    short = 1.0 if quick else 3.0
    reference = results.get('inprocess')
    ref_duration = reference['duration_s'] if reference else inprocess.duration(quick)
    kind = default_executor()
    out: dict[str, Any] = {'duration_s': short, 'executor': kind, 'rates': {},
                           'source': 'bench harness: bringup node command lines + bringup.Monitor'
                           ' subscriptions in this process (the load of scripts/bringup.py)'}
    for rate in RATES:
        dur = ref_duration if rate == 200 else short
        say(f'lockstep: {rate} Hz, {dur:g} s simulated ({kind} executor)')
        g = run_graph(rate, 'lockstep', dur, listen=False, monitor=True)
        entry = _entry(g)
        if rate == 200 and reference is not None:
            entry['equivalence'] = eq = equivalence(g['summary'], reference['summary'])
            say(f'   equivalence with in-process: detections {eq["detected_graph"]} vs '
                f'{eq["detected_inprocess"]}, tracking max diff {eq["tracking_max_abs_diff"]:.1e}')
        out['rates'][str(rate)] = entry
        cpu = ', '.join(f'{k} {v:.0f}' for k, v in g['cpu_us_per_step'].items())
        say(f'   {g["realtime_factor"]:.2f}x real time, ready in {g["ready_s"]:.1f} s; CPU us '
            f'per step: {cpu}')
    rounds = 1 if quick else 2
    ab: dict[str, list] = {f'{e}+{w}': [] for e, w in AB_COMBOS}
    for r in range(rounds):
        for (ex, wire), key in zip(AB_COMBOS, ab):
            say(f'lockstep: A/B round {r + 1}, 200 Hz {short:g} s, {key}')
            g = run_graph(200, 'lockstep', short, listen=False, monitor=True, executor=ex,
                          wire=wire)
            ab[key].append(_entry(g))
            say(f'   {g["realtime_factor"]:.2f}x real time, CPU us/step '
                f'{sum(g["cpu_us_per_step"].values()):.0f}')
    for r in range(rounds):
        for proc in PROCESSES:
            say(f'lockstep: process round {r + 1}, 200 Hz {short:g} s, {proc}')
            g = run_graph(200, 'lockstep', short, listen=False, monitor=True, process=proc)
            out.setdefault('process_200hz', {}).setdefault(proc, []).append(_entry(g))
            say(f'   {g["realtime_factor"]:.2f}x real time, CPU us/step '
                f'{sum(g["cpu_us_per_step"].values()):.0f}')
    out['process_200hz'] = {k: _medians(v) for k, v in out['process_200hz'].items()}
    streams: dict[str, list] = {k: [] for k in STREAM_AB}
    for r in range(rounds):
        for key, extra in STREAM_AB.items():
            say(f'lockstep: streams round {r + 1}, 200 Hz {short:g} s, {key}')
            g = run_graph(200, 'lockstep', short, listen=False, node_extra=extra)
            streams[key].append(_entry(g))
            say(f'   {g["realtime_factor"]:.2f}x real time, CPU us/step '
                f'{sum(g["cpu_us_per_step"].values()):.0f}')
    out['streams_200hz'] = {k: _medians(v) for k, v in streams.items()}
    out['ab_200hz'] = {k: _medians(v) for k, v in ab.items()}
    return out


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {f'lockstep_realtime_factor_{rate}hz':
                           dig(fig, 'rates', str(rate), 'realtime_factor') for rate in RATES}
    out['lockstep_200hz_equivalent_to_inprocess'] = dig(fig, 'rates', '200', 'equivalence',
                                                        'equivalent', default=None)
    for key, val in fig.get('ab_200hz', {}).items():
        out[f'lockstep_realtime_factor_200hz_{key.replace("+", "_")}'] = val[
            'realtime_factor_median']
    for proc in PROCESSES:
        out[f'lockstep_realtime_factor_200hz_{proc}'] = dig(
            fig, 'process_200hz', proc, 'realtime_factor_median')
    for key in STREAM_AB:
        out[f'lockstep_200hz_cpu_us_per_step_{key}'] = dig(
            fig, 'streams_200hz', key, 'cpu_us_per_step_total_median')
    return out


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    rf_in = dig(results, 'inprocess', 'inprocess_realtime_factor')
    out = []
    for rate, e in fig.get('rates', {}).items():
        out.append((f'graph lockstep {rate} Hz ({e["duration_s"]:g} s), x real time',
                    f'{e["realtime_factor"]:.2f}x', f'in-process {rf_in:.1f}x',
                    f'{e["realtime_factor"] / rf_in:.3f}'))
        cpu = e.get('cpu_us_per_step', {})
        if cpu and rate == '200':
            out.append(('  CPU per step at 200 Hz, us: ' + ' / '.join(cpu),
                        ' / '.join(f'{v:.0f}' for v in cpu.values()),
                        f'total {sum(cpu.values()):.0f}', ''))
        if e.get('monitor_lost'):
            out.append((f'  lockstep {rate} Hz: messages the monitor did not get',
                        str(e['monitor_lost']), '', ''))
        eq = e.get('equivalence')
        if eq:
            out.append(('  lockstep 200 Hz = in-process: detections; max tracking difference',
                        f'{eq["detected_graph"]}; {eq["tracking_max_abs_diff"]:.1e}',
                        f'in-process {eq["detected_inprocess"]}',
                        'equal' if eq['equivalent'] else 'DIFFERENT'))
    for proc, v in fig.get('process_200hz', {}).items():
        out.append((f'  lockstep 200 Hz {proc} (bringup --process, monitor as bringup), x real '
                    f'time (median of {len(v["runs"])}); CPU us/step all processes',
                    f'{v["realtime_factor_median"]:.2f}x; {v["cpu_us_per_step_total_median"]:.0f}',
                    'target composed >= 5x, split >= 3x', ''))
    streams = fig.get('streams_200hz', {})
    if streams:
        base = streams['all']['cpu_us_per_step_total_median']
        for k, v in streams.items():
            tot = v['cpu_us_per_step_total_median']
            out.append((f'  streams A/B lockstep 200 Hz, no monitor, {k}: CPU us/step '
                        f'(median of {len(v["runs"])}); x real time',
                        f'{tot:.0f}; {v["realtime_factor_median"]:.2f}x', f'all {base:.0f}',
                        f'{tot - base:+.0f} us'))
    ab = fig.get('ab_200hz', {})
    if ab:
        base_k, base_v = next(iter(ab.items()))
        b_rf, b_cpu = base_v['realtime_factor_median'], base_v['cpu_us_per_step_total_median']
        for k, v in ab.items():
            cpu = v['cpu_us_per_step_median']
            rf, tot = v['realtime_factor_median'], v['cpu_us_per_step_total_median']
            out.append((f'  A/B lockstep 200 Hz, {k}: x real time (median of '
                        f'{len(v["realtime_factor"])}); CPU us/step plant / diagnosis / '
                        'controller / monitor',
                        f'{rf:.2f}x; ' + ' / '.join(f'{x:.0f}' for x in cpu.values()),
                        f'{base_k} {b_rf:.2f}x; {b_cpu:.0f} total',
                        f'{rf / b_rf:.2f}x; {tot / b_cpu:.2f}'))
            lost = [r.get('monitor_lost') for r in v['runs'] if r.get('monitor_lost')]
            if lost:
                out.append((f'    {k}: messages the monitor did not get', str(lost), '', ''))
    return out
