"""Command line of scripts/campaign.py (run | report | fit); see that script's docstring."""

from __future__ import annotations

import argparse
import json
import math
import os
import sqlite3
import sys
from typing import Any, Callable, Sequence


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f'campaign.py: error: {message}\n')
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog='campaign.py', description='Fault campaigns on Dask distributed.')
    sub = p.add_subparsers(dest='command', required=True, parser_class=_Parser)
    r = sub.add_parser('run', help='run or resume a campaign')
    r.add_argument('campaign', help='campaign YAML (see campaigns/)')
    r.add_argument('--out', required=True, metavar='DIR', help='campaign directory')
    r.add_argument('--workers', type=int, metavar='N',
                   help='LocalCluster worker processes (default: one per core)')
    r.add_argument('--scheduler', metavar='ADDRESS',
                   help='use this Dask scheduler (tcp://host:8786) instead of a LocalCluster')
    r.add_argument('--retry-failed', action='store_true', help='redo the runs stored as failed')
    r.add_argument('--limit', type=int, metavar='N', help='at most N of the remaining runs')
    r.add_argument('--list', action='store_true', help='print the runs (JSON lines) and exit')
    r.add_argument('--quiet', action='store_true', help='no progress bar')
    rep = sub.add_parser('report', help='statistics and plots of a campaign directory')
    rep.add_argument('dir')
    f = sub.add_parser('fit', help='fit d0 and debounce for a false-alarm budget')
    f.add_argument('dir', nargs='*', help='campaign directories (their healthy and fault runs '
                   'together; the first gets the fit/ folder)')
    f.add_argument('--bags', nargs='+', metavar='BAGDIR',
                   help='fit on recorded bags of healthy drives instead of the healthy runs')
    f.add_argument('--faults', metavar='DIR',
                   help='with --bags: campaign directory whose fault runs give the detection')
    f.add_argument('--where', default='', metavar='SQL',
                   help="only the runs matching this condition, e.g. \"tire_mismatch = 'none'\"")
    f.add_argument('--budget', type=float, default=0.1, metavar='ALARMS_PER_HOUR',
                   help='false-alarm budget per hour of healthy driving (default 0.1)')
    f.add_argument('--params-out', metavar='FILE.yaml',
                   help='parameter file to write (default DIR/fit/diagnosis_fitted.yaml)')
    return p


def _err(text: str) -> int:
    sys.stderr.write(f'campaign.py: error: {text}\n')
    return 2


def main(argv: Sequence[str] | None = None,
         bag_blocks: Callable[[str], list] | None = None) -> int:
    """Entry point; bag_blocks(bag) -> healthy block tuples (fourwia_bringup.calibration)."""
    args = build_parser().parse_args(argv)
    from .spec import CampaignError, load_campaign

    if args.command == 'run':
        from .engine import run_campaign
        try:
            camp = load_campaign(args.campaign)
        except (CampaignError, OSError) as err:
            return _err(str(err))
        if args.list:
            for run in camp.runs:
                print(json.dumps(run))
            return 0
        if args.workers is not None and args.workers < 1:
            return _err('--workers must be >= 1')
        try:
            res = run_campaign(camp, args.out, workers=args.workers, scheduler=args.scheduler,
                               retry_failed=args.retry_failed, limit=args.limit,
                               progress=not args.quiet)
        except (ValueError, OSError) as err:
            return _err(str(err))
        sys.stderr.write(f'[campaign] {res["campaign"]}: {res["runs"]} runs, '
                         f'{res["already_stored"]} already stored, {res["ok"]} ok and '
                         f'{res["failed"]} failed now in {res["wall_s"]:.1f} s '
                         f'({res.get("workers", 0)} workers) -> {args.out}\n')
        print(json.dumps(res))
        return 0
    if args.command == 'report':
        from .report import make_report
        try:
            s = make_report(args.dir)
        except (FileNotFoundError, ValueError) as err:
            return _err(str(err))
        fa = s['false_alarms']
        sys.stderr.write(f'[campaign] report of {s["ok"]} ok runs ({s["failed"]} failed): '
                         f'false alarms {fa["alarms"]} in {fa["hours"]:.2f} h; '
                         f'{len(s["figures"])} figures in {os.path.join(args.dir, "report")}\n')
        return 0
    return _fit(args, bag_blocks)


def _fit(args: argparse.Namespace, bag_blocks: Callable[[str], list] | None) -> int:
    from . import fit as fitting

    if not args.budget > 0 or not math.isfinite(args.budget):
        return _err('--budget must be > 0')
    if not args.dir and not args.bags:
        return _err('fit needs a campaign DIR or --bags BAGDIR...')
    try:
        if args.bags:
            if bag_blocks is None:
                return _err('--bags needs fourwia_bringup (run scripts/campaign.py)')
            blocks: list[Any] = []
            for bag in args.bags:
                blocks += bag_blocks(bag)
            data = fitting.from_blocks(blocks, f'{len(args.bags)} bag(s): '
                                       + ', '.join(args.bags))
            for fault_dir in ([args.faults] if args.faults else args.dir):
                data.faults += fitting.load_store(fault_dir, with_healthy=False,
                                                  where=args.where).faults
        else:
            data = fitting.merge([fitting.load_store(d, where=args.where) for d in args.dir])
        res = fitting.fit(data, args.budget)
    except (FileNotFoundError, ValueError, sqlite3.Error) as err:
        return _err(str(err))
    base = args.dir[0] if args.dir else (args.bags[0].rstrip('/') + '_fit')
    out_dir = os.path.join(base, 'fit') if args.dir else base
    os.makedirs(out_dir, exist_ok=True)
    params = args.params_out or os.path.join(out_dir, 'diagnosis_fitted.yaml')
    c = res['chosen']
    note = (f'budget {args.budget:g} false alarms per hour; data: {data.source}\n'
            f'predicted {c["false_alarms"]["predicted_per_h"]:.3g}/h')
    fitting.write_param_file(params, c['d0_n'], c['debounce_s'], note)
    with open(os.path.join(out_dir, 'fit.md'), 'w', encoding='utf-8') as fh:
        fh.write(fitting.fit_markdown(res))
    with open(os.path.join(out_dir, 'fit.json'), 'w', encoding='utf-8') as fh:
        json.dump(res, fh, indent=1, default=float)
    if data.faults:
        fitting.roc_figure(data, res, os.path.join(out_dir, 'roc.png'))
    det = c['detection']
    sys.stderr.write(f'[campaign] fit: d0 {c["d0_n"]:g} N, debounce {c["debounce_s"]:g} s '
                     f'(predicted {c["false_alarms"]["predicted_per_h"]:.3g} alarms/h, budget '
                     f'{args.budget:g}/h)'
                     + (f', detection {det["p_detect"]:.3f}' if det else '')
                     + f' -> {params}\n')
    return 0
