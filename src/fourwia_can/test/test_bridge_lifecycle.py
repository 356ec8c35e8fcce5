"""can_bridge_node's lifecycle, in-process on python-can's virtual bus: deactivation ramps the
torques it sent last to zero in command frames, then it sends and publishes nothing; cleanup
closes the bus."""

from __future__ import annotations

import os

import numpy as np
import pytest
import rclpy


@pytest.fixture
def bridge():
    from fourwia_can.can_bridge_node import CanBridgeNode

    rclpy.init(args=['--ros-args', '-p', 'interface:=virtual', '-p', 'channel:=bridge_lc'],
               domain_id=1 + (os.getpid() + 53) % 200)
    n = CanBridgeNode()
    n.sent = []
    n.publish = lambda pub, msg: n.sent.append(pub.topic_name)
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


def test_deactivation_ramps_the_sent_torques_to_zero_then_silence(bridge):
    n = bridge
    assert n.lifecycle_active and n.link is not None
    frames = []
    n.link.send = lambda frame_id, payload: frames.append(frame_id) or True
    n.send(np.array([90.0, 60.0, 90.0, 60.0]))       # what the controller had commanded
    n.trigger_deactivate()
    t0, start = n.stop_from
    assert list(start) == [90.0, 60.0, 90.0, 60.0]
    sent = []
    t = t0
    while n.stop_from is not None:
        t += 0.005
        n.tick(t)
        sent.append((t - t0, n.last_sent.copy()))
        assert len(sent) < 100
    for elapsed, torque in sent:
        assert torque == pytest.approx(np.maximum(start - 2000.0 * elapsed, 0.0), abs=1e-6)
    assert np.all(sent[-1][1] == 0.0) and len(sent) == 9       # 90 N m at 10 N m per 5 ms
    n_frames = len(frames)
    assert n_frames == 4 * (1 + len(sent))                      # four command frames each
    for k in range(1, 20):                                      # silent from now on
        n.tick(t + 0.005 * k)
    assert len(frames) == n_frames and '/wheel_states' not in n.sent
    n.trigger_cleanup()
    assert n.link is None and n._state_machine.current_state[1] == 'unconfigured'
