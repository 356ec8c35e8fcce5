"""scripts/simulate.py: options, summary file, plots, errors (one line, exit 2)."""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
SCRIPT = os.path.join(ROOT, 'scripts', 'simulate.py')


def _run(*args):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)


@pytest.mark.parametrize('args', [
    ('--scenario', 'nope'),
    ('--scenario', 'j-turn', '--controller', 'pid'),
    ('--scenario', 'j-turn', '--fault', 'rr0.3'),
    ('--scenario', 'j-turn', '--mu', '-1'),
    ('--scenario', 'j-turn', '--driver-lag', '1'),
    ('--scenario', 'j-turn', '--duration', 'x'),
    ('--fault', 'none'),
])
def test_bad_options_one_line_exit_2(args):
    res = _run(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('simulate.py: error:')


def test_summary_and_plots(tmp_path):
    summary = os.path.join(tmp_path, 's.json')
    plots = os.path.join(tmp_path, 'plots')
    res = _run('--scenario', 'straight-line', '--controller', 'ftc', '--fault', 'rr:0@1.0',
               '--duration', '2.5', '--driver-lag', '0.5', '--summary', summary,
               '--plot', plots)
    assert res.returncode == 0, res.stderr
    assert '[simulate]' in res.stderr  # progress on stderr
    with open(summary) as fh:
        s = json.load(fh)
    assert s['scenario'] == 'straight-line' and s['controller'] == 'ftc'
    assert s['faults'] == [{'wheel': 'rr', 'factor': 0.0, 'onset_s': 1.0}]
    assert s['driver_lag_s'] == 0.5 and s['duration_s'] == 2.5
    assert 'realtime_factor' in s['performance']
    names = sorted(os.listdir(plots))
    for fig in ('speed', 'yaw_rate', 'path', 'lateral_velocity', 'torques_ftc',
                'torques_open-loop', 'steering'):
        assert f'straight-line_{fig}.png' in names


def test_fault_none_to_stdout():
    res = _run('--scenario', 'diag-known-mu', '--fault', 'none', '--duration', '0.5', '--quiet')
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    assert s['faults'] == [] and s['controller'] == 'constant-torque'
