"""Delivery under load: run complete graphs at once next to busy-loop processes and count, per
topic, what every consumer got against what the nodes published (issue 15).

Each car is one ``scripts/bringup.py --namespace CAR`` (lockstep, straight-line, one dead motor),
all in one ROS domain; the first car is recorded. The consumers counted:

- bringup's monitor (``graph.received_by_monitor``), against the nodes' publish counts;
- the recorder (``graph.recorded``), on the car's own topics (``/tf`` and ``/diagnostics`` are
  shared by every car in the domain);
- the graph itself: the diagnosis answers every sample (``fault_diagnosis``), the controller
  every sample (``wheel_torque_cmd``, ``controller/status``): as many as ``wheel_states``;
- what the final wait-set drains of monitor and recorder took (``taken_by_final_drain``): a
  message the events executor did not take by itself.

``scripts/delivery_check.py`` is the command (many rounds, a table); ``test/test_delivery.py``
the test.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Mapping, Sequence

CARS = {'car1': 'rr', 'car2': 'fl'}
"""Namespace -> the wheel whose motor dies at 2 s."""

BUSY_LOOP = 'while True: pass'


def start_busy_loops(count: int) -> list[subprocess.Popen]:
    """``count`` processes that each spin one core at 100 % (the extra load)."""
    return [subprocess.Popen([sys.executable, '-c', BUSY_LOOP]) for _ in range(count)]


def stop_processes(procs: Sequence[subprocess.Popen]) -> None:
    """Kill the given processes (by their own handles) and reap them."""
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
    for proc in procs:
        proc.wait()


def car_command(root: Path, car: str, wheel: str, domain: int, out: Path, *,
                executor: str = 'events', duration_s: float = 3.0,
                record: bool = False) -> list[str]:
    """The bringup command line of one car."""
    cmd = [sys.executable, str(root / 'scripts' / 'bringup.py'), '--scenario', 'straight-line',
           '--duration', f'{duration_s:g}', '--fault', f'{wheel}:0@2', '--namespace', car,
           '--domain-id', str(domain), '--executor', executor,
           '--summary', str(out / f'{car}.json'), '--log-dir', str(out / f'logs-{car}'),
           '--quiet']
    if record:
        cmd += ['--record', str(out / f'bag-{car}')]
    return cmd


def run_cars(root: Path, out: Path, domain: int, *, cars: Mapping[str, str] = CARS,
             busy: int = 2, executor: str = 'events', duration_s: float = 3.0,
             timeout_s: float = 240.0) -> dict[str, dict[str, Any]]:
    """Run every car at once with ``busy`` busy loops beside them; car -> its summary.

    :raises RuntimeError: a bringup failed (its exit code and the end of its stderr).
    """
    out.mkdir(parents=True, exist_ok=True)
    loops = start_busy_loops(busy)
    procs: dict[str, subprocess.Popen] = {}
    try:
        for i, (car, wheel) in enumerate(cars.items()):
            procs[car] = subprocess.Popen(
                car_command(root, car, wheel, domain, out, executor=executor,
                            duration_s=duration_s, record=i == 0),
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                env={**os.environ, 'PYTHONUNBUFFERED': '1'})
        deadline = time.monotonic() + timeout_s
        errors = {}
        for car, proc in procs.items():
            try:
                _, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                _, err = proc.communicate()
            if proc.returncode != 0:
                errors[car] = f'exit {proc.returncode}: {err[-2000:]}'
        if errors:
            raise RuntimeError(f'bringup failed: {errors}')
    finally:
        stop_processes([p for p in procs.values()])
        stop_processes(loops)
    return {car: json.loads((out / f'{car}.json').read_text()) for car in cars}


def shortfalls(summary: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Every count of one car's summary that falls short: {consumer: {topic: (published,
    got)}}; empty dicts when everything arrived.

    ``monitor`` and ``recorder`` against the publish counts (the recorder on the car's own
    namespace only); ``graph``: the answers of diagnosis and controller against the samples;
    ``drain``: what the final wait-set drains took (0 expected).
    """
    published = summary['messages']
    graph = summary['graph']
    ns = graph['namespace'].rstrip('/') + '/'
    monitor = {t: (published.get(t, 0), n) for t, n in graph['received_by_monitor'].items()
               if n != published.get(t, 0)}
    recorded = graph.get('recorded')
    recorder = {}
    if recorded is not None:
        recorder = {t: (n, recorded.get(t, 0)) for t, n in published.items()
                    if t.startswith(ns) and recorded.get(t, 0) != n}
    samples = published.get(f'{ns}wheel_states', 0)
    answers = {t: (samples, published.get(t, 0)) for t in (
        f'{ns}fault_diagnosis', f'{ns}wheel_torque_cmd', f'{ns}controller/status')
        if published.get(t, 0) != samples or samples == 0}
    drain = {k: graph[k] for k in ('taken_by_final_drain', 'recorder_taken_by_final_drain')
             if graph.get(k)}
    return {'monitor': monitor, 'recorder': recorder, 'graph': answers, 'drain': drain}


def first_missing_stamp_s(bag: str, topic: str, period_s: float) -> float | None:
    """Sim time of the first sample of ``topic`` (a message that starts with a stamp) the bag
    lacks, its stamps running 0, period, 2 period, ...: the last recorded one + a period when
    none is missing before it; None when the bag has none of the topic."""
    from fourwia_bringup.bag import BagReader, header_stamp_ns

    seen = {int(round(header_stamp_ns(msg.data) * 1e-9 / period_s))
            for msg in BagReader(bag).messages([topic])}
    if not seen:
        return None
    return next(k for k in range(max(seen) + 2) if k not in seen) * period_s


def check_round(root: Path, out: Path, domain: int, **kwargs: Any) -> dict[str, Any]:
    """One round of :func:`run_cars`: per car its shortfalls, and for the recorded car where
    each short recorded stream stopped (``recorder_first_missing_s``)."""
    summaries = run_cars(root, out, domain, **kwargs)
    result: dict[str, Any] = {}
    for car, summary in summaries.items():
        short = shortfalls(summary)
        bag = summary['graph'].get('bag')
        if bag and short['recorder']:
            period = summary['performance']['control_dt_s']
            short['recorder_first_missing_s'] = {
                t: first_missing_stamp_s(bag, t, period) for t in short['recorder']}
        short['wall_time_s'] = summary['graph']['wall_time_s']
        result[car] = short
    return result


def lost_anything(result: Mapping[str, Any]) -> bool:
    """True when a round of :func:`check_round` found any shortfall."""
    return any(short[k] for short in result.values()
               for k in ('monitor', 'recorder', 'graph', 'drain'))


def main(argv: Sequence[str] | None = None) -> int:
    """``scripts/delivery_check.py``: rounds of :func:`check_round`; exit 1 if any lost."""
    import argparse
    import tempfile

    from fourwia_bringup.graph import pick_domain_id

    ap = argparse.ArgumentParser(
        prog='delivery_check.py',
        description='Run two namespaced graphs at once beside busy-loop processes and count '
        'what every consumer got against what was published.')
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--busy', type=int, default=2, help='busy-loop processes (default 2)')
    ap.add_argument('--executor', choices=('events', 'single'), default='events')
    ap.add_argument('--duration', type=float, default=3.0, metavar='S', help='sim seconds')
    ap.add_argument('--domain-id', type=int, default=None)
    ap.add_argument('--out', default=None, metavar='DIR', help='keep the runs here')
    ap.add_argument('--json', default=None, metavar='FILE', help='write every round here')
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.busy < 0 or args.duration <= 0:
        ap.error('--rounds >= 1, --busy >= 0 and --duration > 0 please')
    root = Path(__file__).resolve().parents[3]
    if not (root / 'scripts' / 'bringup.py').is_file():
        root = Path.cwd()
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix='fourwia-delivery-'))
    domain = args.domain_id if args.domain_id is not None else pick_domain_id()
    rounds = []
    for i in range(args.rounds):
        result = check_round(root, out / f'round{i + 1}', domain, busy=args.busy,
                             executor=args.executor, duration_s=args.duration)
        rounds.append(result)
        for car, short in result.items():
            lost = {k: v for k, v in short.items() if v and k != 'wall_time_s'}
            print(f'round {i + 1} {car}: wall {short["wall_time_s"]:.2f} s, '
                  + (f'SHORT {lost}' if lost else 'every message delivered'), flush=True)
    bad = sum(lost_anything(r) for r in rounds)
    print(f'{args.rounds - bad} of {args.rounds} rounds lost nothing ({args.executor} '
          f'executor, {args.busy} busy loops); runs in {out}')
    if args.json:
        Path(args.json).write_text(json.dumps(rounds, indent=2) + '\n')
    return 1 if bad else 0
