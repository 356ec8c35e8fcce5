#!/usr/bin/env python3
"""Run the diagnosis robustness grids in-process and write markdown tables and PNG plots.

    scripts/robustness.py [--grid mismatch|healthy|two-fault|sensor|friction|all] [--out DIR]
        [--quick]

Grids (fourwia_eval.robustness): the plant's tire B, C, D scaled in [0.8, 1.2] against the
paper's faults; the healthy runs under the same mismatch; two simultaneous motor faults (every
wheel pair); wheel-speed sensor faults; the friction estimate and its observability. Each run is
the in-process closed loop with the default sensor noise (seed 0). --quick runs a subset.
Progress goes to stderr; DIR gets robustness.md and one PNG per grid.
"""

import argparse
import json
import os
import sys
import time

from _srcpath import add_source_paths

GRIDS = ('mismatch', 'healthy', 'two-fault', 'sensor', 'friction')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='robustness.py', description=__doc__.splitlines()[0])
    ap.add_argument('--grid', default='all', choices=GRIDS + ('all',))
    ap.add_argument('--out', default='robustness', metavar='DIR')
    ap.add_argument('--quick', action='store_true', help='a subset of each grid')
    args = ap.parse_args(argv)
    add_source_paths(prefer_source=True)
    from fourwia_eval import robustness as rb
    from fourwia_eval.robustness import plot_robustness

    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()

    def progress(i, n, row):
        rate = i / max(time.time() - t0, 1e-9)
        sys.stderr.write(f'[robustness] {i}/{n} {row["scenario"]} {row["faults"]} '
                         f'{row["plant_tire"]} {row["sensor_faults"]} '
                         f'({rate:.1f} runs/s, {(n - i) / rate:.0f} s left)\n')

    quick = args.quick
    chosen = GRIDS if args.grid == 'all' else (args.grid,)
    runs = {
        'mismatch': lambda: rb.mismatch_grid(
            progress, mismatches=rb.MISMATCHES if not quick else ('B=1.2', 'D=0.8'),
            wheels=('rr', 'fl') if not quick else ('rr',),
            factors=(None, 0.5) if not quick else (None,)),
        'healthy': lambda: rb.healthy_grid(
            progress, mismatches=(None,) + (rb.MISMATCHES if not quick else ('B=1.2',))),
        'two-fault': lambda: rb.two_fault_grid(progress, factors=(0.0, 0.5) if not quick
                                               else (0.0,)),
        'sensor': lambda: rb.sensor_fault_grid(progress, wheels=('fl', 'fr', 'rl', 'rr')
                                               if not quick else ('rr',)),
        'friction': lambda: rb.friction_grid(progress, mus=(0.3, 0.4, 0.6, 0.8)
                                             if not quick else (0.4,)),
    }
    columns = {
        'mismatch': ('scenario', 'faults', 'plant_tire', 'detected', 'delay_vs_nominal_s',
                     'false_alarms', 'stiffness_factor', 'lateral_error_max_m'),
        'healthy': ('scenario', 'plant_tire', 'false_alarms', 'stiffness_factor',
                    'lateral_error_max_m'),
        'two-fault': ('scenario', 'faults', 'detected', 'false_alarms', 'lateral_error_max_m'),
        'sensor': ('scenario', 'sensor_faults', 'sensor_found', 'false_alarms',
                   'lateral_error_max_m'),
        'friction': ('scenario', 'mu', 'mu_hat', 'mu_observable', 'mu_observable_fraction',
                     'mu_error_observable_max'),
    }
    md = ['# Diagnosis robustness grids\n',
          'In-process closed loop, default sensor noise, seed 0 (scripts/robustness.py).\n']
    all_rows = {}
    for name in chosen:
        rows = runs[name]()
        all_rows[name] = rows
        md.append(f'\n## {name} ({len(rows)} runs)\n\n')
        md.append(rb.markdown_table(rows, columns[name]))
        plot_robustness(name, rows, os.path.join(args.out, f'robustness-{name}.png'))
    with open(os.path.join(args.out, 'robustness.md'), 'w', encoding='utf-8') as fh:
        fh.write(''.join(md))
    with open(os.path.join(args.out, 'robustness.json'), 'w', encoding='utf-8') as fh:
        json.dump(all_rows, fh, indent=1, default=str)
    sys.stderr.write(f'[robustness] wrote {args.out}/robustness.md, .json and '
                     f'{len(chosen)} PNGs in {time.time() - t0:.0f} s\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
