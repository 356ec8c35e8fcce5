#!/usr/bin/env python3
"""Benchmarks of the fourwia project: the loop, the cores, allocation, the graph, latency, memory.

    source scripts/env.sh
    scripts/bench.py [--quick] [--json FILE] [--only PART ...] [--profile]

Parts (modules of scripts/benchmarks/, each figure beside its baseline from the same run: this
2-core machine is shared; each module's docstring says exactly what it measures):

  inprocess   the in-process closed loop (run_scenario, j-turn at 200 Hz), x real time; share
              of plant / diagnosis / controller / allocation in it; per-update timings
  cores       each core alone: PlantSim and the vehicle integrator x real time, FaultDiagnoser
              per update on recorded samples, the controller replayed (allocation set up once /
              per call / open-loop)
  allocation  ControlAllocator.allocate (OSQP, onboard) against the exact oracle
              fourwia_eval.active_set on the closed-loop problems and 10,000 random ones
  lockstep    the graph in lockstep at 100-1000 Hz with bringup's monitor load, CPU per process,
              graph = in-process check, executor x wire A/B (bringup --executor / --wire),
              split / composed (--process), what truth/plant, controller/status and /clock
              cost per step (streams A/B)
  pingpong    bare rclpy round trip between two processes, per executor
  realtime    the graph on the wall clock at 200 / 500 / 1000 Hz, split and composed, quiet and
              with one extra busy process, each run beside the transport floor of the same
              layout (benchmarks/floor.py): stamp-to-command latency, missed deadlines, rate
              fraction, CPU per step, worst sample age at the controller, stalls
  campaign    the fault-campaign engine: runs/s of a serial loop vs 1 and 2 Dask workers
  (memory and start-up come from the lockstep and realtime runs)

Full run about 15 minutes on an idle machine (the 200 Hz split realtime runs are 60 s each,
floor and graph, quiet and loaded), --quick about 4. Progress goes to stderr, the table
(markdown) to stdout; --json FILE writes every figure, with the headline keys at the top level.
Node processes can be profiled with scripts/bringup.py --profile DIR.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any

from _srcpath import add_source_paths
from benchmarks import (
    allocation,
    campaign,
    common,
    cores,
    inprocess,
    lockstep,
    memory,
    pingpong,
    realtime,
)

PARTS = {'inprocess': inprocess, 'cores': cores, 'allocation': allocation,
         'lockstep': lockstep, 'pingpong': pingpong, 'realtime': realtime, 'campaign': campaign}
"""Part name -> module, in run order (later parts use earlier ones as baselines)."""


def table(res: dict[str, Any]) -> str:
    """The markdown table: machine line, then each part's rows."""
    m = res['machine']
    lines = [f'Machine: {m["cpu"]}, {m["cores"]} cores (nproc), Python {m["python"]}, numpy '
             f'{m["numpy"]}, osqp {m["osqp"]}, {m["rmw"]}, node executor '
             f'{res.get("node_executor")}; load average at start {m["load_avg_start"][0]:.1f},'
             f' at end {m.get("load_avg_end", [math.nan])[0]:.1f}'
             f'{"; --quick" if res["quick"] else ""}', '',
             '| figure | value | baseline (same run) | ratio |', '|---|---|---|---|']
    for key, mod in list(PARTS.items()) + [('memory', memory)]:
        if key not in res:
            continue
        try:
            rows = mod.rows(res[key], res)
        except (KeyError, TypeError, ZeroDivisionError) as err:
            rows = [(f'{key}: table rows failed ({err!r})', '', '', '')]
        lines += [f'| {a} | {b} | {c} | {d} |' for a, b, c, d in rows]
    lines.append(f'| bench wall time, s | {res.get("bench_wall_s", math.nan):.0f} | '
                 'limit 300 (full) | |')
    lines += [f'ERROR: {err}' for err in res.get('errors', [])]
    return '\n'.join(lines)


def headline(res: dict[str, Any]) -> dict[str, Any]:
    """Top-level JSON keys: every part's (nan, null in JSON, when it did not run), then the
    ratios across parts."""
    keys: dict[str, Any] = {}
    for key, mod in list(PARTS.items()) + [('memory', memory)]:
        keys.update(mod.headline(res.get(key, {})))
    keys['realtime_1000hz_latency_p99_over_pingpong_p99'] = (
        keys['realtime_1000hz_latency_p99_ms'] / keys['pingpong_rtt_p99_ms'])
    return keys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench.py', description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='short runs (about 2 minutes)')
    ap.add_argument('--json', metavar='FILE', help='write every figure as JSON here')
    ap.add_argument('--only', nargs='+', default=None, metavar='PART',
                    help=f'run only these parts (default: all): {", ".join(PARTS)} (also '
                    'comma-separated)')
    ap.add_argument('--profile', action='store_true',
                    help='only print a cProfile of the in-process loop (10 s of j-turn)')
    args = ap.parse_args(argv)
    if args.only is not None:
        args.only = [p for arg in args.only for p in arg.split(',') if p]
        unknown = sorted(set(args.only) - set(PARTS))
        if unknown:
            ap.error(f'--only: unknown part(s) {", ".join(unknown)}; choose from '
                     f'{", ".join(PARTS)}')
    add_source_paths(prefer_source=True)
    if args.profile:
        inprocess.profile(10.0, 40)
        return 0
    from benchmarks.graph import default_executor

    t_start = time.monotonic()
    res: dict[str, Any] = {'quick': args.quick, 'machine': common.machine(), 'errors': [],
                           'node_executor': default_executor()}
    for key, mod in PARTS.items():
        if args.only is not None and key not in args.only:
            continue
        t0 = time.monotonic()
        try:
            res[key] = mod.run(args.quick, res)
        except Exception as err:  # noqa: BLE001  (one part failing must not hide the others)
            import traceback

            traceback.print_exc()
            res['errors'].append(f'{key}: {err!r}')
        common.say(f'   ({key}: {time.monotonic() - t0:.1f} s)')
    res['memory'] = memory.collect(res)
    res['machine']['load_avg_end'] = list(os.getloadavg())
    res['bench_wall_s'] = time.monotonic() - t_start
    res.update(headline(res))
    print(table(res))
    if args.json:
        Path(args.json).write_text(json.dumps(common.finite_json(res), indent=2) + '\n')
        common.say(f'JSON written to {args.json}')
    common.say(f'done in {res["bench_wall_s"]:.0f} s')
    return 1 if res['errors'] else 0


if __name__ == '__main__':
    sys.exit(main())
