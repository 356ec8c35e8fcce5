"""Report a recorded run from its bag: the log, the score, and the paper's figures as PNGs.

    scripts/report.py BAG --out DIR

1. Read the bag (fourwia_bringup.bag.BagReader) and decode the topics the live bringup monitor
   listens to (``/truth/plant``, ``/fault_diagnosis``, ``/wheel_torque_cmd``,
   ``/controller/status``, ``/driver/reference``), keyed by header stamp.
2. Build the log with the same function as the monitor (fourwia_bringup.runlog.build_log):
   fourwia_eval.closed_loop's column names, one row per truth sample.
3. Score it with the same function as the bringup (runlog.score ->
   fourwia_eval.closed_loop.summarize) and the run's own options, which bringup --record
   stores in the bag's metadata.yaml ``custom_data`` (key ``fourwia_run``); options given on
   the command line override them (and are needed for a bag recorded otherwise).
4. Write PNGs (fourwia_eval.plots.plot_log: speeds, yaw rate, steering, path, torques per
   wheel, phi, mu_hat, k_hat, e_k with thresholds, fault onsets and detections marked),
   ``summary.json`` and ``summary.md``.

The bag has no record of the run's wall time; ``performance.wall_time_s`` is the receive-time
span of ``/truth/plant`` (first to last sample), which is what bringup measures up to the
start/stop handshakes.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import math
import os
from pathlib import Path
import sys
from typing import Any

from rclpy.serialization import deserialize_message

from fourwia_bringup.bag import BagReader
from fourwia_bringup.launchfile import qualify
from fourwia_bringup.options import opts_from_run_info, run_info_from_opts, run_options_of_bag
from fourwia_bringup.rosutil import message_class
from fourwia_bringup.runlog import LOG_TOPICS, RunRecords, score
from fourwia_eval.plots import plot_log
from fourwia_plant.scenarios import load_scenario

OVERRIDABLE = ('scenario', 'mu', 'fault', 'controller', 'driver_lag', 'duration', 'rate',
               'seed')


def read_bag_log(bag: str, align_lag_ns: int = 0,
                 namespace: str = '/') -> tuple[dict[str, Any], dict[str, Any]]:
    """Decode a bag's run topics into the run log.

    :param bag: bag directory or .mcap file.
    :param align_lag_ns: > 0 for a run through CAN (see runlog.align_truth).
    :param namespace: the run's namespace (bringup --namespace): its topics are read.
    :return: (log as runlog.build_log gives it, facts: counts per topic, truth receive span).
    :raises ValueError: if the bag has no truth/plant messages.
    """
    reader = BagReader(bag)
    logical = {qualify(t.lstrip('/'), namespace): t for t in LOG_TOPICS}   # bag -> log name
    topics = [t for t in logical if t in reader.topics]
    truth = qualify('truth/plant', namespace)
    if truth not in topics or reader.topics[truth].message_count == 0:
        raise ValueError(f'{bag}: no {truth} messages: nothing to report')
    classes = {t: message_class(reader.topics[t].type) for t in topics}
    records = RunRecords()
    truth_times = []
    for msg in reader.messages(topics=topics):
        records.add(logical[msg.topic], deserialize_message(msg.data, classes[msg.topic]))
        if msg.topic == truth:
            truth_times.append(msg.log_time_ns)
    facts = {
        'bag': str(bag),
        'messages_in_bag': {t: info.message_count for t, info in sorted(reader.topics.items())},
        'truth_receive_span_s': (max(truth_times) - min(truth_times)) / 1e9,
    }
    return records.log(align_lag_ns), facts


def run_options(bag: str, overrides: dict[str, Any] | None = None) -> argparse.Namespace:
    """The bringup options of the recorded run, with overrides applied.

    :raises ValueError: if the bag has no run description and no scenario is given.
    """
    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}
    try:
        opts = run_options_of_bag(bag)
    except ValueError:
        if 'scenario' not in overrides:
            raise
        opts = opts_from_run_info({})
    for key, value in overrides.items():
        setattr(opts, key, value)
    return opts


def report(bag: str, out_dir: str, overrides: dict[str, Any] | None = None,
           plots: bool = True) -> dict[str, Any]:
    """Score a bag and write the plots and summary.{json,md} into out_dir.

    :param bag: bag directory (or .mcap file).
    :param out_dir: output directory (created).
    :param overrides: bringup option name -> value replacing the recorded run's.
    :param plots: write the PNGs.
    :return: the summary (with 'bag', 'messages_in_bag', 'run_options', 'files').
    """
    opts = run_options(bag, overrides)
    scenario = load_scenario(opts.scenario)
    duration = opts.duration if opts.duration is not None else scenario.duration_s
    can = getattr(opts, 'vehicle', 'sim') == 'can'
    log, facts = read_bag_log(bag, int(4e9 / opts.rate) if can else 0,
                              getattr(opts, 'namespace', None) or '/')
    summary = score(log, opts, scenario, duration, facts['truth_receive_span_s'])
    summary['run_options'] = run_info_from_opts(opts)
    summary.update(facts)
    os.makedirs(out_dir, exist_ok=True)
    files = []
    if plots:
        files = plot_log(log, summary, out_dir)
    summary['files'] = [os.path.basename(f) for f in files]
    json_path = os.path.join(out_dir, 'summary.json')
    Path(json_path).write_text(json.dumps(summary, indent=2, default=float) + '\n')
    Path(os.path.join(out_dir, 'summary.md')).write_text(summary_markdown(summary))
    return summary


def _fmt(value: Any, digits: int = 3) -> str:
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.{digits}f}'
    return str(value)


def summary_markdown(summary: dict[str, Any]) -> str:
    """A short human-readable summary of a scored run."""
    lines = [f"# {summary.get('scenario')} ({summary.get('controller')}) from "
             f"`{summary.get('bag')}`", '']
    faults = summary.get('faults') or []
    lines.append(f"- friction mu {_fmt(summary.get('mu'), 2)}, duration "
                 f"{_fmt(summary.get('duration_s'), 2)} s, driver lag "
                 f"{summary.get('driver_lag_s') or 'none'}")
    lines.append('- faults: ' + (', '.join(
        f"{f['wheel']} x{f['factor']:g} at {f['onset_s']:g} s" for f in faults) or 'none'))
    diag = summary.get('diagnosis', {})
    det = diag.get('detected') or []
    lines.append('- detected: ' + (', '.join(
        f"{d['wheel']} at {d['time_s']:.3f} s (k_hat {d.get('k_hat', math.nan):.2f})"
        for d in det) or 'none'))
    lines.append(f"- false alarms: {len(diag.get('false_alarms') or [])}")
    tr = summary.get('tracking', {})
    lines += ['', '| tracking | value |', '|---|---|',
              f"| vx rms error (m/s) | {_fmt(tr.get('vx_rms_error_mps'), 4)} |",
              f"| yaw-rate rms error (rad/s) | {_fmt(tr.get('yaw_rate_rms_error_radps'), 4)} |",
              f"| lateral error max (m) | {_fmt(tr.get('lateral_error_max_m'), 4)} |",
              f"| lateral error max, own fault-free path (m) | "
              f"{_fmt(tr.get('lateral_error_max_own_m'), 4)} |",
              f"| lateral error final (m) | {_fmt(tr.get('lateral_error_final_m'), 4)} |",
              f"| reference path | {tr.get('reference_path')} |"]
    final = diag.get('final') or {}
    if final:
        lines += ['', '| final (fl, fr, rl, rr) | values |', '|---|---|']
        for key in ('mu_hat', 'k_hat', 'phi', 'e_k', 'faulty'):
            vals = final.get(key, [])
            lines.append(f'| {key} | ' + ', '.join(_fmt(v, 3) for v in vals) + ' |')
    counts = summary.get('messages_in_bag') or {}
    if counts:
        lines += ['', 'Messages in the bag: ' + ', '.join(f'{t} {n}' for t, n in counts.items())]
    files = summary.get('files') or []
    if files:
        lines += ['', 'Figures:', ''] + [f'![{f}]({f})' for f in files]
    return '\n'.join(lines) + '\n'


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog='report.py', description='Plots and summary of a run recorded with bringup.py '
        '--record (or any bag with the fourwia topics).')
    ap.add_argument('bag', help='bag directory (or .mcap file)')
    ap.add_argument('--out', required=True, metavar='DIR', help='where PNGs and summary go')
    ap.add_argument('--scenario', default=None, help='override the recorded scenario')
    ap.add_argument('--controller', default=None, choices=('ftc', 'no-reconfig', 'open-loop'))
    ap.add_argument('--mu', type=float, default=None)
    ap.add_argument('--fault', action='append', default=None, metavar='WHEEL:FACTOR@SECONDS')
    ap.add_argument('--driver-lag', type=float, default=None, metavar='SECONDS')
    ap.add_argument('--duration', type=float, default=None, metavar='SECONDS')
    ap.add_argument('--rate', type=float, default=None, metavar='HZ')
    ap.add_argument('--seed', type=int, default=None)
    ap.add_argument('--no-plots', action='store_true', help='summary only')
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Command line; exit 0 on success, 2 on a bad bag or options."""
    args = build_parser().parse_args(argv)
    overrides = {k: getattr(args, k) for k in OVERRIDABLE}
    try:
        summary = report(args.bag, args.out, overrides, plots=not args.no_plots)
    except (ValueError, FileNotFoundError, KeyError) as err:
        print(f'report.py: error: {err}', file=sys.stderr)
        return 2
    det = summary['diagnosis']['detected']
    print(f"[report] {summary['scenario']} ({summary['controller']}): detected "
          f"{[(d['wheel'], round(d['time_s'], 3)) for d in det]}, lateral error max "
          f"{summary['tracking']['lateral_error_max_m']:.4f} m; wrote "
          f"{len(summary['files'])} PNGs, summary.json, summary.md to {args.out}",
          file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
