"""diagnosis_node's input rules, run in-process: callbacks fed directly, publications captured.

The node is created on an rclpy context of its own (no spinning, no other process); each test
calls its subscription callbacks with encoded messages and reads what it would publish. The
streams come from the simulator and the controller core, hence this lives with the evaluation.
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest
import rclpy
from rclpy.time import Time

from fourwia_plant.motors import parse_faults
from fourwia_plant.scenarios import load_scenario
from fourwia_plant.sim import PlantSim
from fourwia_ros import messages as m
from fourwia_ros.cdr import readable

K0 = 30.0


def _node(*params: str):
    from fourwia_diagnosis.diagnosis_node import DiagnosisNode

    args = ['--ros-args', '-p', 'use_sim_time:=true']
    for p in params:
        args += ['-p', p]
    rclpy.init(args=args, domain_id=1 + os.getpid() % 200)
    n = DiagnosisNode()
    n.sent = []
    n.publish = lambda pub, msg: n.sent.append((pub.topic_name, readable(pub.msg_type, msg)))
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def node():
    yield from _node()


@pytest.fixture
def legacy_node():
    """The old pairing (applied_source previous_command: recordings without the effort)."""
    yield from _node('applied_source:=previous_command')


def feed_sample(n, js, odom, imu) -> None:
    t_ns = m.stamp_to_ns(js.header.stamp)
    n.get_clock().set_ros_time_override(Time(nanoseconds=t_ns))
    n.on_part('imu', imu)
    n.on_part('odom', odom)
    n.on_part('wheel_states', js)


def diagnoses(n) -> list:
    return [msg for topic, msg in n.sent if topic == '/fault_diagnosis']


def stream(scenario: str, faults: str, duration_s: float):
    """(sample messages, command torque) per step of a closed loop with the controller core."""
    from fourwia_ftc.config import load_controller_config
    from fourwia_ftc.controller import FaultTolerantController
    from fourwia_model.params import load_vehicle_params
    from fourwia_model.tire import load_tire_model

    scn = dataclasses.replace(load_scenario(scenario), driver=None)
    sim = PlantSim(scn, faults=parse_faults(faults))
    ctrl = FaultTolerantController(load_vehicle_params(), load_tire_model(),
                                   load_controller_config(), 0.005)
    sample = sim.reset()
    out = []
    for _ in range(int(round(duration_s / 0.005))):
        t_ns = m.s_to_ns(sim.t_s)
        u = ctrl.update(sample, *sim.driver_reference(), None).u
        out.append((sample, t_ns, K0 * np.asarray(u)))
        sample = sim.step(u)
    return out


def run_stream(n, steps, corrupt=lambda k, sample: sample) -> None:
    for k, (sample, t_ns, torque) in enumerate(steps):
        s = corrupt(k, sample)
        js, odom, imu = m.encode_sensors(s, t_ns, [0.0] * 4)
        feed_sample(n, js, odom, imu)
        n.on_command(m.encode_command(torque, t_ns))


def with_omega(sample, wheel: int, delta: float):
    omega = np.array(sample.omega_radps, dtype=float)
    omega[wheel] += delta
    return dataclasses.replace(sample, omega_radps=omega)


@pytest.fixture(scope='module')
def healthy_j_turn():
    return stream('j-turn', 'none', 4.5)


def test_clean_stream_every_sample_diagnosed(node, healthy_j_turn):
    run_stream(node, healthy_j_turn)
    out = diagnoses(node)
    assert len(out) == len(healthy_j_turn)
    assert all(d.inputs_valid for d in out)
    assert not any(any(d.faulty) for d in out)
    assert node.input_errors == {}


@pytest.mark.parametrize('glitch', [
    # (first step, number of samples, wheel, added rad/s): one-sample wheel-speed glitches of
    # 1.5 rad/s and more were measured to make the estimator declare a false fault on j-turn
    (700, 1, 3, 1.5), (700, 1, 3, -2.0), (500, 1, 0, 8.0), (700, 2, 3, 20.0),
    (700, 1, 3, 300.0), (600, 1, 0, -33.0),   # 33 rad/s: the wheel speed reading 0 (dropout)
])
def test_wheel_speed_glitch_is_refused_and_no_false_fault(node, healthy_j_turn, glitch):
    first, count, wheel, delta = glitch

    def corrupt(k, sample):
        return with_omega(sample, wheel, delta) if first <= k < first + count else sample

    run_stream(node, healthy_j_turn, corrupt)
    out = diagnoses(node)
    assert len(out) == len(healthy_j_turn)          # every sample answered
    refused = [d for d in out if not d.inputs_valid]
    assert 1 <= len(refused) <= count + 1
    assert all(not any(d.excited) for d in refused)   # "cannot tell"
    assert node.input_errors.get('implausible_jump', 0) + node.input_errors.get(
        'implausible', 0) >= 1
    assert not any(any(d.faulty) for d in out)


def test_bad_parts_and_stamps_are_refused_counted_and_never_diagnosed(node, healthy_j_turn):
    steps = healthy_j_turn[:300]
    run_stream(node, steps[:200])
    before = node.diagnoser.last_output
    n_before = len(diagnoses(node))
    sample, t_ns, torque = steps[200]
    js, odom, imu = m.encode_sensors(sample, t_ns, [0.0] * 4)
    node.get_clock().set_ros_time_override(Time(nanoseconds=t_ns))
    bad = []
    j = m.encode_sensors(sample, t_ns, [0.0] * 4)[0]
    j.velocity = [math.nan] * 5
    bad.append(('wheel_states', j))                                   # non_finite
    j = m.encode_sensors(sample, t_ns, [0.0] * 4)[0]
    j.velocity = list(j.velocity)[:4]
    bad.append(('wheel_states', j))                                   # bad_length
    j = m.encode_sensors(sample, t_ns, [0.0] * 4)[0]
    j.name = list(j.name) + ['wheel_zz']
    j.velocity = list(j.velocity) + [0.0]
    j.position = list(j.position) + [0.0]
    bad.append(('wheel_states', j))                                   # unknown_names
    o = m.encode_sensors(sample, t_ns, [0.0] * 4)[1]
    o.twist.twist.angular.z = 9.0
    bad.append(('odom', o))                                           # implausible
    o = m.encode_sensors(sample, t_ns, [0.0] * 4)[1]
    o.header.stamp = m.ns_to_stamp(t_ns + 5_000_000_000)
    bad.append(('odom', o))                                           # stamp_future
    i = m.encode_sensors(sample, t_ns, [0.0] * 4)[2]
    i.header.stamp.nanosec = 2_000_000_000
    bad.append(('imu', i))                                            # bad_stamp
    old = m.encode_sensors(*steps[10][:2], [0.0] * 4)[2]
    bad.append(('imu', old))                                          # stamp_backwards
    for part, msg in bad:
        node.on_part(part, msg)
    # The good parts of the same stamp still make a good sample (a valid part is never
    # replaced, an invalid one is): the stream goes on undisturbed.
    feed_sample(node, js, odom, imu)
    node.on_command(m.encode_command(torque, t_ns))
    kinds = node.input_errors
    for kind in ('non_finite', 'bad_length', 'unknown_names', 'implausible', 'stamp_future',
                 'bad_stamp', 'stamp_backwards'):
        assert kinds.get(kind, 0) >= 1, (kind, kinds)
    out = diagnoses(node)
    assert len(out) == n_before + 1 and out[-1].inputs_valid
    assert node.diagnoser.last_output is not before
    # A repeated sample (the plant re-sending it) is refused, not diagnosed again.
    feed_sample(node, js, odom, imu)
    assert node.input_errors.get('stamp_repeated', 0) == 3
    assert len(diagnoses(node)) == n_before + 1


def test_applied_torque_missing_unknown_or_wrong_length_is_cannot_tell(node, healthy_j_turn):
    """The sample says what was applied; without a usable value it is "cannot tell" (counted by
    kind), the estimates are held, and the next good sample is diagnosed at once."""
    steps = healthy_j_turn[:110]
    run_stream(node, steps[:100])
    held = node.diagnoser.last_output
    n_before = len(diagnoses(node))
    for k, (effort, kind) in enumerate((([], 'applied_missing'),
                                        ([1.0, 2.0, 3.0, 4.0, math.nan, 5.0],
                                         'applied_bad_length'),
                                        ([math.nan, 1.0, 1.0, 1.0, math.nan],
                                         'applied_unknown'),
                                        ([1e5, 1.0, 1.0, 1.0, math.nan], 'applied_unknown'))):
        sample, t_ns, _ = steps[100 + k]
        js, odom, imu = m.encode_sensors(sample, t_ns, [0.0] * 4)
        js.effort = effort
        feed_sample(node, js, odom, imu)
        last = diagnoses(node)[-1]
        assert m.stamp_to_ns(last.header.stamp) == t_ns
        assert not last.inputs_valid and not any(last.excited), kind
        assert node.diagnoser.last_output is held
        assert node.input_errors.get(kind, 0) >= 1, (kind, node.input_errors)
    assert len(diagnoses(node)) == n_before + 4
    sample, t_ns, _ = steps[104]
    feed_sample(node, *m.encode_sensors(sample, t_ns, [0.0] * 4))
    assert diagnoses(node)[-1].inputs_valid and node.diagnoser.last_output is not held


def test_diagnosis_needs_no_command(node, healthy_j_turn):
    """Each sample is answered when its three messages are here; no command is awaited (the
    node does not even subscribe wheel_torque_cmd)."""
    for sample, t_ns, _ in healthy_j_turn[:50]:
        feed_sample(node, *m.encode_sensors(sample, t_ns, [0.0] * 4))
    out = diagnoses(node)
    assert len(out) == 50 and all(d.inputs_valid for d in out)
    assert all(s.topic_name != '/wheel_torque_cmd' for s in node.subscriptions)


def test_legacy_pairing_bad_commands_refused_missing_command_cannot_tell(legacy_node,
                                                                          healthy_j_turn):
    node = legacy_node
    steps = healthy_j_turn[:120]
    run_stream(node, steps[:100])
    held = node.diagnoser.last_output
    sample, t_ns, torque = steps[100]
    for effort in ([math.nan, 0.0, 0.0, 0.0], [1e5, 0.0, 0.0, 0.0], [1.0, 2.0]):
        cmd = m.encode_command([0.0] * 4, t_ns)
        cmd.effort = effort
        node.on_command(cmd)
    assert node.input_errors.get('non_finite') == 1
    assert node.input_errors.get('implausible') == 1
    assert node.input_errors.get('bad_length') == 1
    # Sample 100 arrives; the command for 99 (what it needs) is there; the command answering
    # 100 never comes (only bad ones did). Sample 101 then waits for it: in lockstep until
    # lockstep_command_wait_s (wall) runs out, then "cannot tell".
    node.wait_cmd_s = 0.0
    feed_sample(node, *m.encode_sensors(sample, t_ns, [0.0] * 4))
    s2, t2, _ = steps[101]
    feed_sample(node, *m.encode_sensors(s2, t2, [0.0] * 4))
    node.drain()
    last = diagnoses(node)[-1]
    assert m.stamp_to_ns(last.header.stamp) == t2
    assert not last.inputs_valid and not any(last.excited)
    assert list(last.k_hat) == pytest.approx(list(node.diagnoser.last_output.k_hat))
    assert node.diagnoser.last_output is not held      # sample 100 was diagnosed
    assert node.input_errors.get('missing_command') == 1


def test_faulty_flag_is_held_through_bad_input(node):
    steps = stream('straight-line', 'rr:0@1.0', 3.0)
    cut = len(steps) - 60
    run_stream(node, steps[:cut])
    assert diagnoses(node)[-1].faulty[3], 'rr should be flagged by then'

    def corrupt(k, sample):
        return with_omega(sample, 1, 50.0) if k % 2 == 0 else sample

    run_stream(node, steps[cut:], lambda k, s: corrupt(k, s))
    tail = diagnoses(node)[cut:]
    assert any(not d.inputs_valid for d in tail)
    assert all(d.faulty[3] and not any(d.faulty[:3]) for d in tail)
