"""FourwiaNode: the parameters every node has, and the one stamp check of each message."""

from __future__ import annotations

import os

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from fourwia_model.contracts import SensorSample
from fourwia_ros import messages as m
from fourwia_ros.base_node import DEFAULT_EXECUTOR, FourwiaNode
from fourwia_ros.params import ParameterError


@pytest.fixture
def ctx():
    context = Context()
    rclpy.init(context=context, domain_id=1 + (os.getpid() + 37) % 200)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def test_process_parameters_have_defaults_and_are_read_only(ctx):
    node = FourwiaNode('base_defaults', context=ctx)
    try:
        values = {name: node.get_parameter(name).value
                  for name in ('executor', 'wire', 'profile_dir', 'profile_clock')}
        assert values == {'executor': DEFAULT_EXECUTOR, 'wire': 'cdr', 'profile_dir': '',
                          'profile_clock': 'cpu'}
        result = node.set_parameters([Parameter('executor', value='events')])[0]
        assert not result.successful
        assert node.get_parameter('executor').value == DEFAULT_EXECUTOR
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name,value,reason', [
    ('executor', 'multi', "executor = 'multi' is not one of ['single', 'events']"),
    ('wire', 'json', "wire = 'json' is not one of ['cdr', 'rclpy']"),
    ('profile_clock', 'gpu', "profile_clock = 'gpu' is not one of ['cpu', 'wall']"),
])
def test_bad_process_parameters_are_refused_with_the_reason(ctx, name, value, reason):
    with pytest.raises(ParameterError) as err:
        FourwiaNode('base_bad', context=ctx, parameter_overrides=[Parameter(name, value=value)])
    assert str(err.value) == reason


def _imu(sec: int, nanosec: int):
    s = SensorSample(t_s=0.0, omega_radps=[1.0] * 4, vx_mps=1.0, vy_mps=0.0, yaw_rate_radps=0.0,
                     ax_mps2=0.5, ay_mps2=0.0, delta_rad=0.0)
    imu = m.encode_sensors(s, 0, [0.0] * 4)[2]
    imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nanosec
    return imu


def test_a_stamp_is_checked_once_by_the_node_base(ctx):
    node = FourwiaNode('base_stamp', context=ctx)
    try:
        assert node.input_stamp('imu', _imu(2, 5)) == 2_000_000_005
        assert node.input_errors == {}
        for sec, nsec in ((-1, 0), (0, 1_000_000_000)):
            assert node.input_stamp('imu', _imu(sec, nsec)) is None
        assert node.input_errors == {'bad_stamp': 2}
    finally:
        node.destroy_node()
    # The decoders read the content only: a malformed stamp is the node base's to refuse.
    assert m.decode_part('imu', _imu(-1, 0)) == (0.5, 0.0)
    cmd = m.encode_command([1.0, 2.0, 3.0, 4.0], 0)
    cmd.header.stamp.nanosec = 2_000_000_000
    assert list(m.decode_command(cmd)) == [1.0, 2.0, 3.0, 4.0]


def test_now_ns_is_the_node_clock_in_both_time_modes(ctx):
    """now_ns() = get_clock().now().nanoseconds: the system clock without sim time, the newest
    /clock (here an override, as rclpy's TimeSource sets it) with it, and back."""
    import time

    from rclpy.time import Time

    node = FourwiaNode('base_clock', context=ctx)
    try:
        before = time.time_ns()
        now = node.now_ns()
        assert before <= now <= time.time_ns()
        assert abs(node.get_clock().now().nanoseconds - now) < 50_000_000
        node.set_parameters([Parameter('use_sim_time', value=True)])
        node.get_clock().set_ros_time_override(Time(nanoseconds=1_234_567_891))
        assert node.now_ns() == node.get_clock().now().nanoseconds == 1_234_567_891
        node.get_clock().set_ros_time_override(Time(nanoseconds=2_000_000_000))
        assert node.now_ns() == 2_000_000_000
        node.set_parameters([Parameter('use_sim_time', value=False)])
        assert abs(node.now_ns() - time.time_ns()) < 50_000_000
    finally:
        node.destroy_node()


def test_publish_counts_bytes_and_messages(ctx):
    """Bytes go out raw, a message is encoded (wire cdr), both counted per topic."""
    from sensor_msgs.msg import JointState

    from fourwia_ros.qos import OUTPUT_QOS

    node = FourwiaNode('base_publish', context=ctx)
    try:
        pub = node.create_publisher(JointState, 'base_publish_test', OUTPUT_QOS)
        node.publish(pub, m.WireEncoder().command([1.0, 2.0, 3.0, 4.0], 5))
        node.publish(pub, m.encode_command([1.0, 2.0, 3.0, 4.0], 5))
        assert node.published['/base_publish_test'] == 2
        with pytest.raises(TypeError):
            node.publish(pub, 'not a message')
    finally:
        node.destroy_node()


@pytest.mark.parametrize('kind', ['events', 'single'])
def test_a_decoded_subscription_takes_a_whole_burst_in_order(ctx, kind):
    """200 commands queued before the first spin all reach the callback, in order, on either
    executor: each callback also takes what the reader holds (fourwia_ros.take)."""
    import time

    from sensor_msgs.msg import JointState

    from fourwia_ros.qos import OUTPUT_QOS
    from fourwia_ros.run import make_executor

    node = FourwiaNode('base_burst', context=ctx)
    got: list[int] = []
    try:
        node.create_decoded_subscription(
            JointState, 'base_burst_test',
            lambda msg: got.append(msg.header.stamp.sec), OUTPUT_QOS)
        pub = node.create_publisher(JointState, 'base_burst_test', OUTPUT_QOS)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        for i in range(200):
            node.publish(pub, m.encode_command([1.0, 2.0, 3.0, 4.0], i * 1_000_000_000))
        executor = make_executor(kind, ctx)
        executor.add_node(node)
        while len(got) < 200 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        assert got == list(range(200))
    finally:
        node.destroy_node()
