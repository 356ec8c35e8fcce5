"""Issue 15: the graph composed and split, a crash in split mode, deadline accounting, and the
realtime straight line with one extra busy process.

* composed (``--process composed``: the three nodes in one process on one executor) gives in
  lockstep exactly the run the split graph gives (same stamps, same states, same estimates);
* split: SIGKILL of the diagnosis process leaves plant and controller running at their rate;
* the plant counts a sample published without the command of the previous one (missed
  deadline) and a command that came after the next sample (late), and says so on /diagnostics;
* realtime 200 Hz straight-line rr:0@2 with one extra busy-loop process: rr found, the car
  within 0.2 m of its lane.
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
import rclpy
from sensor_msgs.msg import JointState

from fourwia_bringup import bringup
from fourwia_bringup.graph import pick_domain_id
from fourwia_bringup.options import build_parser, node_commands, process_commands
from fourwia_bringup.ready import (
    bring_up,
    let_matches_settle,
    spin_once,
    wait_for_endpoints,
)
from fourwia_plant.scenarios import load_scenario
from fourwia_ros import messages as m
from fourwia_ros.cdr import readable
from fourwia_ros.qos import RECORD_QOS

_BASE = int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())) + 151
BUSY_LOOP = ('import signal, sys\n'
             'signal.signal(signal.SIGINT, lambda *a: sys.exit(0))\n'
             'while True:\n    pass\n')


def _opts(tmp: Path, *argv: str) -> argparse.Namespace:
    opts = build_parser().parse_args(['--quiet', *argv])
    opts.domain_id = pick_domain_id(_BASE)
    opts.log_dir = str(tmp / f'logs-{opts.domain_id}-{time.monotonic_ns()}')
    bringup.validate(opts)
    return opts


def test_composed_writes_each_node_its_own_parameters(tmp_path):
    """Composed, each node's section holds exactly what the node gets split: its parameter
    files' values, then the launch file's inline values and the extras (which win); the
    remaps the nodes share go on the process's command line, the per-node name remap not."""
    import yaml

    from fourwia_model.params import read_param_file

    opts = _opts(tmp_path, '--scenario', 'straight-line', '--process', 'composed',
                 '--clock', 'lockstep', '--executor', 'single', '--namespace', 'car7',
                 '--controller-param', 'status_every:=2')
    scenario = load_scenario(opts.scenario)
    [(name, pkg, exe, args)] = process_commands(opts, scenario, tmp_path)
    assert (name, pkg, exe) == ('composed', 'fourwia_bringup', 'composed')
    assert args[:2] == ['--ros-args', '--params-file']
    sections = yaml.safe_load(Path(args[2]).read_text())
    remaps = [args[i + 1] for i in range(3, len(args), 2) if args[i] == '-r']
    assert sorted(remaps) == ['/clock:=/car7/clock', '__ns:=/car7']
    opts.process = 'split'
    split = {n: a for n, _, _, a in node_commands(opts, scenario)}
    assert sorted(sections) == sorted(f'/car7/{n}' for n in split)
    for node, ros_args in split.items():
        params = sections[f'/car7/{node}']['ros__parameters']
        want: dict = {}
        for flag, value in zip(ros_args[1::2], ros_args[2::2]):
            if flag == '--params-file':
                want.update(read_param_file(value))
            elif flag == '-p':
                key, _, text = value.partition(':=')
                want[key] = yaml.safe_load(text)
        assert params == want, node
    assert sections['/car7/plant_node']['ros__parameters']['clock_mode'] == 'lockstep'
    assert sections['/car7/controller_node']['ros__parameters']['use_sim_time'] is True
    assert sections['/car7/controller_node']['ros__parameters']['status_every'] == 2
    assert sections['/car7/diagnosis_node']['ros__parameters']['executor'] == 'single'
    # the two nodes' own values of a key both parameter files define stay apart
    assert sections['/car7/diagnosis_node']['ros__parameters']['friction.mu_min'] != \
        sections['/car7/controller_node']['ros__parameters']['friction.mu_min']
    with pytest.raises(ValueError, match='composed'):
        _opts(tmp_path, '--process', 'composed', '--vehicle', 'can')


@pytest.mark.graph
def test_composed_lockstep_run_equals_the_split_run(tmp_path):
    runs = {}
    for process in ('split', 'composed'):
        log: dict = {}
        summary = bringup.run(_opts(tmp_path, '--scenario', 'straight-line', '--duration', '3',
                                    '--fault', 'rr:0@1', '--process', process), log_out=log)
        runs[process] = (summary, log)
    (s_split, l_split), (s_comp, l_comp) = runs['split'], runs['composed']
    assert s_comp['diagnosis']['detected'] == s_split['diagnosis']['detected'] != []
    assert s_comp['tracking'] == s_split['tracking']
    for key in ('t_s', 'x_m', 'y_m', 'vx_mps', 'omega_radps', 'torque_nm', 'torque_cmd_nm'):
        np.testing.assert_array_equal(l_comp[key], l_split[key], err_msg=key)
    n = 601      # 3 s at 200 Hz, both ends (a loaded machine may make the plant resend a
    for summary in (s_comp, s_split):     # sample: the sensor streams may count a few more)
        assert summary['messages']['/fault_diagnosis'] == n
        assert summary['messages']['/controller/status'] == n
    for topic, got in s_comp['graph']['received_by_monitor'].items():
        assert got == s_comp['messages'][topic], topic     # nothing lost to the monitor


@pytest.mark.graph
def test_split_a_crashed_node_leaves_the_others_running(probe, graph, tmp_path):
    opts = _opts(tmp_path, '--scenario', 'straight-line', '--duration', '8', '--clock',
                 'realtime')
    for name, pkg, exe, args in node_commands(opts, load_scenario(opts.scenario)):
        graph.start_node(name, pkg, exe, args)
    arrivals: dict[str, list[float]] = {'/wheel_states': [], '/wheel_torque_cmd': []}
    for topic, got in arrivals.items():
        probe.create_subscription(JointState, topic,
                                  lambda d, got=got: got.append(time.monotonic()), RECORD_QOS,
                                  raw=True)
    def ready() -> None:     # every node configured; the plant activates last (the run)
        wait_for_endpoints(probe, {**bringup.GRAPH_ENDPOINTS, '/wheel_states': (1, 3),
                                   '/wheel_torque_cmd': (1, 2)}, 60.0, graph.check_alive)
        let_matches_settle(lambda t: spin_once(probe, t), graph.check_alive)

    bring_up(probe, lambda t: spin_once(probe, t), graph.check_alive, between=ready)

    def spin_for(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            spin_once(probe, 0.02)

    spin_for(1.5)
    graph.signal('diagnosis_node', signal.SIGKILL)
    graph.expect_exit('diagnosis_node', -signal.SIGKILL)
    t_kill = time.monotonic()
    spin_for(2.5)
    assert graph.processes['diagnosis_node'].returncode == -signal.SIGKILL
    assert graph.processes['plant_node'].returncode is None
    assert graph.processes['controller_node'].returncode is None
    window = (t_kill + 0.5, t_kill + 2.5)      # 2 s at 200 Hz after the crash
    for topic, got in arrivals.items():
        n = sum(1 for t in got if window[0] <= t < window[1])
        assert n >= 300, (topic, n)            # 400 nominal; a loaded machine loses some


def test_plant_counts_missed_deadlines_and_late_commands():
    from fourwia_plant.plant_node import PlantNode

    rclpy.init(args=['--ros-args', '-p', 'faults:=none',      # autostart: configured, active
                     '-p', 'clock_mode:=realtime'], domain_id=1 + (os.getpid() + 29) % 200)
    n = PlantNode()
    try:
        sent: list = []
        n.publish = lambda pub, msg: sent.append((pub.topic_name, readable(pub.msg_type, msg)))

        def stamps() -> list[int]:
            return [m.stamp_to_ns(msg.header.stamp) for t, msg in sent if t == '/wheel_states']

        n.start()
        n.realtime_tick()                       # sample 0
        n.on_command(m.encode_command([90.0] * 4, stamps()[-1]))
        n.realtime_tick()                       # sample 1: the command of 0 was in time
        assert n.watch.missed == 0 and n.watch.late == 0
        n.realtime_tick()                       # sample 2 with no command for 1: missed
        assert n.watch.missed == 1
        n.on_command(m.encode_command([90.0] * 4, stamps()[1]))   # the answer of 1, late
        assert n.watch.late == 1 and n.commands_applied == 2
        n.publish_status()
        status = [msg for t, msg in sent if t == '/diagnostics'][-1].status[0]
        values = {kv.key: kv.value for kv in status.values}
        assert values['missed_deadlines'] == '1' and values['commands_late'] == '1'
        for key in ('period_worst_s', 'stalls', 'gc_collections', 'gc_pause_max_s'):
            assert key in values
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.graph
def test_realtime_straight_line_with_one_extra_busy_process(tmp_path):
    busy = subprocess.Popen([sys.executable, '-c', BUSY_LOOP], stdin=subprocess.DEVNULL)
    try:
        summary = bringup.run(_opts(tmp_path, '--scenario', 'straight-line', '--clock',
                                    'realtime', '--duration', '5', '--fault', 'rr:0@2'))
    finally:
        busy.send_signal(signal.SIGINT)
        busy.wait(10)
    det = summary['diagnosis']['detected']
    print(f'loaded realtime straight-line: detected {det}, lateral error max '
          f'{summary["tracking"]["lateral_error_max_m"]:.3f} m, fallbacks '
          f'{summary["performance"]["fallbacks"]} {summary["performance"]["fallback_reasons"]}, '
          f'load {os.getloadavg()[0]:.1f}')
    assert [d['wheel'] for d in det] == ['rr'] and 2.0 < det[0]['time_s'] < 3.0, det
    assert summary['tracking']['lateral_error_max_m'] <= 0.2


def test_lockstep_first_sample_never_takes_its_own_diagnosis():
    """Composed, the diagnosis of the run's first sample can reach the controller before the
    sample's last part: the controller still answers it without a diagnosis (as in-process),
    so a composed lockstep run is repeatable."""
    from types import SimpleNamespace as Ns

    from fourwia_ftc.pairing import DiagnosisPairing

    pairing = DiagnosisPairing(lockstep=True)
    pairing.add_diagnosis(0, Ns(t_s=0.0))
    pairing.queue(0, Ns(t_s=0.0), (0.0, 0.0), 0.0)
    assert pairing.ready()
    assert pairing.diagnosis_for(pairing.pop()) is None
    pairing.queue(5_000_000, Ns(t_s=0.005), (0.0, 0.0), 0.0)   # the next: paired by stamp
    assert pairing.diagnosis_for(pairing.pop()).t_s == 0.0
    realtime = DiagnosisPairing(lockstep=False)          # realtime: the newest, always
    realtime.add_diagnosis(0, Ns(t_s=0.0))
    realtime.queue(0, Ns(t_s=0.0), (0.0, 0.0), 0.0)
    assert realtime.diagnosis_for(realtime.pop()).t_s == 0.0
