"""The smoke campaign end to end on a Dask LocalCluster of 2 processes: runs, a kill half-way,
resume without redoing finished runs, report, fit; and a sample of rows reproduced by
scripts/simulate.py with the row's own simulate_args (same inputs and seed, the same row).

About a minute on this 2-core machine (marked slow and campaign: `-m "not campaign"` skips it).
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from fourwia_diagnosis.config import load_diagnosis_config
from fourwia_eval.campaign.spec import load_campaign
from fourwia_eval.campaign.worker import row_from_summary

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
SCRIPT = os.path.join(ROOT, 'scripts', 'campaign.py')
SIMULATE = os.path.join(ROOT, 'scripts', 'simulate.py')


def _count(db_path: str) -> int:
    if not os.path.exists(db_path):
        return 0
    try:
        with sqlite3.connect(db_path, timeout=5) as db:
            return db.execute('SELECT count(*) FROM runs').fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def _rows(db_path: str) -> dict[str, dict]:
    db = sqlite3.connect(db_path)
    db.row_factory = sqlite3.Row
    try:
        return {r['key']: dict(r) for r in db.execute('SELECT * FROM runs')}
    finally:
        db.close()


@pytest.mark.slow
@pytest.mark.campaign
def test_smoke_campaign_kill_resume_report_fit(tmp_path):
    out = str(tmp_path / 'smoke')
    db = os.path.join(out, 'campaign.sqlite')
    total = len(load_campaign('smoke').runs)
    cmd = [sys.executable, SCRIPT, 'run', 'smoke', '--out', out, '--workers', '2']
    # 1. start, kill the whole process group (client, scheduler, nannies, workers) half-way
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    try:
        while _count(db) < 10:
            assert proc.poll() is None, f'campaign exited early: {proc.communicate()}'
            assert time.monotonic() < deadline, 'no 10 runs stored in 240 s'
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
    before = _rows(db)
    assert 10 <= len(before) < total, 'the kill came too late to test resume'
    assert all(r['status'] == 'ok' for r in before.values())
    # 2. resume: the stored runs are not redone, the rest are run
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary['already_stored'] == len(before)
    assert summary['submitted'] == total - len(before)
    assert summary['workers'] == 2
    assert 'done' in res.stderr and 'runs/s' in res.stderr and 'left' in res.stderr
    after = _rows(db)
    assert len(after) == total and set(after) == {r['key'] for r in load_campaign('smoke').runs}
    for key, row in before.items():
        assert after[key]['finished_at'] == row['finished_at'], 'a finished run was redone'
    failed = [r for r in after.values() if r['status'] != 'ok']
    assert not failed, failed[0]['error']
    # every row has its inputs, version and outcome; the workers were two processes
    for row in after.values():
        for col in ('scenario', 'mu', 'fault', 'controller', 'seed', 'status', 'false_alarms',
                    'lateral_error_max_m', 'simulate_args', 'code_version', 'isolation'):
            assert row[col] is not None, col
    assert len({r['worker'] for r in after.values()}) >= 2
    # the fit's offline numbers agree with what the runs did at today's d0 25 N / 0.1 s: each
    # correct detection's delay, and the healthy blocks of runs with and without an alarm
    with sqlite3.connect(db) as con:
        pairs = con.execute(
            'SELECT r.detection_delay_s, c.delay_s FROM runs r LEFT JOIN crossings c ON '
            'c.key = r.key AND c.debounce_s = 0.1 AND c.d0_n = 25.0 '
            "WHERE r.isolation = 'correct'").fetchall()
        peaks = con.execute(
            'SELECT r.isolation, r.first_false_alarm_s, r.onset_s, max(b.peak_n) FROM runs r '
            'JOIN healthy_blocks b ON b.key = r.key AND b.debounce_s = 0.1 '
            'GROUP BY r.key').fetchall()
    assert len(pairs) >= 10
    for real, offline in pairs:
        assert offline is not None and abs(offline - real) < 0.0051, (real, offline)
    for isolation, first_fa, onset, peak in peaks:
        alarm_before_onset = first_fa is not None and (onset is None or first_fa < onset)
        assert (peak > 25.0) == alarm_before_onset, (isolation, first_fa, onset, peak)
    # a third run has nothing left to do
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and json.loads(res.stdout.strip().splitlines()[-1])[
        'submitted'] == 0

    # 3. same inputs + seed -> the same row from scripts/simulate.py (a sample of rows)
    rows = sorted(after.values(), key=lambda r: r['key'])
    sample = [next(r for r in rows if r['controller'] == c and r['fault'] != 'none')
              for c in ('ftc', 'no-reconfig', 'open-loop')]
    sample.append(next(r for r in rows if r['fault'] == 'none'))
    runs = {r['key']: r for r in load_campaign('smoke').runs}
    for row in sample:
        path = os.path.join(tmp_path, f'{row["key"]}.json')
        sim = subprocess.run([sys.executable, SIMULATE, *shlex.split(row['simulate_args']),
                              '--summary', path, '--quiet'], cwd=ROOT, capture_output=True,
                             text=True, timeout=120)
        assert sim.returncode == 0, sim.stderr
        with open(path, encoding='utf-8') as fh:
            again = row_from_summary(runs[row['key']], json.load(fh))
        for col, value in again.items():
            assert row[col] == value, (row['simulate_args'], col, row[col], value)

    # 4. report: markdown + PNGs
    res = subprocess.run([sys.executable, SCRIPT, 'report', out], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    rep = os.path.join(out, 'report')
    for name in ('summary.md', 'detection_by_wheel.png', 'detection_by_mu.png', 'delays.png',
                 'lateral_error.png', 'confusion.png'):
        assert os.path.getsize(os.path.join(rep, name)) > 0, name
    with open(os.path.join(rep, 'summary.md'), encoding='utf-8') as fh:
        text = fh.read()
    assert f'{total} runs stored' in text and 'Clopper-Pearson' in text

    # 5. fit: a parameter file the diagnosis loads, the ROC
    params = os.path.join(tmp_path, 'fitted.yaml')
    res = subprocess.run([sys.executable, SCRIPT, 'fit', out, '--budget', '1',
                          '--params-out', params], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    cfg = load_diagnosis_config(params)
    with open(os.path.join(out, 'fit', 'fit.json'), encoding='utf-8') as fh:
        fit = json.load(fh)
    assert cfg.d0_n == fit['chosen']['d0_n'] and cfg.debounce_s == fit['chosen']['debounce_s']
    assert fit['chosen']['false_alarms']['predicted_per_h'] <= 1.0
    assert os.path.getsize(os.path.join(out, 'fit', 'roc.png')) > 0


def test_bad_campaign_options_one_line_exit_2(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: x\nblocks: []\n')
    for args in (['run', str(bad), '--out', str(tmp_path / 'o')],
                 ['run', 'no-such-campaign', '--out', str(tmp_path / 'o')],
                 ['report', str(tmp_path / 'nothing')], ['fit', str(tmp_path / 'nothing')],
                 ['fit', str(tmp_path), '--budget', '0']):
        res = subprocess.run([sys.executable, SCRIPT, *args], cwd=ROOT, capture_output=True,
                             text=True, timeout=60)
        assert res.returncode == 2, args
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('campaign.py: error:'), res.stderr


@pytest.mark.graph
@pytest.mark.slow
def test_fit_from_a_recorded_healthy_bag(tmp_path, domain_id):
    """bringup --record of a healthy drive -> in-process re-diagnosis reproduces the recorded
    /fault_diagnosis exactly -> healthy blocks -> campaign.py fit --bags writes a loadable file."""
    from fourwia_bringup.bringup import run
    from fourwia_bringup.calibration import bag_blocks, rediagnose_in_process
    from fourwia_bringup.options import build_parser, validate

    bag = str(tmp_path / 'healthy')
    opts = build_parser().parse_args([
        '--scenario', 'j-turn', '--fault', 'none', '--duration', '12', '--record', bag,
        '--log-dir', str(tmp_path / 'logs'), '--domain-id', str(domain_id), '--quiet'])
    validate(opts)
    summary = run(opts)
    d = rediagnose_in_process(bag)
    n = summary['messages']['/fault_diagnosis']
    assert d.compared >= n - 1 and d.compared > 2000
    assert d.max_k_hat_diff == 0.0 and d.flags_differ == 0
    assert d.healthy_end_s == pytest.approx(12.0, abs=0.02)
    blocks = bag_blocks(bag)
    per_debounce = {}
    for deb, start, length, peak in blocks:
        per_debounce.setdefault(deb, []).append((start, length, peak))
    assert len(per_debounce) == 4
    for rows in per_debounce.values():
        assert len([r for r in rows if r[1] > 0.99]) == 12   # + the last sample's sliver
        assert sum(r[1] for r in rows) == pytest.approx(12.0, abs=0.02)
        assert all(0.0 <= r[2] < 25.0 for r in rows)   # healthy at today's d0: no alarm
    assert max(r[2] for r in per_debounce[0.05]) >= max(r[2] for r in per_debounce[0.4])
    params = str(tmp_path / 'fitted.yaml')
    res = subprocess.run([sys.executable, SCRIPT, 'fit', '--bags', bag, '--budget', '1',
                          '--params-out', params], cwd=ROOT, capture_output=True, text=True,
                         timeout=180)
    assert res.returncode == 0, res.stderr
    cfg = load_diagnosis_config(params)
    with open(os.path.join(bag + '_fit', 'fit.json'), encoding='utf-8') as fh:
        fit = json.load(fh)
    assert cfg.d0_n == fit['chosen']['d0_n'] > 0
    assert fit['chosen']['false_alarms']['alarms'] == sum(
        1 for r in per_debounce[fit['chosen']['debounce_s']] if r[2] > cfg.d0_n)


TINY = """
name: tiny
seed: 1
duration_s: 2.0
blocks:
  - name: h
    sample: grid
    axes:
      scenario: [straight-line, diag-unknown-mu]
      seed: [0, 1]
"""


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.mark.slow
@pytest.mark.campaign
def test_run_on_an_existing_cluster(tmp_path):
    """`dask scheduler` + `dask worker` started apart (as on several machines), then
    campaign.py run --scheduler ADDRESS: the rows come from that worker's process."""
    camp = tmp_path / 'tiny.yaml'
    camp.write_text(TINY)
    port = _free_port()
    address = f'tcp://127.0.0.1:{port}'
    dask = os.path.join(os.path.dirname(sys.executable), 'dask')
    procs = [subprocess.Popen([dask, 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                               '--no-dashboard'], cwd=str(tmp_path), start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([dask, 'worker', address, '--nworkers', '1',
                                       '--nthreads', '1', '--no-dashboard'], cwd=str(tmp_path),
                                      start_new_session=True, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        out = str(tmp_path / 'out')
        res = subprocess.run([sys.executable, SCRIPT, 'run', str(camp), '--out', out,
                              '--scheduler', address, '--quiet'], cwd=ROOT,
                             capture_output=True, text=True, timeout=180)
        assert res.returncode == 0, res.stderr[-2000:]
        info = json.loads(res.stdout.strip().splitlines()[-1])
        assert info['ok'] == 4 and info['failed'] == 0 and info['workers'] == 1
        rows = _rows(os.path.join(out, 'campaign.sqlite'))
        workers = {r['worker'] for r in rows.values()}
        assert len(workers) == 1
        pid = int(next(iter(workers)).rsplit(':', 1)[1])
        assert pid not in (os.getpid(), procs[0].pid, procs[1].pid)   # the worker process
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
