"""The paper's scenarios through the node graph (three processes over DDS, lockstep).

Each run starts plant_node, diagnosis_node and controller_node through their installed
executables (fourwia_bringup.bringup.run, the body of scripts/bringup.py), waits for every
endpoint to match, runs the scenario to its end and scores it with the in-process scoring. The
checks:

* each scenario gives the expected detection (wheel, time window, no false alarm) and tracking;
* lockstep is repeatable: two graph runs of j-turn give identical trajectories and estimates;
* the graph agrees with the in-process loop of scripts/simulate.py on the same scenario: body
  states within 1e-6 (m, rad, m/s, rad/s) and wheel speeds within 1e-4 rad/s at every stamp,
  the same detection at the same stamp;
* killing a node makes scripts/bringup.py fail with a message that names it, and stops the rest.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fourwia_bringup import bringup
from fourwia_bringup.graph import pick_domain_id
from fourwia_eval.closed_loop import run_scenario

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
_BASE = int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())) + 101
_RUNS: dict[str, tuple[dict, dict]] = {}
STATE_TOL = 1e-6   # m, m/s, rad/s: graph vs in-process at every stamp


def _opts(scenario: str, tmp: Path, **over) -> argparse.Namespace:
    opts = bringup.build_parser().parse_args(['--scenario', scenario, '--quiet'])
    opts.domain_id = pick_domain_id(_BASE)
    opts.log_dir = str(tmp / f'logs-{scenario}-{opts.domain_id}')
    for key, val in over.items():
        setattr(opts, key, val)
    bringup.validate(opts)
    return opts


def graph_run(scenario: str, tmp: Path, cache: bool = True) -> tuple[dict, dict]:
    """(summary, log) of a graph run of the scenario with bringup's defaults."""
    if cache and scenario in _RUNS:
        return _RUNS[scenario]
    log: dict = {}
    summary = bringup.run(_opts(scenario, tmp), log_out=log)
    if cache:
        _RUNS[scenario] = (summary, log)
    return summary, log


@pytest.fixture(scope='module')
def tmp(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp('graph-scenarios')


def _published_equals_received(summary: dict) -> None:
    n = int(round(summary['duration_s'] / summary['performance']['control_dt_s'])) + 1
    msgs = summary['messages']
    # one per stamp; the plant may resend a sample whose answer is late (a loaded machine) and
    # the controller answers each resend, so those two may count a few more
    for topic in ('/fault_diagnosis', '/controller/status'):
        assert msgs[topic] == n, (topic, msgs[topic], n)
    for topic in ('/wheel_states', '/odom', '/imu', '/truth/plant', '/driver/reference',
                  '/wheel_torque_cmd'):
        assert n <= msgs[topic] <= n + n // 20, (topic, msgs[topic], n)
    for topic, got in summary['graph']['received_by_monitor'].items():
        assert got == msgs[topic], (topic, got, msgs[topic])   # nothing lost on the way


def _detected(summary: dict, wheel: str, t0: float, t1: float) -> float:
    det = summary['diagnosis']['detected']
    assert [d['wheel'] for d in det] == [wheel], det
    assert t0 < det[0]['time_s'] < t1, det
    assert summary['diagnosis']['false_alarms'] == []
    return det[0]['time_s']


@pytest.mark.parametrize('scenario, wheel', [('j-turn', 'rr'), ('lane-change', 'rr')])
def test_manoeuvre_through_graph(tmp, scenario, wheel):
    summary, log = graph_run(scenario, tmp)
    _published_equals_received(summary)
    onset = summary['faults'][0]['onset_s']
    _detected(summary, wheel, onset, onset + 1.0)
    tr = summary['tracking']
    # in-process: ftc 0.011 m (j-turn) / 0.051 m (lane-change); open-loop 4.1 m / 7.1 m
    assert tr['lateral_error_max_m'] < 0.1
    assert tr['vx_rms_error_mps'] < 0.05
    assert tr['yaw_rate_rms_error_radps'] < 0.005
    # the healthy same-side wheel (fr) takes up the lost rr torque (Figs. 7, 12)
    after = log['t_s'] > summary['diagnosis']['detected'][0]['time_s'] + 0.2
    torque = log['torque_nm'][after]
    assert np.mean(torque[:, 1]) > 1.8 * np.mean(torque[:, 0])
    assert summary['performance']['fallbacks'] == 0


def test_straight_line_through_graph(tmp):
    summary, _ = graph_run('straight-line', tmp)
    _published_equals_received(summary)
    _detected(summary, 'rr', 2.0, 3.0)
    assert summary['tracking']['lateral_error_max_m'] < 0.2   # paper: ftc, no driver correction


@pytest.mark.parametrize('scenario', ['diag-known-mu', 'diag-unknown-mu', 'diag-model-error'])
def test_diagnosis_scenario_through_graph(tmp, scenario):
    summary, log = graph_run(scenario, tmp)
    _published_equals_received(summary)
    assert summary['controller'] == 'constant-torque'
    t_det = _detected(summary, 'rl', 3.0, 4.0)
    final = summary['diagnosis']['final']
    if scenario == 'diag-known-mu':
        # Fig. 3: phi_rl settles at -36 N m (the lost 0.4 x 90 N m), within 10 %
        assert abs(final['phi'][2] + 36.0) < 3.6, final['phi']
        assert np.allclose(final['mu_hat'], 0.8)
    elif scenario == 'diag-unknown-mu':
        # Fig. 4: before the fault, the healthy mu_hat near the true 0.4 ... (sensor noise
        # limits it: in-process the same figures within 0.05-0.6, see the fourwia_diagnosis
        # README); after it the faulty wheel's departs from the other three
        late = log['t_s'] > t_det + 1.0
        mu = log['mu_hat'][late].mean(axis=0)
        others = mu[[0, 1, 3]]
        assert abs(mu[2] - others.mean()) > 3.0 * others.std() + 0.05, mu
    else:
        # Fig. 5: k_hat_rl within 10 % of 0.6 x 30 = 18 despite the tire-force disturbance
        # (mean after settling: in-process 18.07 over 3.5-6 s; the last sample alone is noisy)
        k_rl = log['k_hat'][log['t_s'] > 3.5, 2].mean()
        assert abs(k_rl - 18.0) < 1.8, k_rl
        healthy = [0, 1, 3]
        late = log['t_s'] > 1.0
        inside = np.abs(log['e_k'][late][:, healthy]) <= log['e_k_threshold'][late][:, healthy]
        assert inside.all()


def test_graph_agrees_with_in_process_loop(tmp):
    g_summary, g_log = graph_run('j-turn', tmp)
    p_log, p_summary = run_scenario('j-turn')
    assert len(g_log['t_s']) == len(p_log['t_s'])
    assert np.array_equal(g_log['t_s'], p_log['t_s'])
    for key in ('x_m', 'y_m', 'psi_rad', 'vx_mps', 'vy_mps', 'yaw_rate_radps'):
        err = np.max(np.abs(g_log[key] - p_log[key]))
        assert err < STATE_TOL, (key, err)
    # The command crosses the wire as torque k0 u (N m) and the plant divides by k0 again: not
    # bit-exact, and the stiff wheel dynamics amplify the last-bit differences a little.
    assert np.max(np.abs(g_log['omega_radps'] - p_log['omega_radps'])) < 1e-4   # rad/s
    # an iterative QP stopped at its tolerance: a last-bit difference in its input can end it one
    # iteration apart (seen: 0.021 N m once in 2001 x 4 torques); the states above absorb it
    assert np.max(np.abs(g_log['torque_nm'] - p_log['torque_nm'])) < 0.1   # N m
    assert np.array_equal(g_log['faulty'], p_log['faulty'])
    g_det, p_det = g_summary['diagnosis']['detected'], p_summary['diagnosis']['detected']
    assert [d['wheel'] for d in g_det] == [d['wheel'] for d in p_det]
    assert g_det[0]['time_s'] == pytest.approx(p_det[0]['time_s'], abs=1e-9)
    for key in ('vx_rms_error_mps', 'yaw_rate_rms_error_radps', 'lateral_error_max_m'):
        assert g_summary['tracking'][key] == pytest.approx(p_summary['tracking'][key], abs=1e-6)
    assert set(p_summary) <= set(g_summary)
    assert set(g_summary) - set(p_summary) == {'messages', 'graph'}


def test_lockstep_is_repeatable(tmp):
    first, log1 = graph_run('j-turn', tmp)
    second, log2 = graph_run('j-turn', tmp, cache=False)
    for key in ('t_s', 'x_m', 'y_m', 'vx_mps', 'yaw_rate_radps', 'k_hat', 'mu_hat', 'phi_nm',
                'torque_cmd_nm'):
        assert np.array_equal(log1[key], log2[key]), key
    assert first['diagnosis'] == second['diagnosis']
    assert first['tracking'] == second['tracking']
    # one message per stamp on these (the sample topics may carry resends on a loaded machine,
    # /diagnostics is at 1 Hz of wall time)
    for topic in ('/fault_diagnosis', '/controller/status', '/plant/done'):
        assert first['messages'][topic] == second['messages'][topic], topic


def _children(pid: int) -> dict[int, str]:
    """pid -> command line of the direct children of pid (Linux /proc)."""
    out = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f'/proc/{entry}/stat').read_text()
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            if ppid == pid:
                out[int(entry)] = Path(f'/proc/{entry}/cmdline').read_bytes().replace(
                    b'\0', b' ').decode()
        except (OSError, ValueError, IndexError):
            continue
    return out


@pytest.mark.parametrize('victim', ['controller_node', 'diagnosis_node'])
def test_killed_node_fails_bringup_loudly(tmp, victim):
    domain = pick_domain_id(_BASE)
    cmd = [sys.executable, str(ROOT / 'scripts' / 'bringup.py'), '--scenario', 'j-turn',
           '--process', 'split', '--duration', '30', '--domain-id', str(domain), '--log-dir',
           str(tmp / f'kill-{victim}')]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90.0
        lines = []
        while time.monotonic() < deadline:   # wait until the run is under way
            line = proc.stderr.readline()
            lines.append(line)
            if 'running j-turn' in line or not line:
                break
        assert any('running j-turn' in x for x in lines), ''.join(lines)
        nodes = _children(proc.pid)
        pids = [p for p, c in nodes.items() if victim in c]
        assert len(pids) == 1, nodes
        time.sleep(1.0)
        os.kill(pids[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, (proc.returncode, err)
    assert f'{victim} exited with code -9' in err, err
    assert 'FAILED' in err
    for pid in nodes:   # every other node was stopped too
        assert not Path(f'/proc/{pid}').exists() or \
            'zombie' in Path(f'/proc/{pid}/status').read_text().lower(), nodes[pid]
