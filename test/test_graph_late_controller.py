"""A controller one period late, through the node graph (lockstep, three processes).

plant_node's ``command_delay_periods: 1`` applies each command one period after the sample it
answers, as a controller that answers late would have it applied. diagnosis_node takes u from
the ``wheel_states`` effort (what was applied), so the graph gives exactly what the in-process
loop gives with the same delay (run_scenario ``command_delay_periods``), and the k_hat of an
on-time run within the estimator's noise (src/fourwia_eval/test/test_late_controller.py has
the grid and the old rule beside it).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from fourwia_bringup import bringup
from fourwia_bringup.graph import pick_domain_id
from fourwia_eval.closed_loop import run_scenario

pytestmark = pytest.mark.graph

_BASE = int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())) + 131
DURATION_S = 3.5


def test_late_controller_through_the_graph_matches_in_process(tmp_path):
    opts = bringup.build_parser().parse_args([
        '--scenario', 'straight-line', '--fault', 'rr:0@2', '--duration', str(DURATION_S),
        '--plant-param', 'command_delay_periods:=1', '--quiet'])
    opts.domain_id = pick_domain_id(_BASE)
    opts.log_dir = str(tmp_path / 'logs')
    bringup.validate(opts)
    g_log: dict = {}
    g_summary = bringup.run(opts, log_out=g_log)
    late_log, late_summary = run_scenario('straight-line', faults='rr:0@2',
                                          duration_s=DURATION_S, command_delay_periods=1)
    on_log, _ = run_scenario('straight-line', faults='rr:0@2', duration_s=DURATION_S)
    assert np.array_equal(g_log['t_s'], late_log['t_s'])
    for key in ('x_m', 'y_m', 'vx_mps', 'yaw_rate_radps'):
        assert np.max(np.abs(g_log[key] - late_log[key])) < 1e-6, key
    # the diagnosis of every stamp as in-process: it used the applied (late) command
    assert np.max(np.abs(g_log['k_hat'] - late_log['k_hat'])) < 1e-3
    assert np.array_equal(g_log['faulty'], late_log['faulty'])
    assert [d['wheel'] for d in g_summary['diagnosis']['detected']] == ['rr']
    assert g_summary['diagnosis']['false_alarms'] == []
    # and the on-time k_hat within the noise (0.1 N m per unit; the window std is 0.3-1)
    final = slice(-100, None)
    diff = np.abs(g_log['k_hat'][final].mean(axis=0) - on_log['k_hat'][final].mean(axis=0))
    assert np.all(diff < 0.1), diff
