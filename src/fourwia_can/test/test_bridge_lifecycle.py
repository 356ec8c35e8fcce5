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
    k = 0
    while n.stop_from is not None:
        # 1 us past each period: t0 is a large monotonic time, and 9 periods summed on it
        # came out a few ns short of 0.045 s (a 10th frame of 1e-8 N m)
        k += 1
        t = t0 + 0.005 * k + 1e-6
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


def test_odometry_pose_is_the_ins_pose_and_marked_when_stale(bridge):
    """The bridge's odom: the INS pose of each cycle; with the INS silent, dead-reckoned on
    the speeds and yaw rate and, after 2.5 INS cycles, pose covariance -1 (x, y, yaw), the
    bridge's status WARN; the first epoch after the outage is published unmarked."""
    import time

    from fourwia_can.codec import INS_FRAMES, SAMPLE_FRAMES, CanCodec

    n = bridge
    codec = CanCodec()
    odoms = []
    n.publish = lambda pub, msg: odoms.append(msg) if pub.topic_name == '/odom' else None

    def cycle(k, ins=True):
        values = {'DriverInput': {'DesiredSpeed': 10.0, 'RoadWheelAngle': 0.0,
                                  'CorrectiveAngle': 0.0},
                  'InsPosition': {'PosX': 100.0 + 0.05 * k, 'PosY': -3.0, 'PoseValid': 1.0},
                  'InsHeading': {'Heading': 0.0},
                  'SteeringAngle': {'RoadWheelAngle': 0.0},
                  'IMU': {'YawRate': 0.0, 'Ax': 0.0, 'Ay': 0.0},
                  'VehicleSpeed': {'Vx': 10.0, 'Vy': 0.0}}
        for name in SAMPLE_FRAMES[:4]:
            values[name] = {'WheelSpeed': 30.0, 'TorqueActual': 0.0, 'PhaseCurrent': 0.0,
                            'Temperature': 30.0, 'FaultOverCurrent': 0, 'FaultOverTemp': 0,
                            'FaultDcLink': 0, 'Derating': 0, 'TorqueCmdCounter': 0,
                            'TorqueCmdExecuted': 0}
        names = ('DriverInput',) + (INS_FRAMES if ins else ()) + SAMPLE_FRAMES
        for name in names:
            n.on_frame(codec.frame_id(name), codec.encode(name, values[name], k),
                       time.monotonic(), time.time_ns())
        time.sleep(0.005)

    for k in range(5):
        cycle(k)
    assert len(odoms) == 5
    assert odoms[-1].pose.pose.position.x == pytest.approx(100.2)
    assert list(odoms[-1].pose.covariance)[0] == 0.0
    for k in range(5, 10):
        cycle(k, ins=False)
    assert len(odoms) == 10
    # dead-reckoned at 10 m/s, 5 ms a cycle: on the INS track
    assert [o.pose.pose.position.x for o in odoms[5:]] == pytest.approx(
        [100.2 + 0.05 * j for j in range(1, 6)], abs=1e-3)
    cov = [[list(o.pose.covariance)[i] for i in (0, 7, 35)] for o in odoms[5:]]
    assert cov[:2] == [[0.0] * 3] * 2 and cov[2:] == [[-1.0] * 3] * 3
    assert n.pose_stale and n.sup.counts['stale_InsPose'] == 3
    cycle(10)
    assert list(odoms[-1].pose.covariance)[0] == 0.0 and not n.pose_stale
    assert odoms[-1].pose.pose.position.x == pytest.approx(100.5)
