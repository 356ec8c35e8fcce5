"""The graph end to end through CAN (issue 12): can_vehicle -> udp_multicast CAN ->
can_bridge_node -> diagnosis and controller -> CAN -> can_vehicle, realtime at 200 Hz, scored
like the plant runs (fourwia_bringup.bringup.run with --vehicle can).

The j-turn comparison with the sim plant runs 2 x 10 s of wall time: marked slow.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import re

import pytest

from fourwia_bringup import bringup
from fourwia_bringup.graph import pick_domain_id

pytestmark = pytest.mark.graph
_BASE = int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())) + 7


def _opts(tmp: Path, *args: str) -> argparse.Namespace:
    opts = bringup.build_parser().parse_args(['--quiet', *args])
    opts.domain_id = pick_domain_id(_BASE)
    opts.log_dir = str(tmp / f'logs-{opts.domain_id}')
    bringup.validate(opts)
    return opts


def _bridge_report(opts) -> str:
    return (Path(opts.log_dir) / 'can_bridge_node.err').read_text()


def test_straight_line_rr_loss_through_can_is_detected_and_isolated(tmp_path):
    opts = _opts(tmp_path, '--vehicle', 'can', '--scenario', 'straight-line', '--fault',
                 'rr:0@2', '--duration', '4')
    assert opts.clock == 'realtime'
    summary = bringup.run(opts)
    det = summary['diagnosis']['detected']
    assert [d['wheel'] for d in det] == ['rr'], det
    assert 2.0 < det[0]['time_s'] < 3.0
    assert not summary['diagnosis']['false_alarms']
    assert summary['tracking']['lateral_error_max_m'] <= 0.2
    assert summary['messages']['/motor/states'] > 0
    assert 'samples published' in _bridge_report(opts)


def test_dropped_frames_and_a_gap_give_no_false_motor_fault_and_control_resumes(tmp_path):
    opts = _opts(tmp_path, '--vehicle', 'can', '--scenario', 'straight-line', '--fault',
                 'none', '--duration', '4', '--can-param', 'drop_fraction:=0.05',
                 '--can-param', 'gap_at_s:=2.0', '--can-param', 'gap_s:=0.1')
    summary = bringup.run(opts)
    assert summary['diagnosis']['detected'] == []
    assert summary['diagnosis']['false_alarms'] == []
    report = _bridge_report(opts)
    gap = float(re.search(r'gap max ([0-9.]+) s', report).group(1))
    assert gap >= 0.09, report[-600:]
    stale = sum(int(n) for n in re.findall(r"'stale_MotorStatus_\w+': (\d+)", report))
    assert stale > 20                     # the drops were seen and counted
    # control resumed after the gap: commands were forwarded to the end and speed tracked
    forwarded = int(re.search(r'(\d+) commands forwarded', report).group(1))
    assert forwarded > 0.5 * 4 * 200      # 0.95**7 = 70 % of the samples are complete
    assert summary['tracking']['lateral_error_max_m'] <= 0.2
    assert summary['tracking']['vx_rms_error_mps'] <= 0.5


@pytest.mark.slow
def test_j_turn_through_can_within_10_percent_of_the_sim_plant(tmp_path):
    common = ['--scenario', 'j-turn', '--fault', 'rr:0.3@2.3', '--clock', 'realtime']
    sim = bringup.run(_opts(tmp_path, *common))
    can = bringup.run(_opts(tmp_path, *common, '--vehicle', 'can'))
    d_sim, d_can = sim['diagnosis']['detected'], can['diagnosis']['detected']
    assert [d['wheel'] for d in d_can] == [d['wheel'] for d in d_sim] == ['rr']
    assert abs(d_can[0]['time_s'] - d_sim[0]['time_s']) <= 0.1 * (d_sim[0]['time_s'] - 2.3) \
        + 0.05
    for key in ('lateral_error_max_m', 'vx_rms_error_mps', 'yaw_rate_rms_error_radps'):
        a, b = sim['tracking'][key], can['tracking'][key]
        assert abs(b - a) <= 0.1 * abs(a) + 0.01, (key, a, b)
