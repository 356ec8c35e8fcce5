"""Managed nodes (issue 13) as real processes: every node walks unconfigured -> inactive ->
active -> inactive -> finalized through its lifecycle services (lifecycle_msgs ChangeState /
GetState); an inactive controller sends no command; deactivated mid-run it ramps its torques to
zero at its safe ramp rate, then falls silent; a refused parameter leaves a node unconfigured
and says why on /diagnostics; the lifecycle manager executable brings a graph up, sees a node
that stopped answering and takes the rest down, the controller first.

The figures each test measured are printed (pytest -s shows them).
"""

from __future__ import annotations

import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from fourwia_bringup.graph import ros_args
from fourwia_bringup.lifecycle_manager import LifecycleError, LifecycleManager
from fourwia_bringup.options import CAN_PORT_BASE
from fourwia_bringup.ready import spin_once, wait_for_endpoints
from fourwia_msgs.msg import ControllerStatus, PlantTruth
from fourwia_ros import messages as m
from fourwia_ros.qos import DIAGNOSTICS_QOS, RECORD_QOS, SENSOR_QOS

pytestmark = pytest.mark.graph

PLANT = ('plant_node', 'fourwia_plant', 'plant_node')
DIAG = ('diagnosis_node', 'fourwia_diagnosis', 'diagnosis_node')
CTRL = ('controller_node', 'fourwia_ftc', 'controller_node')
RAMP_NM_PER_S = 2000.0           # the controller's default safe_ramp_nm_per_s
DT_S = 0.005                     # 200 Hz


def start(graph, node, **params) -> None:
    name, pkg, exe = node
    graph.start_node(name, pkg, exe, ros_args(params={'autostart': False, **params}))


def no_crash(graph):
    """A check for the manager and the waits: a process may end (exit 0, once finalized), none
    may die otherwise."""
    def check() -> None:
        bad = {n: rc for n, rc in graph.dead().items() if rc != 0}
        if bad:
            graph.check_alive()
    return check


def wait_until(probe, graph, cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        spin_once(probe, 0.02)
        no_crash(graph)()
        assert time.monotonic() < deadline, f'timed out after {timeout_s:g} s: {what}'


def spin_for(probe, graph, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        spin_once(probe, 0.02)
        no_crash(graph)()


class Listener:
    """Commands, controller status, truth and lifecycle statuses as the probe gets them."""

    def __init__(self, probe) -> None:
        self.cmd: list[tuple[int, np.ndarray]] = []
        self.status: dict[int, ControllerStatus] = {}
        self.sim_time = 0.0
        self.samples = 0
        self.lifecycle: dict[str, dict] = {}
        probe.create_subscription(
            JointState, '/wheel_torque_cmd',
            lambda msg: self.cmd.append((m.stamp_to_ns(msg.header.stamp),
                                         np.array(msg.effort))), RECORD_QOS)
        probe.create_subscription(
            ControllerStatus, '/controller/status',
            lambda msg: self.status.__setitem__(m.stamp_to_ns(msg.header.stamp), msg),
            RECORD_QOS)
        probe.create_subscription(PlantTruth, '/truth/plant', self.on_truth, RECORD_QOS)
        probe.create_subscription(JointState, '/wheel_states', self.on_sample, SENSOR_QOS)
        probe.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag,
                                  DIAGNOSTICS_QOS)

    def on_truth(self, msg) -> None:
        self.sim_time = max(self.sim_time, msg.sim_time)

    def on_sample(self, msg) -> None:
        self.samples += 1

    def on_diag(self, msg) -> None:
        for st in msg.status:
            if st.name.startswith('fourwia/lifecycle/'):
                self.lifecycle[st.hardware_id] = {
                    'level': st.level, 'message': st.message,
                    **{kv.key: kv.value for kv in st.values}}


def walk(manager, probe, graph, listener, name: str, labels, states) -> None:
    """Transitions by label; after each, get_state and the node's own status on /diagnostics
    must agree (a finalized node has ended its process: its last status says so)."""
    for label, state in zip(labels, states):
        manager.transition(name, label)
        if state != 'finalized':
            assert manager.get_state(name) == state, (name, label)
        wait_until(probe, graph, lambda s=state: listener.lifecycle.get(name, {}).get(
            'state') == s, 10.0, f'{name} says {state} on /diagnostics')


def test_nodes_walk_their_lifecycle_and_a_deactivated_controller_ramps_to_zero(probe, graph):
    listener = Listener(probe)
    start(graph, PLANT, scenario='straight-line', faults='none', duration_s=30.0)
    start(graph, DIAG, use_sim_time=True)
    start(graph, CTRL, use_sim_time=True)
    names = [n[0] for n in (DIAG, CTRL, PLANT)]
    manager = LifecycleManager(probe, names, lambda t: spin_once(probe, t), no_crash(graph))
    manager.wait_for_services()
    for name in names:
        assert manager.get_state(name) == 'unconfigured'
        walk(manager, probe, graph, listener, name, ['configure'], ['inactive'])
    # configured: the endpoints exist; nothing runs
    wait_for_endpoints(probe, {'/wheel_states': (1, 3), '/wheel_torque_cmd': (1, 2)}, 30.0,
                       check=no_crash(graph))
    walk(manager, probe, graph, listener, 'diagnosis_node', ['activate'], ['active'])
    walk(manager, probe, graph, listener, 'plant_node', ['activate'], ['active'])
    # An inactive controller sends no command: the plant's first sample stays unanswered (it
    # is published again after 1 s) and sim time does not move.
    wait_until(probe, graph, lambda: listener.samples > 0, 20.0, 'the first sample')
    spin_for(probe, graph, 2.5)
    assert listener.cmd == [] and listener.sim_time == 0.0, (len(listener.cmd),
                                                             listener.sim_time)
    assert listener.samples >= 2          # the plant asked again; nobody answered
    walk(manager, probe, graph, listener, 'controller_node', ['activate'], ['active'])
    wait_until(probe, graph, lambda: listener.sim_time > 2.0, 60.0, 'the run under way')
    # Deactivated mid-run: the next samples are answered with the last command ramped to zero
    # at 2000 N m/s (by the sample stamps), then nothing.
    walk(manager, probe, graph, listener, 'controller_node', ['deactivate'], ['inactive'])
    ramp_stamps = lambda: sorted(t for t, s in listener.status.items()   # noqa: E731
                                 if s.fallback == 'deactivated')
    wait_until(probe, graph, lambda: ramp_stamps() and all(
        np.all(e == 0.0) for t, e in listener.cmd if t == ramp_stamps()[-1]), 20.0,
        'the ramp to zero')
    n_cmd = len(listener.cmd)
    spin_for(probe, graph, 2.5)           # more than two resends of the plant
    assert len(listener.cmd) == n_cmd, 'a command after the ramp ended'
    # the plant stepped once on the last (zero) command, and waits since
    assert listener.sim_time == pytest.approx(ramp_stamps()[-1] * 1e-9 + DT_S, abs=1e-9)
    cmds = dict(listener.cmd)
    ramp = ramp_stamps()
    before = max(t for t in cmds if t < ramp[0])
    steps = [before] + ramp
    assert all(b - a == 5_000_000 for a, b in zip(steps, steps[1:])), steps
    start_nm = cmds[before]
    assert np.all(start_nm > 10.0), start_nm  # driving torque to ramp down
    rates = []
    for t in ramp:
        elapsed = (t - before) * 1e-9
        assert cmds[t] == pytest.approx(np.maximum(start_nm - RAMP_NM_PER_S * elapsed, 0.0),
                                        abs=1e-6), (elapsed, cmds[t], start_nm)
        prev = cmds[t - 5_000_000]
        moving = prev > 0.0
        if np.all(cmds[t][moving] > 0.0):
            rates.extend((prev[moving] - cmds[t][moving]) / DT_S)
    assert rates and np.allclose(rates, RAMP_NM_PER_S, rtol=1e-6), rates
    assert len(ramp) - 1 < start_nm.max() / (RAMP_NM_PER_S * DT_S) <= len(ramp) + 1e-6
    print(f'ramp: from {np.round(start_nm, 1)} N m to zero in {len(ramp)} samples '
          f'({len(ramp) * DT_S:.3f} s sim), rate {np.mean(rates):.1f} N m/s; then no command')
    # the rest of the walk: controller through cleanup (its interfaces released), all finalized
    walk(manager, probe, graph, listener, 'controller_node', ['cleanup'], ['unconfigured'])
    wait_until(probe, graph, lambda: probe.count_publishers('/wheel_torque_cmd') == 0, 10.0,
               'the command publisher released')
    for name in ('plant_node', 'diagnosis_node'):
        walk(manager, probe, graph, listener, name, ['deactivate'], ['inactive'])
    for name in names:
        walk(manager, probe, graph, listener, name, ['shutdown'], ['finalized'])
    for name in names:   # a finalized node ends its process, exit code 0
        assert graph.processes[name].popen.wait(20) == 0, graph.processes[name].tail()


def _param(name: str, value: float) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                     double_value=value))


def test_a_refused_parameter_leaves_the_node_unconfigured_and_says_why(probe, graph):
    listener = Listener(probe)
    start(graph, CTRL, **{'smc.k': [-1.0, 0.5, 1.0]})
    graph.start_node('controller_b', 'fourwia_ftc', 'controller_node', ros_args(
        params={'autostart': False, 'alloc.u_min': 20.0}) + ['-r', '__node:=controller_b'])
    manager = LifecycleManager(probe, ['controller_node', 'controller_b'],
                               lambda t: spin_once(probe, t), no_crash(graph))
    manager.wait_for_services()
    for name, reason in (('controller_node', 'smc_k must be >= 0'),
                         ('controller_b', 'u_min 20.0 must be below u_max 10.0')):
        with pytest.raises(LifecycleError) as err:
            manager.transition(name, 'configure')
        assert reason in str(err.value) and 'now unconfigured' in str(err.value), err.value
        assert manager.get_state(name) == 'unconfigured'
        wait_until(probe, graph, lambda r=reason, n=name: r in listener.lifecycle.get(n, {}).get(
            'last_error', ''), 10.0, f'{name} saying why on /diagnostics')
        status = listener.lifecycle[name]
        assert status['level'] == b'\x02' and status['state'] == 'unconfigured'
        assert status['last_transition'] == 'configure' and status['last_result'] == 'failure'
        print(f'{name}: {status["message"]}')
        assert reason in graph.processes[name].stderr_text()   # and in its log
    # Unconfigured, a gain may be changed (configured, the gains are fixed); the next configure
    # reads and checks it again.
    client = probe.create_client(SetParameters, '/controller_b/set_parameters')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(SetParameters.Request(parameters=[_param('alloc.u_min', 0.0)]))
    wait_until(probe, graph, future.done, 10.0, 'set_parameters')
    assert future.result().results[0].successful, future.result().results[0].reason
    manager.transition('controller_b', 'configure')
    assert manager.get_state('controller_b') == 'inactive'
    wait_until(probe, graph, lambda: listener.lifecycle['controller_b']['last_error'] == '',
               10.0, 'the error cleared')
    # A transition the state machine has no edge for is refused; the node stays up.
    request = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE))
    client = probe.create_client(ChangeState, '/controller_node/change_state')
    future = client.call_async(request)
    wait_until(probe, graph, future.done, 10.0, 'activate from unconfigured')
    assert not future.result().success
    assert manager.get_state('controller_node') == 'unconfigured'
    assert manager.take_down() == {}
    for name in ('controller_node', 'controller_b'):
        assert graph.processes[name].popen.wait(20) == 0, graph.processes[name].tail()


def test_can_bridge_and_can_vehicle_walk_their_lifecycle(probe, graph, domain_id):
    """Realtime, no controller: the bridge publishes samples only while active."""
    listener = Listener(probe)
    bus = {'port': CAN_PORT_BASE + domain_id}
    graph.start_node('can_bridge_node', 'fourwia_can', 'can_bridge_node',
                     ros_args(params={'autostart': False, **bus}))
    graph.start_node('can_vehicle', 'fourwia_plant', 'can_vehicle', ros_args(params={
        'autostart': False, 'clock_mode': 'realtime', 'scenario': 'straight-line',
        'faults': 'none', 'duration_s': 60.0, **bus}))
    names = ['can_bridge_node', 'can_vehicle']
    manager = LifecycleManager(probe, names, lambda t: spin_once(probe, t), no_crash(graph))
    manager.wait_for_services()
    for name in names:
        assert manager.get_state(name) == 'unconfigured'
        walk(manager, probe, graph, listener, name, ['configure'], ['inactive'])
    walk(manager, probe, graph, listener, 'can_vehicle', ['activate'], ['active'])
    spin_for(probe, graph, 1.0)
    assert listener.samples == 0            # frames on the bus, but the bridge is inactive
    walk(manager, probe, graph, listener, 'can_bridge_node', ['activate'], ['active'])
    wait_until(probe, graph, lambda: listener.samples > 50, 20.0, 'samples through CAN')
    walk(manager, probe, graph, listener, 'can_bridge_node', ['deactivate'], ['inactive'])
    spin_for(probe, graph, 0.3)
    n = listener.samples
    spin_for(probe, graph, 1.0)
    assert listener.samples == n, 'an inactive bridge published'
    walk(manager, probe, graph, listener, 'can_vehicle', ['deactivate'], ['inactive'])
    for name in names:
        walk(manager, probe, graph, listener, name, ['shutdown'], ['finalized'])
        assert graph.processes[name].popen.wait(20) == 0, graph.processes[name].tail()


def test_manager_executable_takes_the_graph_down_when_a_node_stops_answering(probe, graph):
    start(graph, PLANT, scenario='straight-line', faults='none', duration_s=60.0)
    start(graph, DIAG, use_sim_time=True)
    start(graph, CTRL, use_sim_time=True)
    listener = Listener(probe)
    graph.start_node('manager', 'fourwia_bringup', 'lifecycle_manager', ros_args(params={
        'node_names': ['diagnosis_node', 'controller_node', 'plant_node'],
        'answer_timeout_s': 2.0, 'diagnostics_timeout_s': 3.0}))
    wait_until(probe, graph, lambda: listener.sim_time > 1.0, 60.0, 'the run under way')
    graph.signal('diagnosis_node', signal.SIGSTOP)     # alive, but answers nothing
    graph.expect_exit('diagnosis_node', -9)
    graph.expect_exit('manager', 1)           # a node failed: the manager says so
    t_stop = time.monotonic()
    try:
        assert graph.processes['manager'].popen.wait(40) == 1
        seen_s = time.monotonic() - t_stop
        for name in ('controller_node', 'plant_node'):
            assert graph.processes[name].popen.wait(20) == 0, graph.processes[name].tail()
    finally:
        graph.signal('diagnosis_node', signal.SIGKILL)
    err = graph.processes['manager'].stderr_text()
    assert '/diagnosis_node: failed:' in err, err
    down = [line for line in err.splitlines() if ': deactivate -> inactive' in line]
    assert [line.split(': deactivate')[0].split()[-1] for line in down] == \
        ['/controller_node', '/plant_node'], down
    print(f'stopped node seen and the graph down in {seen_s:.1f} s: '
          + next(line for line in err.splitlines() if 'failed:' in line).split('] ')[-1])
