"""Robustness of the node graph (issue 9), through the installed executables over DDS.

* invalid parameters: refused at start (one line, exit 2, no traceback) and at run time through
  the parameter services (rcl_interfaces SetParameters), with the reason returned;
* malformed and extreme messages published into a running lockstep graph: every node stays up,
  no command leaves [k0 u_min, k0 u_max], no fault is declared on a healthy run, nothing the nodes
  publish is lost;
* node failures in realtime: the controller killed (the plant's safe command within its timeout)
  and restarted (control resumes, the late joiner gets the latched diagnosis at once, the run
  ends on the path); the diagnosis killed (the controller goes on with its last estimates and
  says so) and restarted (fresh estimates are used).

The figures each test measured are printed (pytest -s shows them).
"""

from __future__ import annotations

import math
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool

from fourwia_bringup.graph import ros_args
from fourwia_bringup.ready import spin_once, wait_for_endpoints
from fourwia_msgs.msg import ControllerStatus, DriverReference, FaultDiagnosis, PlantTruth
from fourwia_msgs.srv import InjectFault
from fourwia_ros import messages as m
from fourwia_ros.base_node import COUNTS_MARKER
from fourwia_ros.qos import DIAGNOSIS_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, RECORD_QOS, SENSOR_QOS

pytestmark = pytest.mark.graph

PLANT = ('fourwia_plant', 'plant_node')
DIAG = ('fourwia_diagnosis', 'diagnosis_node')
CTRL = ('fourwia_ftc', 'controller_node')
K0, U_MIN, U_MAX = 30.0, 0.0, 10.0
# the probe publishes commands transient local, as the controller does (the diagnosis node
# subscribes to them transient local)
CMD_QOS = DIAGNOSIS_QOS


def start(graph, node, name=None, **params):
    pkg, exe = node
    return graph.start_node(name or exe, pkg, exe, ros_args(params=params))


def wait_until(probe, graph, cond, timeout_s, what, alive=True):
    deadline = time.monotonic() + timeout_s
    while not cond():
        spin_once(probe, 0.02)
        if alive:
            graph.check_alive()
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}')


def call(probe, graph, srv_type, name, request, timeout_s=30.0):
    client = probe.create_client(srv_type, name)
    wait_until(probe, graph, client.service_is_ready, timeout_s, f'service {name}')
    future = client.call_async(request)
    wait_until(probe, graph, future.done, timeout_s, f'answer of {name}')
    probe.destroy_client(client)
    return future.result()


def change_state(probe, graph, node: str, label: str) -> None:
    """A lifecycle transition of a managed node started with autostart:=false."""
    request = ChangeState.Request(transition=Transition(label=label))
    assert call(probe, graph, ChangeState, f'/{node}/change_state', request).success, label


def published_counts(proc) -> dict:
    import json

    for line in proc.stdout_text().splitlines():
        if line.startswith(COUNTS_MARKER):
            return json.loads(line[len(COUNTS_MARKER):])
    return {}


# ------------------------------------------------------------------ parameters

START_REFUSALS = [
    ('bad_scenario', PLANT, {'scenario': 'no-such-road'}, "unknown scenario 'no-such-road'"),
    ('neg_mass', PLANT, {'vehicle.m_sprung_kg': -600.0}, 'm_sprung_kg must be > 0'),
    ('slow_rate', PLANT, {'rate_hz': 5.0}, 'rate_hz = 5.0 is below 10'),
    ('neg_gain', CTRL, {'smc.k': [-1.0, 0.5, 1.0]}, 'smc_k must be >= 0'),
    ('umin_gt_umax', CTRL, {'alloc.u_min': 20.0}, 'u_min 20.0 must be below u_max 10.0'),
    ('bad_mode', CTRL, {'mode': 'turbo'}, "mode = 'turbo' is not one of"),
    ('neg_observer', DIAG, {'observer.l_nms_per_rad': -90.0}, 'l_nms_per_rad must be > 0'),
    ('zero_inertia', DIAG, {'vehicle.i_w_kgm2': 0.0}, 'i_w_kgm2 must be > 0'),
]


def test_invalid_parameters_are_refused_at_start_with_one_line(graph):
    for name, node, params, _ in START_REFUSALS:
        start(graph, node, name, **params)
        graph.expect_exit(name, 2)
    graph.start_node('bad_params_file', *CTRL,
                     ['--ros-args', '--params-file', '/nonexistent.yaml'])
    graph.expect_exit('bad_params_file', 2)
    cases = [(n, r) for n, _, _, r in START_REFUSALS] + [('bad_params_file', 'params file')]
    for name, reason in cases:
        proc = graph.processes[name]
        assert proc.popen.wait(60) == 2, proc.tail()
        err = proc.stderr_text()
        fatal = [line for line in err.splitlines() if line.startswith('[fatal]')]
        assert len(fatal) == 1 and reason in fatal[0], (name, err)
        assert 'Traceback' not in err, err
        print(f'{name}: {fatal[0]}')


def param(name, value) -> Parameter:
    v = ParameterValue()
    if isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, list):
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, value
    else:
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
    return Parameter(name=name, value=v)


RUNTIME = [
    # node, parameter, value, accepted, part of the reason
    ('controller_node', 'state_timeout_s', -1.0, False, 'below'),
    ('controller_node', 'safe_ramp_nm_per_s', 0.0, False, 'below'),
    ('controller_node', 'smc.k', [-1.0, 0.5, 1.0], False, 'smc_k must be >= 0'),
    ('controller_node', 'smc.k', [2.0, 0.5, 1.0], False, 'fixed while running'),
    ('controller_node', 'mode', 'open-loop', False, 'read-only'),
    ('controller_node', 'state_timeout_s', 0.2, True, ''),
    ('diagnosis_node', 'observer.l_nms_per_rad', -1.0, False, 'must be > 0'),
    ('diagnosis_node', 'model.d0_n', 30.0, False, 'fixed while running'),
    ('diagnosis_node', 'input_timeout_s', 0.5, True, ''),
    ('plant_node', 'command_timeout_s', 0.0, False, 'below'),
    ('plant_node', 'scenario', 'lane-change', False, 'read-only'),
    ('plant_node', 'vehicle.m_sprung_kg', -1.0, False, 'read-only'),
    ('plant_node', 'safe_ramp_nm_per_s', 500.0, True, ''),
]


def test_invalid_parameters_are_refused_at_runtime_with_the_reason(probe, graph):
    start(graph, PLANT, autostart=False)
    start(graph, DIAG)
    start(graph, CTRL)
    change_state(probe, graph, 'plant_node', 'configure')   # parameters declared, not running
    for node, name, value, ok, reason in RUNTIME:
        result = call(probe, graph, SetParameters, f'/{node}/set_parameters',
                      SetParameters.Request(parameters=[param(name, value)])).results[0]
        assert result.successful == ok, (node, name, value, result.reason)
        assert reason in result.reason, (node, name, result.reason)
        print(f'{node} {name} := {value}: {"accepted" if ok else "refused: " + result.reason}')
    got = call(probe, graph, GetParameters, '/controller_node/get_parameters',
               GetParameters.Request(names=['state_timeout_s', 'smc.k', 'mode']))
    assert got.values[0].double_value == 0.2
    assert list(got.values[1].double_array_value) == [1.5, 0.5, 1.0]
    assert got.values[2].string_value == 'ftc'
    graph.check_alive()


# ------------------------------------------------------------------ malformed input

class Probe:
    """Records what the nodes publish (their own frame ids) and injects bad messages."""

    def __init__(self, node) -> None:
        self.node = node
        self.truth: dict[int, PlantTruth] = {}
        self.truth_wall: dict[int, float] = {}    # stamp -> when the probe got it
        self.cmd: list[tuple[int, list]] = []
        self.status: list[ControllerStatus] = []
        self.diag: list[FaultDiagnosis] = []
        self.diagnostics: dict[str, object] = {}
        self.done = False
        self.received = {'/truth/plant': 0, '/wheel_torque_cmd': 0, '/fault_diagnosis': 0,
                         '/controller/status': 0}
        self.subs = {}

        def on_truth(msg):
            stamp = m.stamp_to_ns(msg.header.stamp)
            self.truth[stamp] = msg
            self.truth_wall[stamp] = time.monotonic()
            self.received['/truth/plant'] += 1

        def on_cmd(msg):
            if msg.header.frame_id == 'fuzz':
                return
            self.received['/wheel_torque_cmd'] += 1
            self.cmd.append((m.stamp_to_ns(msg.header.stamp), list(msg.effort),
                             time.monotonic()))

        def on_status(msg):
            self.received['/controller/status'] += 1
            self.status.append((msg, time.monotonic()))

        def on_diag(msg):
            if msg.header.frame_id == 'fuzz':
                return
            self.received['/fault_diagnosis'] += 1
            self.diag.append((msg, time.monotonic()))

        def on_diagnostics(msg):
            for st in msg.status:
                self.diagnostics[st.name] = (st, time.monotonic())

        def on_done(msg):
            self.done = self.done or msg.data

        self.subs['/truth/plant'] = node.create_subscription(PlantTruth, '/truth/plant',
                                                             on_truth, RECORD_QOS)
        self.subs['/wheel_torque_cmd'] = node.create_subscription(
            JointState, '/wheel_torque_cmd', on_cmd, RECORD_QOS)
        self.subs['/controller/status'] = node.create_subscription(
            ControllerStatus, '/controller/status', on_status, RECORD_QOS)
        dq = type(DIAGNOSIS_QOS)(history=DIAGNOSIS_QOS.history, depth=1000,
                                 reliability=DIAGNOSIS_QOS.reliability,
                                 durability=DIAGNOSIS_QOS.durability)
        self.subs['/fault_diagnosis'] = node.create_subscription(
            FaultDiagnosis, '/fault_diagnosis', on_diag, dq)
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics,
                                 DIAGNOSTICS_QOS)
        node.create_subscription(Bool, '/plant/done', on_done, LATCHED_QOS)
        self.pub = {
            'wheel_states': node.create_publisher(JointState, '/wheel_states', SENSOR_QOS),
            'odom': node.create_publisher(Odometry, '/odom', SENSOR_QOS),
            'imu': node.create_publisher(Imu, '/imu', SENSOR_QOS),
            'reference': node.create_publisher(DriverReference, '/driver/reference',
                                               SENSOR_QOS),
            'cmd': node.create_publisher(JointState, '/wheel_torque_cmd', CMD_QOS),
            'diag': node.create_publisher(FaultDiagnosis, '/fault_diagnosis', DIAGNOSIS_QOS),
        }
        self.injected: dict[str, int] = {}

    def matched(self) -> bool:
        return all(s.get_publisher_count() > 0 for s in self.subs.values()) and all(
            p.get_subscription_count() > 0 for p in self.pub.values())

    def values(self, status_name: str) -> dict:
        st = self.diagnostics[status_name][0]
        return {kv.key: kv.value for kv in st.values}

    # -- the catalogue of bad messages: (name, topic key, builder(now_ns, truth) -> message)
    def inject(self, rng) -> None:
        now = max(self.truth) if self.truth else 0
        truth = self.truth.get(now)
        name, key, build = BAD[int(rng.integers(len(BAD)))]
        stamp_choice = rng.random()
        t_ns = now if stamp_choice < 0.6 else now + 5_000_000   # current or next sample
        msg = build(t_ns, truth)
        if hasattr(msg, 'header') and msg.header.frame_id == '':
            msg.header.frame_id = 'fuzz'
        self.pub[key].publish(msg)
        self.injected[name] = self.injected.get(name, 0) + 1


def _sensors(t_ns, truth):
    from fourwia_model.contracts import SensorSample

    omega = np.array(truth.omega) if truth is not None else np.full(4, 40.0)
    s = SensorSample(t_s=t_ns * 1e-9, omega_radps=omega, vx_mps=truth.vx if truth else 13.0,
                     vy_mps=0.0, yaw_rate_radps=truth.yaw_rate if truth else 0.0, ax_mps2=0.0,
                     ay_mps2=0.0, delta_rad=truth.road_wheel_angle if truth else 0.0)
    js, odom, imu = m.encode_sensors(s, t_ns, [0.0] * 4)
    for msg in (js, odom, imu):
        msg.header.frame_id = 'fuzz'
    return js, odom, imu


def _ws(mutate):
    def build(t_ns, truth):
        js = _sensors(t_ns, truth)[0]
        js.position, js.velocity = list(js.position), list(js.velocity)
        mutate(js, t_ns)
        return js
    return build


def _odom(mutate):
    def build(t_ns, truth):
        o = _sensors(t_ns, truth)[1]
        mutate(o, t_ns)
        return o
    return build


def _imu(mutate):
    def build(t_ns, truth):
        i = _sensors(t_ns, truth)[2]
        mutate(i, t_ns)
        return i
    return build


def _ref(v, d):
    def build(t_ns, truth):
        r = DriverReference(desired_speed=v, road_wheel_angle=d)
        r.header.stamp = m.ns_to_stamp(t_ns)
        return r
    return build


def _cmd(mutate):
    def build(t_ns, truth):
        c = m.encode_command([90.0] * 4, t_ns)
        c.header.frame_id = 'fuzz'
        c.effort = list(c.effort)
        mutate(c, t_ns)
        return c
    return build


def _diag(mutate):
    def build(t_ns, truth):
        d = FaultDiagnosis(mu_hat=[0.8] * 4, k_hat=[K0] * 4, k_nominal=[K0] * 4,
                           faulty=[False, False, False, True], isolated_wheel=3)
        d.header.stamp = m.ns_to_stamp(t_ns)
        d.header.frame_id = 'fuzz'
        mutate(d, t_ns)
        return d
    return build


def _set(obj, path, value):
    *head, last = path.split('.')
    for p in head:
        obj = getattr(obj, p)
    setattr(obj, last, value)


BAD = [
    ('ws_nan', 'wheel_states', _ws(lambda j, t: j.velocity.__setitem__(2, math.nan))),
    ('ws_inf_steer', 'wheel_states', _ws(lambda j, t: j.position.__setitem__(4, math.inf))),
    ('ws_short', 'wheel_states', _ws(lambda j, t: setattr(j, 'velocity', j.velocity[:3]))),
    ('ws_unknown_joint', 'wheel_states', _ws(lambda j, t: (
        setattr(j, 'name', list(j.name) + ['wheel_zz']), j.velocity.append(1.0),
        j.position.append(0.0)))),
    ('ws_missing_joint', 'wheel_states', _ws(lambda j, t: (
        setattr(j, 'name', list(j.name)[1:]), setattr(j, 'velocity', j.velocity[1:]),
        setattr(j, 'position', j.position[1:])))),
    ('ws_repeated_joint', 'wheel_states', _ws(lambda j, t: setattr(
        j, 'name', ['wheel_fl'] * 5))),
    ('ws_huge', 'wheel_states', _ws(lambda j, t: j.velocity.__setitem__(0, 1e6))),
    # valid-looking, at the current stamp, but a 300 rad/s jump: the rate check refuses it
    ('ws_jump', 'wheel_states', _ws(lambda j, t: j.velocity.__setitem__(
        3, min(j.velocity[3] + 300.0, 399.0)))),
    ('ws_bad_nanosec', 'wheel_states', _ws(lambda j, t: setattr(
        j.header.stamp, 'nanosec', 2_000_000_000))),
    ('ws_negative_sec', 'wheel_states', _ws(lambda j, t: setattr(j.header.stamp, 'sec', -5))),
    ('ws_future', 'wheel_states', _ws(lambda j, t: setattr(
        j.header, 'stamp', m.ns_to_stamp(t + 100 * 10**9)))),
    ('ws_backwards', 'wheel_states', _ws(lambda j, t: setattr(
        j.header, 'stamp', m.ns_to_stamp(max(t - 500_000_000, 0))))),
    ('odom_nan', 'odom', _odom(lambda o, t: _set(o, 'twist.twist.linear.x', math.nan))),
    ('odom_zero_quaternion', 'odom', _odom(lambda o, t: _set(o, 'pose.pose.orientation.w',
                                                             0.0))),
    ('odom_fast', 'odom', _odom(lambda o, t: _set(o, 'twist.twist.linear.x', 1e3))),
    ('odom_vx_jump', 'odom', _odom(lambda o, t: _set(o, 'twist.twist.linear.x', 60.0))),
    ('imu_inf', 'imu', _imu(lambda i, t: _set(i, 'linear_acceleration.y', -math.inf))),
    ('imu_yaw', 'imu', _imu(lambda i, t: _set(i, 'angular_velocity.z', 50.0))),
    ('ref_nan', 'reference', _ref(math.nan, 0.0)),
    ('ref_huge', 'reference', _ref(15.0, 3.0)),
    ('cmd_nan', 'cmd', _cmd(lambda c, t: c.effort.__setitem__(1, math.nan))),
    ('cmd_huge', 'cmd', _cmd(lambda c, t: c.effort.__setitem__(0, 1e7))),
    ('cmd_names', 'cmd', _cmd(lambda c, t: setattr(c, 'name', ['a', 'b', 'c', 'd']))),
    ('cmd_length', 'cmd', _cmd(lambda c, t: setattr(c, 'effort', c.effort[:2]))),
    ('cmd_bad_stamp', 'cmd', _cmd(lambda c, t: setattr(c.header.stamp, 'nanosec',
                                                       3_000_000_000))),
    ('diag_nan', 'diag', _diag(lambda d, t: setattr(d, 'k_hat', [math.nan] * 4))),
    ('diag_mu', 'diag', _diag(lambda d, t: setattr(d, 'mu_hat', [7.0] * 4))),
    ('diag_k', 'diag', _diag(lambda d, t: setattr(d, 'k_hat', [K0, K0, K0, 1e5]))),
    ('diag_wheel', 'diag', _diag(lambda d, t: setattr(d, 'isolated_wheel', 9))),
    ('diag_future', 'diag', _diag(lambda d, t: setattr(d.header, 'stamp',
                                                       m.ns_to_stamp(t + 50 * 10**9)))),
]


def test_malformed_and_extreme_messages_into_a_lockstep_graph(probe, graph):
    duration = 3.0
    start(graph, PLANT, scenario='j-turn', faults='none', duration_s=duration, autostart=False)
    start(graph, DIAG, use_sim_time=True)
    start(graph, CTRL, use_sim_time=True)
    rec = Probe(probe)
    change_state(probe, graph, 'plant_node', 'configure')
    # the probe publishes on every input topic and listens to the outputs
    wait_for_endpoints(probe, {'/wheel_states': (2, 2), '/odom': (2, 2), '/imu': (2, 2),
                               '/driver/reference': (2, 1), '/wheel_torque_cmd': (2, 2),
                               '/fault_diagnosis': (2, 2)}, 60.0, check=graph.check_alive)
    wait_until(probe, graph, rec.matched, 30.0, 'probe matched')
    change_state(probe, graph, 'plant_node', 'activate')     # the run starts
    rng = np.random.default_rng(9)
    t0 = time.monotonic()
    bad_faults = 0
    while not rec.done:
        rec.inject(rng)
        spin_once(probe, 0.002)
        graph.check_alive()
        if len(rec.truth) in (100, 300) and bad_faults < 3 * (1 + (len(rec.truth) > 100)):
            for req in (InjectFault.Request(wheel='xx', gain_factor=0.5),
                        InjectFault.Request(wheel='rr', gain_factor=math.nan),
                        InjectFault.Request(wheel='fl', gain_factor=2.0)):
                assert not call(probe, graph, InjectFault, '/plant_node/inject_fault',
                                req).accepted
                bad_faults += 1
        assert time.monotonic() - t0 < 120.0, f'run stuck at {len(rec.truth)} samples'
    wall = time.monotonic() - t0
    wait_until(probe, graph, lambda: len({t for t, _, _ in rec.cmd}) >= len(rec.truth), 10.0,
               'the last commands')
    end = time.monotonic() + 1.5          # one more round of /diagnostics (1 Hz)
    while time.monotonic() < end:
        spin_once(probe, 0.02)
    graph.check_alive()
    codes = graph.stop()
    assert codes == {'plant_node': 0, 'diagnosis_node': 0, 'controller_node': 0}

    n = int(round(duration / 0.005))
    stamps = sorted(rec.truth)
    assert len(stamps) == n + 1 and stamps[-1] == m.s_to_ns(duration)
    efforts = np.array([e for _, e, _ in rec.cmd])
    assert np.all(np.isfinite(efforts))
    assert efforts.min() >= K0 * U_MIN and efforts.max() <= K0 * U_MAX
    # every sample was answered (the final one too, though the plant has stopped)
    assert {t for t, _, _ in rec.cmd} == set(stamps)
    # the plant applied only good commands, within the motor range
    torque = np.array([list(t.torque) for t in rec.truth.values()])
    assert torque.min() >= -1e-9 and torque.max() <= K0 * U_MAX + 1e-9
    # healthy run: no fault, ever
    assert not any(any(d.faulty) or d.isolated_wheel != -1 for d, _ in rec.diag)
    assert 'FAULT' not in graph.processes['diagnosis_node'].stderr_text()
    # refused, counted per kind, on /diagnostics, and logged once per episode (no flood)
    injected = sum(rec.injected.values())
    refused = {}
    for status, node in (('fourwia/plant', 'plant_node'),
                         ('fourwia/diagnosis/inputs', 'diagnosis_node'),
                         ('fourwia/controller', 'controller_node')):
        values = rec.values(status)
        refused[node] = {k[len('refused_'):]: int(v) for k, v in values.items()
                         if k.startswith('refused_')}
        warn_lines = graph.processes[node].stderr_text().count('[WARN]')
        assert sum(refused[node].values()) > 0 and warn_lines <= 40, (node, warn_lines)
        print(f'{node}: refused {refused[node]}, {warn_lines} WARN lines')
    assert {'non_finite', 'implausible', 'bad_length', 'bad_names', 'bad_stamp'} <= set(
        refused['plant_node'])
    for node in ('diagnosis_node', 'controller_node'):
        assert {'non_finite', 'bad_length', 'unknown_names', 'bad_names', 'implausible',
                'bad_stamp', 'stamp_future', 'stamp_backwards'} <= set(refused[node]), node
    # messages lost: what each node says it published, against what the probe received
    lost = {}
    for node, topics in (('plant_node', ['/truth/plant']),
                         ('diagnosis_node', ['/fault_diagnosis']),
                         ('controller_node', ['/wheel_torque_cmd', '/controller/status'])):
        counts = published_counts(graph.processes[node])
        for topic in topics:
            lost[topic] = counts[topic] - rec.received[topic]
    assert lost == dict.fromkeys(lost, 0), lost
    safe = sum(1 for s, _ in rec.status if s.safe_mode)
    cannot_tell = sum(1 for d, _ in rec.diag if not d.inputs_valid)
    print(f'lockstep fuzz: {injected} bad messages of {len(rec.injected)} kinds '
          f'({rec.injected}) + {bad_faults} bad ~/inject_fault calls in {wall:.1f} s; '
          f'{n} samples, {len(rec.cmd)} commands in [{efforts.min():.1f}, {efforts.max():.1f}] '
          f'N m, {safe} safe-command cycles, {cannot_tell} "cannot tell" diagnoses, lost {lost}')


# ------------------------------------------------------------------ node failures (realtime)

@pytest.mark.slow   # realtime restart on 2 cores: passes alone, flaky inside the suite (issue 15)
def test_realtime_kill_and_restart_controller_and_diagnosis(probe, graph):
    # 100 Hz: on this shared 2-core machine a 200 Hz realtime graph fell behind (848 of 1000
    # samples answered in a 5 s straight-line run, rr not found); at 100 Hz every sample was
    # answered and rr found at 2.18 s (2.155 s in-process at 200 Hz). A node process takes
    # 2-4 s here to start, and two restarts must fit in the run (about 12 s of it here): 20 s
    # leaves room for a slower machine.
    duration = 20.0
    rate = 100.0
    common = {'rate_hz': rate}
    # The driver corrects the path (eq. 47, 1 s lag): the controller alone holds the yaw rate,
    # not the lateral position, so a heading error left by a transient would drift on.
    start(graph, PLANT, scenario='straight-line', clock_mode='realtime', duration_s=duration,
          autostart=False, driver_lag_s=1.0, **common)
    start(graph, DIAG, **common)
    start(graph, CTRL, **common)
    rec = Probe(probe)
    change_state(probe, graph, 'plant_node', 'configure')
    wait_for_endpoints(probe, {'/wheel_states': (2, 2), '/wheel_torque_cmd': (2, 2),
                               '/fault_diagnosis': (2, 2)}, 60.0, check=graph.check_alive)
    wait_until(probe, graph, rec.matched, 30.0, 'probe matched')
    change_state(probe, graph, 'plant_node', 'activate')     # the run starts

    def sim_time():
        return max((t.sim_time for t in rec.truth.values()), default=0.0)

    def newest():
        return rec.truth[max(rec.truth)]

    phases = []

    def phase(name):
        t = newest()
        phases.append(f'{name} t={t.sim_time:.2f} y={t.y:+.3f} vx={t.vx:.2f}')

    # --- kill the controller once the rr fault (2 s) has been found and compensated
    wait_until(probe, graph, lambda: sim_time() >= 2.6, 60.0, 'sim time 2.6 s')
    assert any(d.faulty[3] for d, _ in rec.diag), 'rr not flagged by 2.6 s'
    phase('controller killed')
    graph.expect_exit('controller_node', -9)
    graph.signal('controller_node', signal.SIGKILL)
    t_kill = time.monotonic()
    graph.processes['controller_node'].popen.wait(10)
    wait_until(probe, graph, lambda: rec.diagnostics.get('fourwia/plant', (0, 0))[1] > t_kill
               and rec.values('fourwia/plant')['safe_entries'] != '0', 10.0,
               'plant reports its safe command', alive=False)
    wait_until(probe, graph, lambda: max(newest().torque) < 1.0, 10.0, 'torque at zero',
               alive=False)
    plant_diag = rec.values('fourwia/plant')
    last_cmd_stamp = max(t for t, _, _ in rec.cmd)
    after = sorted((t for s, t in rec.truth.items() if s > last_cmd_stamp),
                   key=lambda t: t.sim_time)
    zero = next(t for t in after if max(t.torque) < 1.0)
    ramp_s = zero.sim_time - after[0].sim_time
    zero_after_s = (m.stamp_to_ns(zero.header.stamp) - last_cmd_stamp) * 1e-9
    torque_at_kill = max(after[0].torque)

    # --- restart it: control resumes with the latched diagnosis at once (late joiner)
    phase('controller restarted')
    n_status = len(rec.status)
    start(graph, CTRL, 'controller_node', **common)
    t_restart = time.monotonic()
    wait_until(probe, graph, lambda: sum(not s.safe_mode for s, _ in rec.status[n_status:])
               > 20, 30.0, 'control resumed')
    restart_ready_s = rec.status[n_status][1] - t_restart
    wait_until(probe, graph, lambda: max(newest().torque) > 5.0, 10.0, 'torque back')
    wait_until(probe, graph, lambda: any(math.isfinite(s.diagnosis_age)
                                         for s, _ in rec.status[n_status:]), 10.0,
               'a diagnosis at the restarted controller')
    new = [s for s, _ in rec.status[n_status:]]
    k_first = next(k for k, s in enumerate(new) if math.isfinite(s.diagnosis_age))
    first = new[k_first]
    first_age = first.diagnosis_age
    # the late joiner gets the newest latched diagnosis (not the oldest of the history, up to
    # 1 s older), and from then on knows rr is out. "Newest" = of those the diagnosis node had
    # published when the plant sent the sample answered: right after a node start on this
    # 2-core machine the diagnosis itself can run 0.2-1 s behind the plant for a while (seen
    # with the code before and after the package restructure alike), which no controller can
    # make up for. Publish times: the probe's receipt times of the two long-lived streams.
    sample_ns = m.stamp_to_ns(first.header.stamp)
    sent_wall = rec.truth_wall.get(sample_ns, math.inf)
    published = [m.stamp_to_ns(d.header.stamp) for d, t in rec.diag if t <= sent_wall]
    diag_lag_s = max(0.0, (sample_ns - max(published)) * 1e-9) if published else 0.0
    assert first_age < 0.1 + diag_lag_s, (diag_lag_s, [s.diagnosis_age
                                                        for s in new[:k_first + 5]])
    assert all(s.gains_used[3] < 0.5 * K0 for s in new[k_first:] if not s.safe_mode), [
        (round(s.diagnosis_age, 3), s.safe_mode, s.fallback[:20], round(s.gains_used[3], 1))
        for s in new[k_first:k_first + 40]] + [(d.faulty[3], round(d.k_hat[3], 1), d.inputs_valid)
                                                for d, t in rec.diag if t > t_restart][:30]
    dead_sim_s = newest().sim_time - after[0].sim_time

    # --- kill the diagnosis: the controller goes on with its last estimates and says so
    phase('diagnosis killed')
    graph.expect_exit('diagnosis_node', -9)
    graph.signal('diagnosis_node', signal.SIGKILL)
    t_dkill = time.monotonic()
    graph.processes['diagnosis_node'].popen.wait(10)
    wait_until(probe, graph, lambda: time.monotonic() - t_dkill > 1.0, 5.0, 'diag dead',
               alive=False)
    during = [s for s, t in rec.status if t > t_dkill + 0.3]
    # no fresh estimate while it is dead; the controller keeps controlling (a cycle may still go
    # to the safe command when the machine is so loaded that a *state* sample comes late)
    assert during and all(s.diagnosis_age > 0.1 for s in during)
    controlled = [s for s in during if not s.safe_mode]
    assert len(controlled) >= 0.8 * len(during), (len(controlled), len(during))
    assert all(s.gains_used[3] < 0.5 * K0 for s in controlled)   # last estimates: rr still out
    # its 1 Hz health report says so (one report computed before the last, late diagnoses of
    # the killed node had aged past diagnosis_timeout_s may still say 'ok')
    wait_until(probe, graph, lambda: rec.diagnostics.get('fourwia/controller', (0, 0))[1]
               > t_dkill + 0.2 and 'last estimates' in
               rec.diagnostics['fourwia/controller'][0].message, 5.0,
               'controller /diagnostics on the last estimates', alive=False)
    ctrl_diag = rec.diagnostics['fourwia/controller'][0]
    assert 'diagnosis' in ctrl_diag.message and 'last estimates' in ctrl_diag.message, \
        ctrl_diag.message
    assert 'controlling on the last estimates' in graph.processes['controller_node'] \
        .stderr_text()

    # --- restart it: fresh estimates are used
    phase('diagnosis restarted')
    start(graph, DIAG, 'diagnosis_node', **common)
    t_drestart = time.monotonic()
    wait_until(probe, graph, lambda: rec.done or any(
        s.diagnosis_age < 0.1 for s, t in rec.status if t > t_drestart), 30.0,
        'fresh diagnosis used')
    fresh = [(s, t) for s, t in rec.status if t > t_drestart and s.diagnosis_age < 0.1]
    assert fresh, 'the run ended before the restarted diagnosis was used'
    fresh_after_s = fresh[0][1] - t_drestart
    phase('fresh diagnosis used')
    wait_until(probe, graph, lambda: rec.done, 60.0, 'end of the run')
    phase('end')
    print('; '.join(phases))
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        spin_once(probe, 0.02)
    graph.check_alive()
    final = newest()
    efforts = np.array([e for _, e, _ in rec.cmd])
    assert np.all(np.isfinite(efforts)) and efforts.min() >= 0.0 and efforts.max() <= 300.0
    rr_after = [s.gains_used[3] for s, t in rec.status if t > t_drestart]
    assert max(rr_after) < 0.5 * K0                    # the fault was never forgotten
    ys = [abs(t.y) for t in rec.truth.values()]
    assert abs(final.y) < 0.2 and max(ys) < 0.3, (final.y, max(ys))
    print(f'realtime kills ({rate:g} Hz, straight-line rr:0@2, driver lag 1 s): plant safe '
          f"command entered {float(plant_diag['safe_entry_command_age_s']) * 1e3:.0f} ms after "
          f'the last command '
          f"(timeout {float(plant_diag['command_timeout_s']) * 1e3:.0f} ms); torque "
          f'{torque_at_kill:.0f} -> < 1 N m {zero_after_s * 1e3:.0f} ms after the last command '
          f'stamp ({ramp_s * 1e3:.0f} ms of plant time); restarted controller answered '
          f'{restart_ready_s:.2f} s after its start ({dead_sim_s:.1f} s of plant time without '
          f'control); its first diagnosis came at cycle {k_first}, {first_age * 1e3:.0f} ms old; '
          f'with the diagnosis dead {len(during)} cycles on the last estimates (rr gain '
          f'{during[-1].gains_used[3]:.1f}), fresh estimates used {fresh_after_s:.2f} s after '
          f'its restart; final y {final.y:+.3f} m, max |y| {max(ys):.3f} m, end speed '
          f'{final.vx:.2f} m/s')
