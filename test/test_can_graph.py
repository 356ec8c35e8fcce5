"""The graph end to end through CAN (issue 12): can_vehicle -> udp_multicast CAN ->
can_bridge_node -> diagnosis and controller -> CAN -> can_vehicle, realtime at 200 Hz, scored
like the plant runs (fourwia_bringup.bringup.run with --vehicle can).

The j-turn comparison with the sim plant runs 2 x 10 s of wall time: marked slow.
Samples through CAN say what each inverter executed (the command counter it echoes) and are
stamped on the vehicle cycle (fourwia_can.receiver), as the sim plant's say what it applied.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import re
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from sensor_msgs.msg import JointState

from fourwia_bringup import bringup
from fourwia_bringup.graph import pick_domain_id, ros_args
from fourwia_bringup.options import CAN_PORT_BASE, node_commands
from fourwia_bringup.ready import bring_up, spin_once
from fourwia_bringup.runlog import stamp_ns
from fourwia_eval.closed_loop import run_scenario
from fourwia_ftc.config import load_controller_config
from fourwia_model import WHEELS
from fourwia_msgs.msg import PlantTruth
from fourwia_plant.scenarios import load_scenario
from fourwia_ros.qos import DIAGNOSTICS_QOS, OUTPUT_QOS, RECORD_QOS, SENSOR_QOS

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


def _skip_if_starved(opts, injected_gaps: int = 0) -> None:
    """Skip (saying why) when the machine could not run the graph at 200 Hz: the vehicle ECU
    left more than 3 % of the bridge's samples after a gap of 3+ periods the test did not
    inject, or the controller answered fewer than 90 % of the complete samples (it refuses
    samples that reach it more than 50 ms old). That measures the machine (seen at load
    average 6-7 on 2 shared cores), not the bridge."""
    report = _bridge_report(opts)
    found = re.search(r'(\d+) samples published \((\d+) incomplete\), (\d+) commands', report)
    samples, incomplete, forwarded = (int(v) for v in found.groups())
    found = re.search(r"'gap': (\d+)", report)
    gaps = int(found.group(1)) - injected_gaps if found else 0
    if gaps > 0.03 * samples:
        pytest.skip(f'vehicle ECU starved: {gaps} gaps in {samples} samples (machine too '
                    'loaded for a 200 Hz realtime run)')
    if forwarded < 0.9 * (samples - incomplete):
        pytest.skip(f'controller starved: {forwarded} commands for {samples - incomplete} '
                    'complete samples (machine too loaded for a 200 Hz realtime run)')


@pytest.mark.slow   # realtime scoring over CAN: not in CI (see the README, issue 12 open)
def test_straight_line_rr_loss_through_can_is_detected_and_isolated(tmp_path):
    opts = _opts(tmp_path, '--vehicle', 'can', '--scenario', 'straight-line', '--fault',
                 'rr:0@2', '--duration', '4')
    assert opts.clock == 'realtime'
    summary = bringup.run(opts)
    _skip_if_starved(opts)
    det = summary['diagnosis']['detected']
    assert [d['wheel'] for d in det] == ['rr'], det
    assert 2.0 < det[0]['time_s'] < 3.0
    assert not summary['diagnosis']['false_alarms']
    assert summary['tracking']['lateral_error_max_m'] <= 0.2
    assert summary['messages']['/motor/states'] > 0
    assert 'samples published' in _bridge_report(opts)


@pytest.mark.slow   # realtime scoring over CAN: not in CI (see the README, issue 12 open)
def test_dropped_frames_and_a_gap_give_no_false_motor_fault_and_control_resumes(tmp_path):
    """5 % of the vehicle's frames dropped at random, no frame for 0.1 s at 2 s, the fl
    inverter reporting derating from 1 s (its own flag: no torque change), and no GNSS/INS
    frame for 0.3 s from 3 s (the pose dead-reckoned and marked stale, no motor fault)."""
    opts = _opts(tmp_path, '--vehicle', 'can', '--scenario', 'straight-line', '--fault',
                 'none', '--duration', '4', '--can-param', 'drop_fraction:=0.05',
                 '--can-param', 'gap_at_s:=2.0', '--can-param', 'gap_s:=0.1',
                 '--can-param', 'inverter_fault:=fl:derating@1.0',
                 '--can-param', 'ins_gap_at_s:=3.0', '--can-param', 'ins_gap_s:=0.3')
    summary = bringup.run(opts)
    _skip_if_starved(opts, injected_gaps=1)
    assert summary['diagnosis']['detected'] == []
    assert summary['diagnosis']['false_alarms'] == []
    report = _bridge_report(opts)
    gap = float(re.search(r'gap max ([0-9.]+) s', report).group(1))
    # 0.1 s injected: 20 cycles without a frame, 21 periods between the stamps on the vehicle
    # cycle (receive times alone jitter by ~10 ms, and a late last arrival shortens the gap)
    assert 0.095 <= gap <= 0.13, report[-600:]
    assert 'inverter fl reports: derating' in report     # its own word, beside diagnosis
    stale = sum(int(n) for n in re.findall(r"'stale_MotorStatus_\w+': (\d+)", report))
    assert stale > 20                     # the drops were seen and counted
    # 60 samples without an INS epoch: stale after the first 2 (2.5 INS cycles), counted per
    # sample; a 5 % drop makes 3 epochs in a row incomplete about once in 10^3 samples
    stale_pose = int(re.search(r"'stale_InsPose': (\d+)", report).group(1))
    assert 50 <= stale_pose <= 70, report[-600:]
    # control resumed after the gap: commands were forwarded to the end and speed tracked
    forwarded = int(re.search(r'(\d+) commands forwarded', report).group(1))
    assert forwarded > 0.5 * 4 * 200      # 0.95**7 = 70 % of the samples are complete
    assert summary['tracking']['lateral_error_max_m'] <= 0.2
    assert summary['tracking']['vx_rms_error_mps'] <= 0.5


def _figures(summary: dict, log: dict) -> dict:
    """Detection, tracking and the diagnosis' own state at the end of a j-turn run."""
    t = np.asarray(log['t_s'])
    last = t > t[-1] - 2.0
    det = summary['diagnosis']['detected']
    return {'detected_s': det[0]['time_s'] if det else None,
            'wheels': [d['wheel'] for d in det],
            'k_hat_at_detection': det[0]['k_hat'] if det else None,
            'k_hat_healthy_end': [round(float(v), 2) for v in
                                  np.nanmean(np.asarray(log['k_hat'])[last, :3], axis=0)],
            'stiffness_end': float(np.nanmean(np.asarray(log['stiffness_factor'])[last])),
            **{k: summary['tracking'][k] for k in ('lateral_error_max_m', 'vx_rms_error_mps',
                                                   'yaw_rate_rms_error_radps')}}


@pytest.mark.slow   # 2 x 10 s realtime
def test_j_turn_through_can_within_10_percent_of_the_sim_plant(tmp_path):
    """Detection and tracking of j-turn rr:0.3@2.3 through CAN within 10 % of the same run with
    the sim plant, both realtime and both with the controller's path feedback on (the default:
    through CAN its pose is the GNSS/INS pose of the InsPosition / InsHeading frames, the sim
    plant's odometry pose with the same sensor noise). Compared within 10 %: the detection
    delay, the stiffness factor and the healthy wheels' k_hat at the end, the vx and yaw-rate
    RMS errors and the lateral error max. Both vehicles
    keep their physics on the wall schedule after a late tick (``catch_up``, can_vehicle's
    default), and the bridge stamps on the vehicle cycle, so the stamps' steps are the
    physics' periods in both. What still differs: the DBC's quantisation, one more hop each
    way, two more processes. Realtime needs a machine that keeps 200 Hz: when the sim plant's
    own run is off the in-process run (detection more than 50 % later, the stiffness factor
    more than 10 % off, or its vx or yaw-rate RMS error more than 50 % above), or when
    either run's controller refused more than 1 % of the
    samples as older than its state timeout (a vehicle process stalled: seen with one more
    busy process on the 2 cores, load 3.2), the machine, not the bridge, would be measured,
    and the test skips saying so."""
    common = ['--scenario', 'j-turn', '--fault', 'rr:0.3@2.3', '--clock', 'realtime']
    sim_opts = _opts(tmp_path, *common, '--plant-param', 'catch_up:=true')
    can_opts = _opts(tmp_path, *common, '--vehicle', 'can', '--can-param', 'catch_up:=true')
    sim_opts.log_dir += '-sim'             # one log folder per run: their logs are read
    can_opts.log_dir += '-can'
    ctrl = load_controller_config()
    assert ctrl.path_feedback        # the default, in all three runs
    ref_log, ref = run_scenario('j-turn', faults='rr:0.3@2.3', controller_config=ctrl)
    f_ref = _figures(ref, ref_log)
    sim_log: dict = {}
    sim = bringup.run(sim_opts, log_out=sim_log)
    f_sim = _figures(sim, sim_log)
    print(f'load {os.getloadavg()[0]:.1f}; in-process {f_ref}; sim {f_sim}')
    # with the path feedback on, a stalled sim run shows in its tracking first (at load 5:
    # vx and yaw-rate RMS twice the in-process run's, lateral error 0.14 m; undisturbed runs
    # are within 5 % of it)
    if (f_sim['detected_s'] is None or f_sim['detected_s'] - 2.3 > 1.5 * (
            f_ref['detected_s'] - 2.3)
            or abs(f_sim['stiffness_end'] / f_ref['stiffness_end'] - 1.0) > 0.1
            or any(f_sim[k] > 1.5 * f_ref[k] for k in ('vx_rms_error_mps',
                                                        'yaw_rate_rms_error_radps'))):
        pytest.skip(f'sim plant realtime {f_sim} against in-process {f_ref}: machine too '
                    'loaded for a realtime comparison')
    can_log: dict = {}
    can = bringup.run(can_opts, log_out=can_log)
    f_can = _figures(can, can_log)
    print(f'load {os.getloadavg()[0]:.1f}; CAN {f_can}')
    starved = {name: n for name, n in (('sim', _stale_refusals(sim_opts)),
                                       ('CAN', _stale_refusals(can_opts))) if n > 20}
    if starved:
        pytest.skip(f'sim {f_sim}, CAN {f_can}: the controller refused more than 1 % of the '
                    f'samples as older than its state timeout ({starved}: a vehicle process '
                    'stalled, its inverters then ramp on their own; the machine, not the '
                    'bridge, is measured)')
    assert f_can['wheels'] == f_sim['wheels'] == ['rr']
    assert can['diagnosis']['false_alarms'] == []
    delay_sim, delay_can = f_sim['detected_s'] - 2.3, f_can['detected_s'] - 2.3
    assert abs(delay_can - delay_sim) <= 0.1 * delay_sim + 0.01, (delay_sim, delay_can)
    assert abs(f_can['stiffness_end'] / f_sim['stiffness_end'] - 1.0) <= 0.1, (f_sim, f_can)
    healthy_sim, healthy_can = np.array(f_sim['k_hat_healthy_end']), \
        np.array(f_can['k_hat_healthy_end'])
    assert np.all(np.abs(healthy_can / healthy_sim - 1.0) <= 0.1), (f_sim, f_can)
    for key in ('vx_rms_error_mps', 'yaw_rate_rms_error_radps'):
        a, b = f_sim[key], f_can[key]
        assert abs(b - a) <= 0.1 * abs(a) + 0.01, (key, a, b)
    # With the path feedback on, the pose corrects the drift: the lateral error max within
    # 10 % too. The absolute term is what the DBC's quantisation does to it, in-process: every
    # sensor signal and the driver input rounded as the DBC rounds them take this run's
    # lateral error max from 0.0050 to 0.0079 m (3 mm; any one group alone, <= 0.1 mm). (The
    # driver's road-wheel angle, 1e-5 rad, is exact here: 0.05236 rad; a rounding of up to
    # 5e-6 rad would be another 1.5-3 mm, a heading-rate bias the path feedback follows.)
    a, b = f_sim['lateral_error_max_m'], f_can['lateral_error_max_m']
    print(f'lateral error max: CAN {b:.4f} m, sim plant {a:.4f} m')
    assert abs(b - a) <= 0.1 * abs(a) + 0.003, (f_sim, f_can)


def _stale_refusals(opts) -> int:
    """Samples the controller refused as older than its state timeout in a run (its log)."""
    text = ''.join(p.read_text(errors='replace') for p in Path(opts.log_dir).glob('*.err'))
    counts = [int(n) for n in re.findall(r"'stale_state': (\d+)", text)]
    return max(counts) if counts else int('refused input (stale_state)' in text)


def _wait(probe, graph, cond, timeout_s, what, alive=True):
    deadline = time.monotonic() + timeout_s
    while not cond():
        spin_once(probe, 0.02)
        if alive:
            graph.check_alive()
        assert time.monotonic() < deadline, f'timed out waiting for {what}'


def test_second_publisher_never_reaches_a_motor_and_a_killed_bridge_ramps_to_zero(
        tmp_path, probe, graph, domain_id):
    """One realtime straight-line graph through CAN: a rogue publisher on wheel_torque_cmd
    (290 N m on fl, stamped as answers to real samples) raises the bridge's authority alarm and
    none of its commands reaches a motor; SIGKILL of the controller: the bridge ramps the
    torques to zero itself, and a restarted controller takes over; then SIGKILL of
    can_bridge_node: can_vehicle's inverters ramp the torques to zero after their own 0.05 s
    timeout."""
    opts = _opts(tmp_path, '--vehicle', 'can', '--scenario', 'straight-line', '--fault',
                 'none', '--duration', '30')
    opts.can_port = CAN_PORT_BASE + domain_id
    truth: list = []
    diag: dict = {}
    last_sample = [None]
    probe.create_subscription(PlantTruth, '/truth/plant', truth.append, RECORD_QOS)
    probe.create_subscription(JointState, '/wheel_states',
                              lambda m: last_sample.__setitem__(0, m.header.stamp), SENSOR_QOS)

    ecu_diag: dict = {}

    def on_diag(msg):
        for st in msg.status:
            if st.name == 'fourwia/can_bridge':
                diag.update({kv.key: kv.value for kv in st.values})
            elif st.name == 'fourwia/can_vehicle':
                ecu_diag.update({kv.key: kv.value for kv in st.values})
    probe.create_subscription(DiagnosticArray, '/diagnostics', on_diag, DIAGNOSTICS_QOS)
    commands = node_commands(opts, load_scenario(opts.scenario))
    for name, pkg, exe, args in commands:
        graph.start_node(name, pkg, exe, args)
    manager = bring_up(probe, lambda t: spin_once(probe, t), graph.check_alive, vehicle='can')
    _wait(probe, graph, lambda: truth and truth[-1].sim_time > 2.0, 60, 'sim time 2 s')

    rogue = probe.create_publisher(JointState, '/wheel_torque_cmd', OUTPUT_QOS)
    t_rogue = truth[-1].sim_time
    sent = 0
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        spin_once(probe, 0.005)
        if last_sample[0] is not None:
            cmd = JointState(name=[f'wheel_{w}' for w in WHEELS], effort=[290.0, 0, 0, 0])
            cmd.header.stamp = last_sample[0]
            rogue.publish(cmd)
            sent += 1
    probe.destroy_publisher(rogue)
    _wait(probe, graph, lambda: diag.get('authority_alarms') not in (None, '0'), 10,
          'the authority alarm on /diagnostics')
    during = [m for m in truth if m.sim_time >= t_rogue]
    assert sent > 50
    # the rogue asks 290 N m on fl and 0 on the others; the controller drives all four alike
    skew = max(m.torque[0] - max(m.torque[1:]) for m in during)
    assert skew < 30.0, skew
    assert int(diag['refused_authority']) > 0
    # the alarm clears 1 s after the rogue left; control resumes, torques back up (on a loaded
    # machine the controller may first sit out stale samples: up to 8 s of sim time)
    _wait(probe, graph, lambda: truth[-1].sim_time > t_rogue + 2.5, 60, 'alarm cleared')
    _wait(probe, graph, lambda: max(truth[-1].torque) > 1.0 or truth[-1].sim_time > t_rogue + 8,
          60, 'recovery')
    assert max(truth[-1].torque) > 1.0, graph.processes['can_bridge_node'].tail(30)

    # The controller killed: the bridge itself ramps the torques to zero (it keeps sending
    # frames, so the inverters never time out); a restarted controller takes over again.
    kill_ns = time.time_ns()
    graph.signal('controller_node', signal.SIGKILL)
    graph.expect_exit('controller_node', -9)
    _wait(probe, graph, lambda: stamp_ns(truth[-1]) > kill_ns + 1_000_000_000, 30,
          'after the controller kill', alive=False)
    n = max(i for i, m in enumerate(truth) if stamp_ns(m) <= kill_ns)
    torque_c = max(truth[n].torque)
    zero_c = next(m.sim_time for m in truth[n:] if max(abs(v) for v in m.torque) < 0.5)
    delay_c = zero_c - truth[n].sim_time
    assert delay_c <= 0.05 + torque_c / 2000.0 + 0.1, (delay_c, torque_c)
    _wait(probe, graph, lambda: diag.get('safe_reason') == 'no command', 10, 'bridge safe',
          alive=False)
    assert 'inverters_safe' not in ecu_diag or ecu_diag['inverters_safe'] == ''
    name, pkg, exe, args = next(c for c in commands if c[0] == 'controller_node')
    graph.start_node('controller_again', pkg, exe, args)
    manager.check = lambda: None          # the killed controller stays dead
    restarted = manager.nodes['/controller_node']
    restarted.status = {}                 # the new process's own lifecycle status next
    _wait(probe, graph, lambda: restarted.status.get('state') == 'unconfigured', 60,
          'the restarted controller', alive=False)
    manager.transition('controller_node', 'configure')
    manager.transition('controller_node', 'activate')
    t_back = truth[-1].sim_time
    _wait(probe, graph, lambda: max(truth[-1].torque) > 1.0 and truth[-1].sim_time > t_back,
          60, 'control back after the restart', alive=False)
    assert {n for n in graph.dead()} == {'controller_node'}, graph.dead()

    kill_ns = time.time_ns()
    graph.signal('can_bridge_node', signal.SIGKILL)
    graph.expect_exit('can_bridge_node', -9)
    _wait(probe, graph, lambda: stamp_ns(truth[-1]) > kill_ns + 1_500_000_000, 30,
          'after the kill', alive=False)
    assert graph.processes['can_vehicle'].returncode is None
    # the vehicle's sim time at the kill: its truth stamps are its wall clock (the probe itself
    # may get them late)
    n = max(i for i, m in enumerate(truth) if stamp_ns(m) <= kill_ns)
    t_kill = truth[n].sim_time
    torque0 = max(truth[n].torque)
    zero_at = next(m.sim_time for m in truth[n:] if max(abs(v) for v in m.torque) < 0.5)
    # the ECU's timeout (0.05 s wall; sim time runs no faster) plus the 2000 N m/s ramp, plus
    # the motor's 10 ms torque lag down to 0.5 N m (about 5 time constants) and 0.05 s slack
    print(f'rogue: {sent} commands, fl above the others by {skew:.1f} N m at most; controller '
          f'killed -> bridge ramp < 0.5 N m in {delay_c:.3f} s from {torque_c:.1f} N m; bridge '
          f'killed -> torques < 0.5 N m in {zero_at - t_kill:.3f} s (sim) from {torque0:.1f} N m')
    assert torque0 > 1.0                 # something to ramp down
    assert zero_at - t_kill <= 0.05 + torque0 / 2000.0 + 0.05 + 0.05, (zero_at - t_kill,
                                                                        torque0)
    assert all(max(abs(v) for v in m.torque) < 0.5 for m in truth if m.sim_time > zero_at)


def test_bad_can_parameters_stop_the_nodes_at_start_with_one_line(graph):
    """A receive filter naming a frame the bridge does not decode, a lockstep CAN vehicle and
    a malformed inverter fault: each node exits 2 with one [fatal] line."""
    cases = {
        'bridge_ids': ('fourwia_can', 'can_bridge_node', {'receive_ids': [1, 2]},
                       'receive_ids'),
        'ecu_lockstep': ('fourwia_plant', 'can_vehicle', {'clock_mode': 'lockstep'},
                         'realtime'),
        'ecu_fault': ('fourwia_plant', 'can_vehicle', {'clock_mode': 'realtime',
                                                       'inverter_fault': 'xx:boom@1'},
                      'inverter_fault'),
    }
    for name, (pkg, exe, params, _) in cases.items():
        graph.start_node(name, pkg, exe, ros_args(params=params))
        graph.expect_exit(name, 2)
    for name, (_, _, _, word) in cases.items():
        proc = graph.processes[name]
        proc.popen.wait(60)
        assert proc.returncode == 2, proc.tail()
        fatal = [line for line in proc.stderr_text().splitlines() if '[fatal]' in line]
        assert len(fatal) == 1 and word in fatal[0], proc.stderr_text()
