"""plant_node's command rules, in-process: callbacks and timers called directly.

The node is created on an rclpy context of its own (no spinning, no other process); what it
would publish is captured.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
import rclpy

from fourwia_ros import messages as m
from fourwia_ros.cdr import readable


def make_node(*params: str):
    from fourwia_plant.plant_node import PlantNode

    args = ['--ros-args']
    for p in params:
        args += ['-p', p]
    rclpy.init(args=args, domain_id=1 + (os.getpid() + 13) % 200)
    n = PlantNode()
    n.sent = []
    n.publish = lambda pub, msg: n.sent.append((pub.topic_name, readable(pub.msg_type, msg)))
    return n


@pytest.fixture
def lockstep():
    n = make_node('faults:=none')
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def realtime():
    n = make_node('faults:=none', 'clock_mode:=realtime')
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


def sample_stamps(n) -> list[int]:
    return [m.stamp_to_ns(msg.header.stamp) for topic, msg in n.sent if topic == '/wheel_states']


def test_lockstep_bad_command_does_not_preempt_the_good_one(lockstep):
    n = lockstep
    n.start()
    assert sample_stamps(n) == [0]
    for effort in ([math.nan] * 4, [1e6, 0.0, 0.0, 0.0], [90.0] * 3):
        bad = m.encode_command([0.0] * 4, 0)
        bad.effort = effort
        n.on_command(bad)
    assert n.sim.t_s == 0.0 and n.commands_refused == 3
    assert n.input_errors == {'non_finite': 1, 'implausible': 1, 'bad_length': 1}
    n.on_command(m.encode_command([90.0] * 4, 0))          # the controller's answer
    assert n.sim.t_s == pytest.approx(0.005) and list(n.last_u) == [3.0] * 4
    # Only refused commands for this step: after the resend timeout the good one is held.
    bad = m.encode_command([math.nan] * 4, 5_000_000)
    n.on_command(bad)
    n.sent_wall = time.monotonic() - 2.0
    n.lockstep_watchdog()
    assert n.holds == 1 and n.resends == 0
    assert n.sim.t_s == pytest.approx(0.010) and list(n.last_u) == [3.0] * 4
    # A command for another stamp is not for this step.
    n.on_command(m.encode_command([60.0] * 4, 0))
    assert n.late_commands == 1 and n.sim.t_s == pytest.approx(0.010)


def test_realtime_command_checks_and_clipping(realtime):
    n = realtime
    n.start()
    n.realtime_tick()
    n.realtime_tick()
    stamps = sample_stamps(n)
    assert len(stamps) == 2
    n.on_command(m.encode_command([90.0] * 4, stamps[0] + 1))       # answers no sample
    assert n.input_errors == {'unknown_stamp': 1}
    cmd = m.encode_command([90.0] * 4, stamps[1])
    cmd.name = list(cmd.name) + ['wheel_xx']
    cmd.effort = list(cmd.effort) + [0.0]
    n.on_command(cmd)
    assert n.input_errors.get('unknown_names') == 1
    n.on_command(m.encode_command([1000.0, -50.0, 60.0, 90.0], stamps[1]))
    assert list(n.pending_u) == [10.0, 0.0, 2.0, 3.0]           # clipped to [u_min, u_max]
    n.on_command(m.encode_command([30.0] * 4, stamps[0]))         # older than the applied one
    assert n.late_commands == 1 and list(n.pending_u) == [10.0, 0.0, 2.0, 3.0]
    assert n.commands_applied == 1


def test_realtime_safe_command_ramps_to_zero_and_is_reported(realtime):
    n = realtime
    n.start()
    n.realtime_tick()
    n.on_command(m.encode_command([90.0] * 4, sample_stamps(n)[-1]))
    n.realtime_tick()
    assert list(n.last_u) == [3.0] * 4 and not n.safe_mode
    n.last_good_cmd_wall = time.monotonic() - 0.2                 # the controller went quiet
    step = 2000.0 * 0.005 / 30.0                                   # ramp per period, control
    for k in range(1, 12):
        n.realtime_tick()
        assert n.safe_mode
        assert n.last_u == pytest.approx(np.full(4, max(3.0 - k * step, 0.0)))
    assert list(n.last_u) == [0.0] * 4
    assert n.safe_entries == 1 and n.safe_entry_age_s >= 0.2
    n.publish_status()
    status = [msg for topic, msg in n.sent if topic == '/diagnostics'][-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.message == 'safe command applied' and status.level == b'\x01'
    assert values['safe_entries'] == '1' and float(values['safe_entry_command_age_s']) >= 0.2
    # Commands return: the safe command ends at once.
    n.on_command(m.encode_command([60.0] * 4, sample_stamps(n)[-1]))
    n.realtime_tick()
    assert not n.safe_mode and list(n.last_u) == [2.0] * 4


def test_vehicle_parameters_reach_the_plant():
    n = make_node('faults:=none', 'vehicle.m_sprung_kg:=700.0', 'vehicle.u_max:=8.0')
    try:
        assert n.sim.params.m_sprung_kg == 700.0 and n.sim.params.u_max == 8.0
        assert n.sim.params.mass_kg == pytest.approx(700.0 + 4 * 45.0)
        n.start()
        n.on_command(m.encode_command([1000.0] * 4, 0))
        assert list(n.last_u) == [8.0] * 4               # clipped to the new u_max
    finally:
        n.destroy_node()
        rclpy.try_shutdown()



STEP_U = 2000.0 * 0.005 / 30.0                  # deactivation ramp per period, control signal


def _ramp_periods(u: float) -> int:
    """Periods the ramp takes from u to zero (in the plant's floating-point steps)."""
    k = 0
    while u > 0.0:
        u, k = max(u - STEP_U, 0.0), k + 1
    return k


def _deactivate_while_driving(n) -> None:
    """Drive at 90 N m, deactivate: every torque ramps to zero, then the plant is silent."""
    rt = n.clock_mode == 'realtime'
    n.start()
    if rt:
        n.realtime_tick()
    n.on_command(m.encode_command([90.0] * 4, sample_stamps(n)[-1]))
    if rt:
        n.realtime_tick()
    assert list(n.last_u) == [3.0] * 4
    n.trigger_deactivate()
    if rt:                                       # a period per tick
        ticks = 0
        while n.stopping:
            n.realtime_tick()
            ticks += 1
            assert ticks < 100
        assert ticks == _ramp_periods(3.0)           # the one reaching zero pauses
    assert list(n.last_u) == [0.0] * 4 and not n.stopping
    published, t_s = len(sample_stamps(n)), n.sim.t_s
    n.on_command(m.encode_command([90.0] * 4, sample_stamps(n)[-1]))   # not applied
    n.realtime_tick() if rt else n.lockstep_watchdog()
    assert len(sample_stamps(n)) == published and n.sim.t_s == t_s      # silent
    assert list(n.last_u) == [0.0] * 4


def test_deactivated_plant_ramps_to_zero_at_once_in_lockstep_then_pauses(lockstep):
    _deactivate_while_driving(lockstep)
    # the ramp ran in the transition, one sample per period of sim time
    assert lockstep.sim.t_s == pytest.approx(0.005 * (1 + _ramp_periods(3.0)))


def test_deactivated_plant_ramps_to_zero_tick_by_tick_in_realtime_then_pauses(realtime):
    _deactivate_while_driving(realtime)
