"""plant_node's test and realtime options of issue 15: what a sample says was applied
(wheel_states effort), a controller one period late (``command_delay_periods``), the physics
kept on the wall schedule after a late tick (``catch_up``) and stamps on the cycle
(``stamp_on_cycle``). Nodes made in-process, callbacks fed directly."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
import rclpy

from fourwia_ros import messages as m
from fourwia_ros.cdr import readable


@pytest.fixture
def make():
    made = []

    def build(*params: str):
        from fourwia_plant.plant_node import PlantNode

        args = ['--ros-args', '-p', 'faults:=none']   # autostart: configured and active
        for p in params:
            args += ['-p', p]
        rclpy.init(args=args, domain_id=1 + (os.getpid() + 29) % 200)
        n = PlantNode()
        n.sent = []
        n.publish = lambda pub, msg: n.sent.append((pub.topic_name, readable(pub.msg_type, msg)))
        made.append(n)
        return n
    yield build
    for n in made:
        n.destroy_node()
    rclpy.try_shutdown()


def _wheels(n) -> list:
    return [msg for topic, msg in n.sent if topic == '/wheel_states']


def test_lockstep_effort_is_the_applied_torque_one_period_late(make):
    n = make('command_delay_periods:=1')
    n.start()
    torques = [[10.0 * k + 1.0] * 4 for k in range(1, 6)]
    for torque in torques:
        n.on_command(m.encode_command(torque, n.current_ns))
    efforts = [list(js.effort[:4]) for js in _wheels(n)]
    assert efforts[0] == [0.0] * 4                 # t = 0: nothing applied yet
    assert efforts[1] == [0.0] * 4                 # the first command is one period late
    for k in range(2, len(efforts)):
        assert efforts[k] == pytest.approx(torques[k - 2]), k


def test_catch_up_steps_every_period_the_wall_clock_advanced(make):
    n = make('clock_mode:=realtime', 'catch_up:=true')
    n.start()
    n.t0_wall_ns = time.time_ns() - 31_000_000     # the first tick comes 31+ ms late
    n.realtime_tick()
    stamps = [m.stamp_to_ns(js.header.stamp) for js in _wheels(n)]
    due = (time.time_ns() - n.t0_wall_ns) // n.dt_ns
    assert 6 <= len(stamps) <= due                 # every period due then: each one published
    assert np.all(np.diff(stamps) == n.dt_ns)      # on the schedule, one period apart
    assert n.sim.t_s == pytest.approx(len(stamps) * 0.005)
    assert stamps[-1] <= time.time_ns()
    n.realtime_tick()                              # the periods due since, if any
    after = [m.stamp_to_ns(js.header.stamp) for js in _wheels(n)]
    assert len(after) <= (time.time_ns() - n.t0_wall_ns) // n.dt_ns
    assert np.all(np.diff(after) == n.dt_ns) and after[-1] <= time.time_ns()


def test_stamp_on_cycle_advances_one_period_per_tick(make):
    """Ticks 6.5 ms apart (late): the stamps one period apart until they would trail the tick
    by 10 ms, then 10 ms before it (the node's clock replaced: deterministic)."""
    n = make('clock_mode:=realtime', 'stamp_on_cycle:=true')
    n.start()
    now = [10**18]
    n.now_ns = lambda: now[0]
    ticks = []
    for _ in range(8):
        ticks.append(now[0])
        n.realtime_tick()
        now[0] += 6_500_000
    stamps = np.array([m.stamp_to_ns(js.header.stamp) for js in _wheels(n)])
    lag = np.array(ticks) - stamps
    assert list(lag) == [0, 1_500_000, 3_000_000, 4_500_000, 6_000_000, 7_500_000, 9_000_000,
                         10_000_000]
    assert np.all(np.diff(stamps)[:6] == n.dt_ns)
