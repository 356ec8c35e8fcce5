#!/usr/bin/env python3
"""Run a fourwia scenario in-process (plant + diagnosis + controller cores, no ROS) and score it.

    scripts/simulate.py --scenario NAME [--mu X] [--fault WHEEL:FACTOR@SECONDS ...]
        [--controller ftc|no-reconfig|open-loop] [--driver-lag SECONDS] [--duration SECONDS]
        [--summary FILE.json] [--plot DIR] [--seed N] [--plant-tire KEY=FACTOR,...]
        [--sensor-fault WHEEL:KIND:VALUE@SECONDS ...] [--speed-scale FACTOR]

--fault replaces the scenario's default faults (repeatable, or comma-separated); --fault none runs
fault-free. --driver-lag switches on the driver's corrective steering (paper eq. 47) with that
lag; without it the driver does not correct. For the diag-* scenarios the torques are the
scenario's constant ones and --controller does not apply. --plot DIR writes PNG analogues of the
paper's Figs. 6-17; for closed-loop scenarios it also runs the other two controllers for
comparison (and, for straight-line, open-loop with 1 s and 2 s driver lag as in Fig. 17).
The summary JSON (stdout when --summary is not given) is described in the fourwia_ftc README and
fourwia_eval/closed_loop.py. Progress goes to stderr. Bad options: one-line error, exit status 2.
"""

import argparse
import json
import sys

from _srcpath import add_source_paths


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f'simulate.py: error: {message}\n')
        raise SystemExit(2)


def _positive(text: str) -> float:
    try:
        val = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (val > 0.0 and val < float('inf')):
        raise argparse.ArgumentTypeError(f'must be > 0: {text!r}')
    return val


def _non_negative(text: str) -> float:
    try:
        val = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (val >= 0.0 and val < float('inf')):
        raise argparse.ArgumentTypeError(f'must be >= 0: {text!r}')
    return val


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog='simulate.py', description='Run a fourwia scenario in-process and score it.')
    p.add_argument('--scenario', required=True, help='scenario name (see fourwia_plant scenarios)')
    p.add_argument('--mu', type=_positive, help='true friction coefficient (default: scenario)')
    p.add_argument('--fault', action='append', metavar='WHEEL:FACTOR@SECONDS',
                   help="replaces the scenario's faults; repeatable or comma-separated; 'none'")
    p.add_argument('--controller', default='ftc', choices=('ftc', 'no-reconfig', 'open-loop'))
    p.add_argument('--driver-lag', type=_non_negative, metavar='SECONDS',
                   help='driver corrective steering (eq. 47) with this response lag')
    p.add_argument('--duration', type=_positive, metavar='SECONDS')
    p.add_argument('--summary', metavar='FILE.json', help='write the summary JSON here')
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    p.add_argument('--plant-tire', metavar='KEY=FACTOR[,KEY=FACTOR...]',
                   help="the plant's true tire: factors on its Magic Formula B, C, D, E, all "
                        "wheels or per axle (front.B=0.8,rear.D=1.2); the diagnosis and the "
                        'controller keep the nominal tire')
    p.add_argument('--sensor-fault', action='append', metavar='WHEEL:KIND:VALUE@SECONDS',
                   help='wheel-speed sensor fault, KIND bias [rad/s], scale [-], stuck '
                        '[rad/s or hold], dropout [probability]; repeatable')
    p.add_argument('--seed', type=int, default=0, help='sensor-noise seed (default 0)')
    p.add_argument('--speed-scale', type=_positive, metavar='FACTOR',
                   help="scenario's initial and desired speeds times FACTOR (default 1)")
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    add_source_paths(prefer_source=True)
    from fourwia_eval.closed_loop import run_scenario
    from fourwia_plant.scenarios import load_scenario

    faults = None
    if args.fault:
        faults = [f.strip() for item in args.fault for f in item.split(',') if f.strip()]

    def progress(t_s: float, duration_s: float, label: str) -> None:
        if not args.quiet:
            sys.stderr.write(f'[simulate] {label}: t = {t_s:5.1f} / {duration_s:.1f} s\n')

    def run(controller, lag=None, fault_arg=faults):
        label = f'{args.scenario} {controller}' + (f' lag {lag} s' if lag is not None else '')
        return run_scenario(scn, controller, fault_arg, lag, args.duration, args.mu,
                            rng_seed=args.seed, plant_tire=args.plant_tire,
                            sensor_faults=args.sensor_fault, speed_scale=args.speed_scale,
                            progress=lambda t, d: progress(t, d, label))

    try:
        scn = load_scenario(args.scenario)
        log, summary = run(args.controller, args.driver_lag)
    except ValueError as exc:
        sys.stderr.write(f'simulate.py: error: {str(exc).splitlines()[0]}\n')
        return 2
    if args.summary:
        try:
            with open(args.summary, 'w', encoding='utf-8') as fh:
                json.dump(summary, fh, indent=2)
                fh.write('\n')
        except OSError as exc:
            sys.stderr.write(f'simulate.py: error: cannot write summary: {exc}\n')
            return 2
    else:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write('\n')
    if args.plot:
        from fourwia_eval.closed_loop import _REFERENCE_CACHE
        from fourwia_eval.plots import plot_runs
        runs = {summary['controller']: log}
        lag_runs = {}
        if scn.constant_torque_nm is None:
            for other in ('ftc', 'no-reconfig', 'open-loop'):
                if other not in runs:
                    runs[other] = run(other, args.driver_lag)[0]
            if scn.driver:
                for lag in (1.0, 2.0):
                    if args.controller != 'open-loop' or args.driver_lag != lag:
                        lag_runs[f'open-loop, driver lag {lag:g} s'] = run('open-loop', lag)[0]
        reference = None
        ref_note = summary['tracking']['reference_path']
        if ref_note.startswith('fault-free'):
            ref_xy = next(iter(_REFERENCE_CACHE.values()), None)
            if ref_xy is not None:
                reference = {'x_m': ref_xy[:, 0], 'y_m': ref_xy[:, 1]}
        onsets = [f['onset_s'] for f in summary['faults']]
        try:
            files = plot_runs(runs, args.plot, scn.name, onsets, reference, lag_runs)
        except OSError as exc:
            sys.stderr.write(f'simulate.py: error: cannot write plots: {exc}\n')
            return 2
        if not args.quiet:
            sys.stderr.write(f'[simulate] wrote {len(files)} figures to {args.plot}\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
