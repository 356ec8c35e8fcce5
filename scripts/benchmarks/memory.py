"""Part memory (derived, no runs of its own): resident memory and start-up of the graph runs.

Resident memory (VmRSS, max over the lockstep runs at each rate and the realtime graph runs) of
each node process, beside the bare rclpy ping-pong child (part pingpong); start-up of the graph to
ready (processes started to every endpoint matched), median and max over those runs.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

from .common import dig


def collect(results: dict[str, Any]) -> dict[str, Any]:
    """Memory and start-up figures from the graph runs in results (lockstep, realtime)."""
    graphs = list(dig(results, 'realtime', 'graph', default={}).values())
    graphs += list(dig(results, 'realtime', 'other_executor', default={}).values())
    graphs += list(dig(results, 'lockstep', 'rates', default={}).values())
    mem: dict[str, Any] = {'vmrss_max_kb': {}, 'ready_s': []}
    for g in graphs:
        for name, kb in g.get('vmrss_max_kb', {}).items():
            mem['vmrss_max_kb'][name] = max(mem['vmrss_max_kb'].get(name, 0), kb)
        if 'ready_s' in g:
            mem['ready_s'].append(g['ready_s'])
    mem['bare_rclpy_kb'] = dig(results, 'pingpong', 'rss_bare_rclpy_kb')
    return mem


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    ready = fig.get('ready_s', [])
    return {'graph_ready_s_median': statistics.median(ready) if ready else math.nan,
            'vmrss_mb': {k: v / 1024 for k, v in fig.get('vmrss_max_kb', {}).items()}}


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    bare = fig.get('bare_rclpy_kb', math.nan)
    out = [(f'VmRSS {name}, MB (max over graph runs)', f'{kb / 1024:.1f}',
            f'bare rclpy process {bare / 1024:.1f}', f'{kb / bare:.2f}')
           for name, kb in fig['vmrss_max_kb'].items()]
    ready = fig['ready_s']
    if ready:
        out.append(('graph start-up to ready (processes started to all endpoints matched), s: '
                    'median / max', f'{statistics.median(ready):.2f} / {max(ready):.2f}',
                    f'{len(ready)} starts', ''))
    return out
