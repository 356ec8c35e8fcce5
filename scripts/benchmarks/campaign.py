"""Part campaign: the fault-campaign engine (fourwia_eval.campaign) on Dask distributed.

The same runs (the first N of the packaged ``smoke`` campaign: j-turn, lane-change and
straight-line with faults, three controllers, 6 s each; N = 24, --quick 12), grouped into
tasks as the campaign groups them, three ways:

1. a plain serial loop in this process over ``worker.run_group`` (the baseline);
2. the campaign's LocalCluster (``engine.make_client``: processes, threads_per_worker=1, the
   workers' profiler off) of 1 worker, tasks submitted and gathered with ``as_completed`` as
   ``engine.run_campaign`` does;
3. the same with 2 worker processes.

Each figure is runs per wall second from the first submission to the last result (cluster
start-up is reported apart: a campaign pays it once). Every process is warmed up first (one
run outside the measured ones, so imports and the first OSQP set-up are not in the figures),
and the cached fault-free reference paths are cleared before each round (every round simulates
the same references once per task). The machine is shared, so
the three are measured in interleaved rounds (2, --quick 1) and each keeps its best round;
the load average is reported beside them. Targets: 1 worker >= 0.9x
the serial loop (engine overhead), 2 workers >= 1.8x 1 worker (scaling on this 2-core machine).
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

from .common import dig, say


def _runs(quick: bool) -> tuple[list[dict], dict]:
    """The measured runs, and a warm-up run outside them (healthy: no shared reference)."""
    from fourwia_eval.campaign.spec import load_campaign

    runs = load_campaign('smoke').runs
    faults = [r for r in runs if r['fault_wheel'] != 'none']
    warm = next(r for r in runs if r['fault_wheel'] == 'none')
    return faults[:12 if quick else 24], warm


def _clear_reference_cache() -> None:
    """Forget the cached fault-free reference paths (each round simulates its own)."""
    from fourwia_eval import closed_loop

    closed_loop._REFERENCE_CACHE.clear()


def _cluster_rate(groups: list, n_runs: int, workers: int, warm: dict) -> dict[str, Any]:
    from dask.distributed import as_completed

    from fourwia_eval.campaign.engine import make_client
    from fourwia_eval.campaign.worker import run_group, run_one

    t0 = time.perf_counter()
    client = make_client(workers)       # the campaign's own LocalCluster
    cluster = client.cluster
    try:
        startup = time.perf_counter() - t0
        client.run(run_one, warm)     # every worker: imports + one run
        client.run(lambda: _clear_reference_cache())
        t1 = time.perf_counter()
        futures = [client.submit(run_group, g, pure=False) for g in groups]
        done = sum(len(_checked(f.result())) for f in as_completed(futures))
        wall = time.perf_counter() - t1
    finally:
        client.close()
        cluster.close()
    assert done == n_runs
    return {'workers': workers, 'startup_s': startup, 'wall_s': wall,
            'runs_per_s': n_runs / wall}


def _checked(out: list[dict]) -> list[dict]:
    bad = [r['row']['error'] for r in out if r['row']['status'] != 'ok']
    if bad:
        raise RuntimeError(bad[0])
    return out


def run(quick: bool, results: dict[str, Any]) -> dict[str, Any]:
    from fourwia_eval.campaign.spec import group_runs
    from fourwia_eval.campaign.worker import run_group, run_one

    runs, warm = _runs(quick)
    groups = group_runs(runs)
    out: dict[str, Any] = {'runs': len(runs), 'tasks': len(groups),
                           'load_avg_start': list(os.getloadavg())}
    say(f'campaign: {len(runs)} smoke runs in {len(groups)} tasks: serial loop, 1 and 2 '
        'Dask workers')
    run_one(warm)                              # warm-up in this process
    for rnd in range(1 if quick else 2):
        _clear_reference_cache()
        t0 = time.perf_counter()
        n = sum(len(_checked(run_group(g))) for g in groups)
        wall = time.perf_counter() - t0
        if 'serial' not in out or wall < out['serial']['wall_s']:
            out['serial'] = {'wall_s': wall, 'runs_per_s': n / wall}
        say(f'   round {rnd + 1}: serial loop {n / wall:.2f} runs/s')
        for w in (1, 2):
            fig = _cluster_rate(groups, len(runs), w, warm)
            key = f'workers_{w}'
            if key not in out or fig['wall_s'] < out[key]['wall_s']:
                out[key] = fig
            say(f'   round {rnd + 1}: {w} worker(s) {fig["runs_per_s"]:.2f} runs/s '
                f'(cluster start {fig["startup_s"]:.1f} s)')
    out['one_worker_over_serial'] = out['workers_1']['runs_per_s'] / out['serial']['runs_per_s']
    out['two_over_one_worker'] = (out['workers_2']['runs_per_s']
                                  / out['workers_1']['runs_per_s'])
    out['load_avg_end'] = list(os.getloadavg())
    return out


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    return {'campaign_serial_runs_per_s': dig(fig, 'serial', 'runs_per_s'),
            'campaign_1_worker_over_serial': dig(fig, 'one_worker_over_serial'),
            'campaign_2_over_1_worker': dig(fig, 'two_over_one_worker')}


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    s, w1, w2 = fig['serial'], fig['workers_1'], fig['workers_2']
    r1, r2 = fig['one_worker_over_serial'], fig['two_over_one_worker']
    nan = math.nan
    return [
        (f'campaign: {fig["runs"]} smoke runs, serial loop / 1 / 2 Dask workers, runs/s',
         f'{s["runs_per_s"]:.2f} / {w1["runs_per_s"]:.2f} / {w2["runs_per_s"]:.2f}',
         f'load {fig.get("load_avg_start", [nan])[0]:.1f} -> '
         f'{fig.get("load_avg_end", [nan])[0]:.1f}', ''),
        ('campaign: 1 Dask worker / serial loop', f'{r1:.2f}x', 'target >= 0.9x',
         'met' if r1 >= 0.9 else '**not met**'),
        ('campaign: 2 workers / 1 worker', f'{r2:.2f}x', 'target >= 1.8x',
         'met' if r2 >= 1.8 else '**not met**'),
        ('campaign: LocalCluster start-up, s (1 / 2 workers)',
         f'{w1["startup_s"]:.1f} / {w2["startup_s"]:.1f}', '', ''),
    ]
