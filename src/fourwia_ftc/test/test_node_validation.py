"""controller_node's input and safe-command rules, in-process: callbacks fed directly.

The node is created on an rclpy context of its own (no spinning, no other process); each test
calls its subscription callbacks with encoded messages and reads what it would publish.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
import rclpy
from rclpy.time import Time

from fourwia_model.contracts import SensorSample
from fourwia_model.params import load_vehicle_params
from fourwia_msgs.msg import DriverReference, FaultDiagnosis
from fourwia_ros import messages as m
from fourwia_ros.cdr import readable

DT_NS = 5_000_000


def make_node(sim_time: bool):
    from fourwia_ftc.controller_node import ControllerNode

    rclpy.init(args=['--ros-args', '-p', f'use_sim_time:={"true" if sim_time else "false"}'],
               domain_id=1 + (os.getpid() + 7) % 200)
    n = ControllerNode()
    n.sent = []
    n.publish = lambda pub, msg: n.sent.append((pub.topic_name, readable(pub.msg_type, msg)))
    return n


@pytest.fixture
def lockstep():
    n = make_node(True)
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def realtime():
    n = make_node(False)
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture(scope='module')
def samples():
    """Straight-line acceleration at 1 m/s^2 from 6.9 m/s, wheels at 0.5 % drive slip (what a
    vehicle gives under an equal drive torque; no simulator needed)."""
    r_eff = load_vehicle_params().r_eff_m
    out = []
    for k in range(401):
        t = k * DT_NS * 1e-9
        vx = 6.9 + 1.0 * t
        out.append(SensorSample(t_s=t, omega_radps=np.full(4, 1.005 * vx / r_eff), vx_mps=vx,
                                ax_mps2=1.0, x_m=6.9 * t + 0.5 * t * t))
    return out


def reference(t_ns: int, v: float = 15.0, delta: float = 0.0) -> DriverReference:
    ref = DriverReference(desired_speed=v, road_wheel_angle=delta)
    ref.header.stamp = m.ns_to_stamp(t_ns)
    return ref


def healthy_diagnosis(t_ns: int, k0: float = 30.0) -> FaultDiagnosis:
    d = FaultDiagnosis(mu_hat=[0.8] * 4, k_hat=[k0] * 4, k_nominal=[k0] * 4,
                       excited=[True] * 4, inputs_valid=True, isolated_wheel=-1)
    d.header.stamp = m.ns_to_stamp(t_ns)
    return d


def feed(n, sample, t_ns: int, parts=None, set_clock: bool = True) -> None:
    if set_clock:
        n.get_clock().set_ros_time_override(Time(nanoseconds=t_ns))
    js, odom, imu = m.encode_sensors(sample, t_ns, [0.0] * 4)
    msgs = {'wheel_states': js, 'odom': odom, 'imu': imu, 'reference': reference(t_ns)}
    msgs.update(parts or {})
    for part in ('reference', 'imu', 'odom', 'wheel_states'):
        n.on_part(part, msgs[part])


def commands(n) -> list:
    return [msg for topic, msg in n.sent if topic == '/wheel_torque_cmd']


def statuses(n) -> list:
    return [msg for topic, msg in n.sent if topic == '/controller/status']


def test_invalid_samples_get_the_held_then_ramped_command_and_control_resumes(lockstep,
                                                                               samples):
    n = lockstep
    t0 = 1_000_000_000
    for k in range(40):                    # good samples, with the diagnosis of each
        feed(n, samples[k], t0 + k * DT_NS)
        n.on_diagnosis(healthy_diagnosis(t0 + k * DT_NS))
    last = np.array(commands(n)[-1].effort)
    assert np.all(last > 1.0)              # driving torque on every wheel
    t_good = t0 + 39 * DT_NS
    # The plant's own sample is bad (wheel speed NaN) and re-sent the same (lockstep):
    # answered with the safe command, stamp by stamp, for 0.2 s.
    bad_efforts = []
    for k in range(40, 80):
        t_ns = t0 + k * DT_NS
        js = m.encode_sensors(samples[k], t_ns, [0.0] * 4)[0]
        js.velocity = [math.nan] * 5
        feed(n, samples[k], t_ns, {'wheel_states': js})
        assert len(commands(n)) == k           # not answered on the first bad copy
        n.on_part('wheel_states', js)          # the plant re-sends the same sample
        cmd = commands(n)[-1]
        assert m.stamp_to_ns(cmd.header.stamp) == t_ns
        bad_efforts.append((t_ns - t_good) * 1e-9)
        bad_efforts[-1] = (bad_efforts[-1], np.array(cmd.effort))
        assert statuses(n)[-1].safe_mode and statuses(n)[-1].fallback.startswith('invalid')
        n.on_diagnosis(healthy_diagnosis(t_ns))
    for elapsed, effort in bad_efforts:
        expect = np.maximum(last - 2000.0 * max(0.0, elapsed - 0.05), 0.0)
        assert effort == pytest.approx(expect, abs=1e-9), elapsed
    assert np.all(bad_efforts[-1][1] == 0.0)   # 0.2 s: held 0.05 s, then ramped to zero
    assert n.input_errors['non_finite'] == 80
    # Good samples again: control resumes at once, the core restarted from the measurements.
    resets = []
    n.ctrl.reset = (lambda orig=n.ctrl.reset: (resets.append(1), orig())[1])
    t_ns = t0 + 80 * DT_NS
    feed(n, samples[80], t_ns)
    assert not statuses(n)[-1].safe_mode and resets == [1]
    assert np.all(np.array(commands(n)[-1].effort) > 1.0)


def test_command_range_and_refusal_kinds(realtime, samples):
    n = realtime
    now = n.get_clock().now().nanoseconds
    t0 = now - 5 * DT_NS                   # stamps near the clock: fresh
    for k in range(60):
        feed(n, samples[k], t0 + k * DT_NS, set_clock=False)
    good = len(commands(n))
    assert good == 60 and not any(s.safe_mode for s in statuses(n))
    lo, hi = n.k0 * n.ctrl.u_min, n.k0 * n.ctrl.u_max
    assert (lo, hi) == (0.0, 300.0)
    for cmd in commands(n):
        assert all(math.isfinite(v) and lo <= v <= hi for v in cmd.effort)
    # backwards, repeated-but-not-answered, from the future, bad names, implausible reference
    t_last = t0 + 59 * DT_NS
    feed(n, samples[5], t0 + 5 * DT_NS, set_clock=False)
    js = m.encode_sensors(samples[60], now + int(5e9), [0.0] * 4)[0]
    n.on_part('wheel_states', js)
    js = m.encode_sensors(samples[60], t_last + DT_NS, [0.0] * 4)[0]
    js.name = ['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr', 'rear_steer']
    n.on_part('wheel_states', js)
    n.on_part('reference', reference(t_last + DT_NS, v=1e4))
    for kind in ('stamp_backwards', 'stamp_future', 'bad_names', 'implausible'):
        assert n.input_errors.get(kind, 0) >= 1, (kind, n.input_errors)
    assert len(commands(n)) == good
    # A sample re-sent with the stamp already answered is answered again, with the same command.
    n.on_part('wheel_states', m.encode_sensors(samples[59], t_last, [0.0] * 4)[0])
    assert commands(n)[-1] == commands(n)[-2] and n.resends_answered == 1


def test_stale_state_in_realtime_gets_the_safe_command(realtime, samples):
    n = realtime
    now = n.get_clock().now().nanoseconds
    t0 = now - 5 * DT_NS
    for k in range(20):
        feed(n, samples[k], t0 + k * DT_NS, set_clock=False)
    assert not statuses(n)[-1].safe_mode
    time.sleep(0.4)                          # the next sample arrives 0.3 s late
    feed(n, samples[20], t0 + 20 * DT_NS, set_clock=False)
    status = statuses(n)[-1]
    assert status.safe_mode and 'old' in status.fallback
    assert n.input_errors.get('stale_state') == 1
    # held 0.05 s after the last good sample, then 2000 N m/s: after > 0.3 s all at zero
    assert list(commands(n)[-1].effort) == [0.0] * 4


def test_bad_diagnosis_is_refused_and_a_stale_one_is_said(lockstep, samples):
    n = lockstep
    t0 = 2_000_000_000
    feed(n, samples[0], t0)
    n.on_diagnosis(healthy_diagnosis(t0))
    bad = []
    d = healthy_diagnosis(t0 + DT_NS)
    d.k_hat = [30.0, math.nan, 30.0, 30.0]
    bad.append(d)
    d = healthy_diagnosis(t0 + DT_NS)
    d.mu_hat = [5.0] * 4
    bad.append(d)
    d = healthy_diagnosis(t0 + DT_NS)
    d.isolated_wheel = 7
    bad.append(d)
    d = healthy_diagnosis(t0 + 10 * 10**9)
    bad.append(d)
    for d in bad:
        n.on_diagnosis(d)
    assert n.input_errors == {'non_finite': 1, 'implausible': 2, 'stamp_future': 1}
    assert n.pairing.latest.t_s == pytest.approx(t0 * 1e-9)
    # No new diagnosis for 0.3 s of samples: the controller goes on, and says so.
    for k in range(1, 61):
        n.wait_diag_s = 0.0
        feed(n, samples[k], t0 + k * DT_NS)
        n.watchdog()
    status = statuses(n)[-1]
    assert not status.safe_mode
    assert status.diagnosis_age == pytest.approx(0.3, abs=1e-6)
    assert n.diag_stale_said and n.diag_stale_entries == 1
    assert np.all(np.array(commands(n)[-1].effort) > 1.0)


def diagnosis(t_ns: int, faulty=(False,) * 4, excited=(True,) * 4, k_hat=(30.0,) * 4,
              e_k=(0.0,) * 4, isolated=-1) -> FaultDiagnosis:
    d = healthy_diagnosis(t_ns)
    d.faulty, d.excited, d.k_hat, d.e_k = list(faulty), list(excited), list(k_hat), list(e_k)
    d.threshold = [0.2] * 4
    d.isolated_wheel = isolated
    return d


def test_fault_memory_survives_a_restarted_diagnosis(lockstep, samples):
    n = lockstep
    t0 = 3_000_000_000
    rr = (False, False, False, True)
    n.on_diagnosis(diagnosis(t0, faulty=rr, k_hat=(30.0, 30.0, 30.0, 2.0), isolated=3))
    assert n.pairing.latest.faulty[3] and n.memory.remembered == {3: 2.0}
    # The diagnosis node restarted: no flags, "cannot tell" while it warms up, then a false
    # flag on fr (its single-fault isolation does not know rr is out).
    n.on_diagnosis(diagnosis(t0 + DT_NS, excited=(False,) * 4))
    d = n.pairing.latest
    assert list(d.faulty) == list(rr) and d.k_hat[3] == 2.0 and d.isolated_wheel == 3
    assert n.memory.reprobe
    n.on_diagnosis(diagnosis(t0 + 2 * DT_NS, faulty=(False, True, False, False), isolated=1,
                             e_k=(0.0, -0.5, 0.0, -0.9)))
    d = n.pairing.latest
    assert list(d.faulty) == list(rr) and d.isolated_wheel == 3      # fr not used
    # It finds rr again: its own flag and estimate are used from then on.
    n.on_diagnosis(diagnosis(t0 + 3 * DT_NS, faulty=rr, k_hat=(30.0, 30.0, 30.0, 0.5),
                             isolated=3, e_k=(0.0, 0.0, 0.0, -0.98)))
    assert n.memory.remembered == {3: 0.5} and not n.memory.forgotten
    # The core is restarted once on the next cycle, so that rr gets the probe torque again.
    resets = []
    n.ctrl.reset = (lambda orig=n.ctrl.reset: (resets.append(1), orig())[1])
    feed(n, samples[0], t0 + 4 * DT_NS)
    feed(n, samples[1], t0 + 5 * DT_NS)
    assert resets == [1] and not n.memory.reprobe
    assert statuses(n)[-1].gains_used[3] == pytest.approx(0.5)


def test_fault_memory_clears_on_a_healthy_verdict_only(lockstep):
    n = lockstep
    t0 = 4_000_000_000
    n.on_diagnosis(diagnosis(t0, faulty=(True, False, False, False), k_hat=(9.0,) + (30.0,) * 3,
                             isolated=0))
    # not excited, or excited but beyond the threshold: still remembered
    k = 1
    for _ in range(200):
        n.on_diagnosis(diagnosis(t0 + k * DT_NS, excited=(False, True, True, True)))
        k += 1
    for _ in range(200):
        n.on_diagnosis(diagnosis(t0 + k * DT_NS, e_k=(-0.6, 0.0, 0.0, 0.0)))
        k += 1
    assert 0 in n.memory.remembered and n.pairing.latest.faulty[0]
    # healthy and excited for fault_memory_clear_s (0.5 s): cleared
    for _ in range(101):
        n.on_diagnosis(diagnosis(t0 + k * DT_NS))
        k += 1
    assert n.memory.remembered == {} and not n.pairing.latest.faulty[0]


def test_the_packaged_yaml_as_params_file_sets_the_node(tmp_path):
    """`--params-file` with a controller.yaml (keyed /**, dotted names) reaches the node's
    config; a namespaced node gets it too."""
    from fourwia_ftc.controller_node import ControllerNode
    from fourwia_model.params import config_dir

    text = open(os.path.join(config_dir('fourwia_ftc'), 'controller.yaml'),
                encoding='utf-8').read()
    assert '    alloc.b: 0.01' in text
    path = tmp_path / 'controller.yaml'
    path.write_text(text.replace('    alloc.b: 0.01', '    alloc.b: 0.02'), encoding='utf-8')
    rclpy.init(args=['--ros-args', '-r', '__ns:=/car1', '--params-file', str(path)],
               domain_id=1 + (os.getpid() + 11) % 200)
    try:
        n = ControllerNode()
        assert n.get_namespace() == '/car1'
        assert n.get_parameter('alloc.b').value == 0.02
        assert n.ctrl.cfg.alloc_b == 0.02
        n.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_deactivated_controller_ramps_to_zero_then_is_silent_and_resumes(lockstep, samples):
    n = lockstep
    t0 = 5_000_000_000
    for k in range(30):
        feed(n, samples[k], t0 + k * DT_NS)
        n.on_diagnosis(healthy_diagnosis(t0 + k * DT_NS))
    last = np.array(commands(n)[-1].effort)
    assert np.all(last > 1.0)
    n.trigger_deactivate()
    assert n._state_machine.current_state[1] == 'inactive'
    k = 30
    ramp = []
    while n.stop_ramp is not None:         # the samples after the transition: ramped answers
        feed(n, samples[k], t0 + k * DT_NS)
        n.on_diagnosis(healthy_diagnosis(t0 + k * DT_NS))
        ramp.append(np.array(commands(n)[-1].effort))
        assert statuses(n)[-1].fallback == 'deactivated' and statuses(n)[-1].safe_mode
        k += 1
    for i, effort in enumerate(ramp, start=1):   # no hold: 2000 N m/s from the next sample on
        assert effort == pytest.approx(np.maximum(last - 2000.0 * i * DT_NS * 1e-9, 0.0),
                                       abs=1e-6)
    assert np.all(ramp[-1] == 0.0) and len(ramp) == int(np.ceil(last.max() / 10.0))
    sent = len(commands(n))
    for j in range(5):                     # inactive: nothing answered, a re-sent sample too
        feed(n, samples[k + j], t0 + (k + j) * DT_NS)
    n.on_part('wheel_states', m.encode_sensors(samples[k], t0 + k * DT_NS, [0.0] * 4)[0])
    assert len(commands(n)) == sent
    resets = []
    n.ctrl.reset = (lambda orig=n.ctrl.reset: (resets.append(1), orig())[1])
    n.trigger_activate()                   # the core restarts from the measurements
    feed(n, samples[k + 5], t0 + (k + 5) * DT_NS)
    assert resets == [1] and len(commands(n)) == sent + 1
    assert not statuses(n)[-1].safe_mode
