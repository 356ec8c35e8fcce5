#!/usr/bin/env python3
"""Lateral error vs motor-fault severity per controller (closed loop, in-process).

Writes into --out (default out/severity/):
  severity.png          lateral error against each controller's own fault-free path
                        (tracking.lateral_error_max_own_m), one panel per scenario, one line per
                        controller and wheel, hollow markers = fault not detected, dashed 0.2 m
  severity_ftcref.png   the same against the ftc fault-free path (tracking.lateral_error_max_m)
  severity.md, severity.json   the numbers

Usage: python3 scripts/plot_severity.py [--out DIR] [--scenario NAME ...] [--wheel W ...]
           [--controller C ...] [--severity F ...] [--no-path-feedback] [--seed N]
"""

import argparse
import dataclasses
import json
import os
import sys
import time

from _srcpath import add_source_paths

add_source_paths()

from fourwia_eval.plots import plot_severity_sweep  # noqa: E402
from fourwia_eval.sweeps import SEVERITIES, severity_markdown, severity_sweep  # noqa: E402
from fourwia_ftc.config import load_controller_config  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', default=os.path.join('out', 'severity'))
    parser.add_argument('--scenario', action='append', choices=('straight-line', 'j-turn',
                                                                 'lane-change'))
    parser.add_argument('--wheel', action='append', choices=('fl', 'fr', 'rl', 'rr'))
    parser.add_argument('--controller', action='append',
                        choices=('ftc', 'no-reconfig', 'open-loop'))
    parser.add_argument('--severity', action='append', type=float,
                        help='motor gain factor in [0, 1] (default 0.95 ... 0)')
    parser.add_argument('--no-path-feedback', action='store_true',
                        help='controller without the path feedback (path.feedback false)')
    parser.add_argument('--seed', type=int, default=0, help='sensor-noise seed')
    args = parser.parse_args(argv)
    severities = args.severity or SEVERITIES
    if any(not 0.0 <= f <= 1.0 for f in severities):
        print('plot_severity: --severity must be in [0, 1]', file=sys.stderr)
        return 2
    cfg = load_controller_config()
    if args.no_path_feedback:
        cfg = dataclasses.replace(cfg, path_feedback=False)
    t0 = time.perf_counter()

    def progress(row):
        print(f"{row['scenario']} {row['controller']} {row['wheel']} x{row['factor']:g}: "
              f"{row['lateral_error_max_own_m']:.3f} m (ftc path "
              f"{row['lateral_error_max_m']:.3f} m), detected {row['detected']}", flush=True)

    rows = severity_sweep(args.scenario or ('straight-line', 'j-turn'),
                          args.controller or ('ftc', 'no-reconfig', 'open-loop'),
                          args.wheel or ('rr', 'fl'), severities, rng_seed=args.seed,
                          progress=progress, controller_config=cfg)
    os.makedirs(args.out, exist_ok=True)
    files = [plot_severity_sweep(rows, os.path.join(args.out, 'severity.png')),
             plot_severity_sweep(rows, os.path.join(args.out, 'severity_ftcref.png'),
                                 key='lateral_error_max_m')]
    with open(os.path.join(args.out, 'severity.md'), 'w', encoding='utf-8') as f:
        f.write(severity_markdown(rows) + '\n\n' + severity_markdown(rows, 'lateral_error_max_m')
                + '\n')
    with open(os.path.join(args.out, 'severity.json'), 'w', encoding='utf-8') as f:
        json.dump(rows, f, indent=1)
    files += [os.path.join(args.out, n) for n in ('severity.md', 'severity.json')]
    print(f'{len(rows)} runs in {time.perf_counter() - t0:.0f} s; wrote ' + ', '.join(files))
    return 0


if __name__ == '__main__':
    sys.exit(main())
