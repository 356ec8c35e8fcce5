"""Part realtime: the graph on the wall clock, each run beside the transport floor of the same run.

Runs (j-turn; 60 s for the 200 Hz split runs, 20 s for the others; 5 s each with --quick),
each first as the floor (benchmarks.floor: three minimal nodes, same messages, same executor,
same process layout), then as the graph:

  200 Hz split; 200 Hz split with one extra busy-loop process; 200 Hz composed;
  500 Hz split; 500 Hz composed; 1000 Hz composed
  (full runs also: 1000 Hz composed on the other executor, 10 s)

For every sample, its header stamp (the plant's wall clock when it was sent) to the time the
probe (this process) receives the command that answers it: p50 / p99 / max; missed deadlines
(no command received before the next sample's stamp); the rate fraction (samples per wall
second / nominal rate: a plant that runs late misses nothing but publishes fewer samples); CPU
per step of the node processes (the probe not counted); the worst sample age at the controller
(its own deadline report, fourwia_ros.timing). Each run records the load average before and
after it.
"""

from __future__ import annotations

import math
from typing import Any

from .common import dig, say
from .graph import default_executor, run_graph

RATES = (200, 500, 1000)
CONFIGS = (  # (key, rate, process, loaded)
    ('200hz_split', 200, 'split', False),
    ('200hz_split_loaded', 200, 'split', True),
    ('200hz_composed', 200, 'composed', False),
    ('500hz_split', 500, 'split', False),
    ('500hz_composed', 500, 'composed', False),
    ('1000hz_composed', 1000, 'composed', False),
)
OLD_KEYS = {200: '200hz_split', 500: '500hz_composed', 1000: '1000hz_composed'}
"""The config behind the earlier runs' keys realtime_<rate>hz_latency_*."""


def _duration(key: str, quick: bool) -> float:
    if quick:
        return 5.0
    return 60.0 if key.startswith('200hz_split') else 20.0


def _figures(g: dict[str, Any]) -> dict[str, Any]:
    keep = ('rate_hz', 'duration_s', 'executor', 'process', 'loaded', 'floor', 'samples',
            'commands', 'latency_ms', 'missed', 'missed_no_command', 'missed_fraction',
            'rate_fraction', 'sample_period_ms', 'realtime_factor', 'cpu_us_per_step',
            'load_avg_start', 'load_avg_end', 'node_timing', 'warnings', 'exit_codes',
            'tracebacks', 'stopped_at_wall_cap', 'wall_s', 'vmrss_max_kb', 'ready_s')
    out = {k: g[k] for k in keep if k in g}
    cpu = {k: v for k, v in g.get('cpu_us_per_step', {}).items() if not k.startswith('bench')}
    out['cpu_us_per_step_nodes'] = sum(cpu.values())
    ctrl = dig(g, 'node_timing', 'controller_node', 'input_age_worst_s')
    out['worst_age_ms'] = ctrl * 1e3 if isinstance(ctrl, (int, float)) else math.nan
    return out


def run(quick: bool, results: dict[str, Any]) -> dict[str, Any]:
    kind = default_executor()
    out: dict[str, Any] = {'executor': kind, 'graph': {}, 'floor': {}, 'other_executor': {}}
    for key, rate, process, loaded in CONFIGS:
        dur = _duration(key, quick)
        for side in ('floor', 'graph'):
            say(f'realtime: {side} {key}, {dur:g} s ({kind} executor)')
            g = _figures(run_graph(rate, 'realtime', dur, listen=True, executor=kind,
                                   process=process, loaded=loaded, floor=side == 'floor'))
            out[side][key] = g
            lat = g['latency_ms']
            say(f'   latency p50 {lat["p50"]:.3f} ms, p99 {lat["p99"]:.3f} ms, max '
                f'{lat["max"]:.2f} ms; missed {g["missed"]} of {g["samples"]}; rate fraction '
                f'{g["rate_fraction"]:.4f}; CPU {g["cpu_us_per_step_nodes"]:.0f} us/step; '
                f'load {g["load_avg_start"][0]:.1f}')
    if not quick:
        other = 'events' if kind == 'single' else 'single'
        say(f'realtime: graph 1000hz_composed, 10 s ({other} executor)')
        out['other_executor']['1000hz_composed'] = _figures(run_graph(
            1000, 'realtime', 10.0, listen=True, executor=other, process='composed'))
    return out


def _split_key(key: str) -> tuple[str, str, str]:
    """'200hz_split_loaded' -> ('200hz', 'split', '_loaded')."""
    parts = key.split('_')
    return parts[0], parts[1], ''.join('_' + p for p in parts[2:])


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for rate in RATES:     # the keys of earlier runs (the same configs as before: see OLD_KEYS)
        base = ('graph', OLD_KEYS[rate])
        out[f'realtime_{rate}hz_latency_p50_ms'] = dig(fig, *base, 'latency_ms', 'p50')
        out[f'realtime_{rate}hz_latency_p99_ms'] = dig(fig, *base, 'latency_ms', 'p99')
        out[f'realtime_{rate}hz_latency_max_ms'] = dig(fig, *base, 'latency_ms', 'max')
        out[f'realtime_{rate}hz_missed_fraction'] = dig(fig, *base, 'missed_fraction')
    for key, _, _, _ in CONFIGS:
        rate, proc, tail = _split_key(key)
        g, f = ('graph', key), ('floor', key)
        out[f'realtime_{rate}_{proc}{tail}_p99_ms'] = dig(fig, *g, 'latency_ms', 'p99')
        out[f'realtime_{rate}_{proc}{tail}_missed_fraction'] = dig(fig, *g, 'missed_fraction')
        out[f'realtime_{rate}_{proc}{tail}_rate_fraction'] = dig(fig, *g, 'rate_fraction')
        out[f'realtime_{rate}_{proc}{tail}_worst_age_ms'] = dig(fig, *g, 'worst_age_ms')
        out[f'floor_{proc}_{rate}{tail}_p99_ms'] = dig(fig, *f, 'latency_ms', 'p99')
        out[f'floor_{proc}_{rate}{tail}_missed_fraction'] = dig(fig, *f, 'missed_fraction')
        out[f'floor_{proc}_{rate}{tail}_rate_fraction'] = dig(fig, *f, 'rate_fraction')
    out['cpu_us_per_step_graph'] = dig(fig, 'graph', '200hz_split', 'cpu_us_per_step_nodes')
    out['cpu_us_per_step_floor'] = dig(fig, 'floor', '200hz_split', 'cpu_us_per_step_nodes')
    for key, g in fig.get('other_executor', {}).items():
        rate, proc, tail = _split_key(key)
        out[f'realtime_{rate}_{proc}{tail}_{g["executor"]}_p99_ms'] = g['latency_ms']['p99']
        out[f'realtime_{rate}_{proc}{tail}_{g["executor"]}_missed_fraction'] = \
            g['missed_fraction']
    return out


def _ratio(a: float, b: float) -> str:
    try:
        return f'{a / b:.2f}'
    except (TypeError, ZeroDivisionError):
        return ''


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    nan = math.nan

    def f3(d: dict, fmt: str = '.2f') -> str:
        return ' / '.join(format(d.get(k, nan), fmt) for k in ('p50', 'p99', 'max'))

    out = []
    for key, g in fig.get('graph', {}).items():
        f = fig.get('floor', {}).get(key, {})
        lat, flat = g['latency_ms'], f.get('latency_ms', {})
        load = f'load {g["load_avg_start"][0]:.1f}-{g.get("load_avg_end", [nan])[0]:.1f}'
        out.append((f'realtime {key} ({g["duration_s"]:g} s, {g["executor"]}, {load}): stamp '
                    'to command p50 / p99 / max, ms', f3(lat), f'floor {f3(flat)}',
                    ' / '.join(_ratio(lat[q], flat.get(q, nan)) for q in ('p50', 'p99', 'max'))))
        out.append((f'  {key}: missed deadlines; rate fraction',
                    f'{g["missed"]} of {g["samples"]} ({100 * g["missed_fraction"]:.2f} %); '
                    f'{g["rate_fraction"]:.4f}',
                    f'floor {f.get("missed", nan)} of {f.get("samples", nan)} '
                    f'({100 * f.get("missed_fraction", nan):.2f} %); '
                    f'{f.get("rate_fraction", nan):.4f}',
                    _ratio(g['missed_fraction'], f.get('missed_fraction', nan))))
        out.append((f'  {key}: CPU per step of the nodes, us; worst sample age at the '
                    'controller, ms', f'{g["cpu_us_per_step_nodes"]:.0f}; '
                    f'{g["worst_age_ms"]:.1f}',
                    f'floor {f.get("cpu_us_per_step_nodes", nan):.0f}',
                    _ratio(g['cpu_us_per_step_nodes'], f.get('cpu_us_per_step_nodes', nan))))
        stalls = {n: (t.get('stalls'), t.get('period_worst_s'), t.get('gc_collections'))
                  for n, t in g.get('node_timing', {}).items()}
        if stalls:
            out.append((f'  {key}: per node stalls (> 3 periods), worst period s, GC runs',
                        '; '.join(f'{n} {s} / {w:.4f} / {c}' for n, (s, w, c) in stalls.items()
                                  if w is not None), '', ''))
    for key, g in fig.get('other_executor', {}).items():
        lat = g['latency_ms']
        out.append((f'realtime {key} ({g["executor"]} executor, {g["duration_s"]:g} s): p50 / '
                    'p99 / max, ms; missed; rate fraction',
                    f'{f3(lat)}; {100 * g["missed_fraction"]:.2f} %; {g["rate_fraction"]:.4f}',
                    '', ''))
    return out
