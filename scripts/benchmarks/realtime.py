"""Part realtime: the graph on the wall clock at 200, 500 and 1000 Hz (30 s each; 5 s --quick).

For every sample, its header stamp (the plant's wall clock when it was sent) to the time this
process receives the command that answers it: p50 / p99 / max; missed deadlines (no command
received before the next sample's stamp); CPU per period. Then 1000 Hz (the target rate) with
the other executor (bringup ``--executor``). The latencies are set beside the bare rclpy
ping-pong round trip of the same executor (part pingpong), when it ran.
"""

from __future__ import annotations

import math
from typing import Any

from .common import dig, say
from .graph import default_executor, run_graph

RATES = (200, 500, 1000)


def run(quick: bool, results: dict[str, Any]) -> dict[str, Any]:
    duration = 5.0 if quick else 30.0
    kind = default_executor()
    other = 'events' if kind == 'single' else 'single'
    out: dict[str, Any] = {'duration_s': duration, 'executor': kind, 'rates': {},
                           'other_executor': {}}
    runs = [(rate, kind, duration) for rate in RATES]
    runs.append((1000, other, 5.0 if quick else 10.0))
    for rate, ex, dur in runs:
        say(f'realtime: {rate} Hz for {dur:g} s ({ex} executor)')
        g = run_graph(rate, 'realtime', dur, listen=True, executor=ex)
        (out['rates'] if ex == kind else out['other_executor'])[str(rate)] = g
        lat = g['latency_ms']
        say(f'   latency p50 {lat["p50"]:.3f} ms, p99 {lat["p99"]:.3f} ms, max '
            f'{lat["max"]:.2f} ms; missed {g["missed"]} of {g["samples"]}')
    return out


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for rate in RATES:
        base = ('rates', str(rate))
        out[f'realtime_{rate}hz_latency_p50_ms'] = dig(fig, *base, 'latency_ms', 'p50')
        out[f'realtime_{rate}hz_latency_p99_ms'] = dig(fig, *base, 'latency_ms', 'p99')
        out[f'realtime_{rate}hz_latency_max_ms'] = dig(fig, *base, 'latency_ms', 'max')
        out[f'realtime_{rate}hz_missed_fraction'] = dig(fig, *base, 'missed_fraction')
    for rate, g in fig.get('other_executor', {}).items():
        ex = g['executor']
        out[f'realtime_{rate}hz_{ex}_latency_p99_ms'] = g['latency_ms']['p99']
        out[f'realtime_{rate}hz_{ex}_missed_fraction'] = g['missed_fraction']
    return out


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    nan = math.nan
    cores = results['machine']['cores']
    by_ex = dig(results, 'pingpong', 'by_executor', default={})

    def f3(d: dict, fmt: str = '.3f') -> str:
        return ' / '.join(format(d.get(k, nan), fmt) for k in ('p50', 'p99', 'max'))

    out = []
    graphs = list(fig.get('rates', {}).items()) + list(fig.get('other_executor', {}).items())
    for rate, g in graphs:
        lat, ex = g['latency_ms'], g['executor']
        base = dig(by_ex, ex, 'rtt_ms', default={})
        out.append((f'realtime {rate} Hz ({g["duration_s"]:g} s, {ex} executor): sample stamp '
                    'to command received p50 / p99 / max, ms', f3(lat),
                    f'ping-pong RTT ({ex}) {f3(base)}' if base else '',
                    ' / '.join(f'{lat[q] / base.get(q, nan):.2f}' for q in ('p50', 'p99', 'max'))
                    if base else ''))
        cpu = g.get('cpu_us_per_step', {})
        if cpu:
            period_us = 1e6 / float(rate)
            out.append((f'realtime {rate} Hz ({ex}): CPU per period, us: ' + ' / '.join(cpu),
                        ' / '.join(f'{v:.0f}' for v in cpu.values()),
                        f'period {period_us:.0f} us x {cores} cores',
                        f'{sum(cpu.values()) / (period_us * cores):.2f} of the machine'))
        out.append((f'realtime {rate} Hz ({ex}) missed deadlines (no command before the next '
                    'sample)', f'{g["missed"]} of {g["samples"]} '
                    f'({100 * g["missed_fraction"]:.2f} %)', 'target 0.1 %',
                    f'{g["missed_fraction"] / 0.001:.1f}'))
        out.append((f'realtime {rate} Hz ({ex}): sample period p50 / p99 / max, ms; sim s per '
                    'wall s', f'{f3(g["sample_period_ms"], ".2f")}; {g["realtime_factor"]:.2f}',
                    f'nominal {g["sample_period_ms"]["nominal"]:.2f}', ''))
    return out
