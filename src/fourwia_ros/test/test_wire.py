"""FourwiaNode's wire: decoded raw subscriptions, views published as CDR, the `wire` parameter.

One process, one rclpy context of its own, spun by the nodes' default executor
(fourwia_ros.run.make_executor); messages go through DDS as between the nodes.
"""

from __future__ import annotations

import os
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from fourwia_msgs.msg import PlantTruth
from fourwia_ros import cdr
from fourwia_ros.base_node import DEFAULT_EXECUTOR, FourwiaNode
from fourwia_ros.qos import SENSOR_QOS
from fourwia_ros.run import make_executor


@pytest.fixture
def ctx():
    context = Context()
    rclpy.init(context=context, domain_id=1 + (os.getpid() + 71) % 200)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def spin_until(executor, done, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, 'timed out'
        executor.spin_once(timeout_sec=0.05)


def _joint_state(stamp_s: int) -> JointState:
    js = JointState(name=['wheel_fl', 'front_steer'], position=[0.5, -0.1],
                    velocity=[20.0, 0.0])
    js.header.stamp.sec = stamp_s
    js.header.frame_id = 'base_link'
    return js


def test_decoded_subscription_reads_views_and_refuses_malformed_bytes(ctx):
    node = FourwiaNode('wire_test', context=ctx)
    sender = Node('wire_sender', context=ctx)
    executor = make_executor(DEFAULT_EXECUTOR, context=ctx)
    executor.add_node(node)
    executor.add_node(sender)
    got = []
    sub = node.create_decoded_subscription(JointState, '/wire_js', got.append, SENSOR_QOS)
    pub = sender.create_publisher(JointState, '/wire_js', SENSOR_QOS)
    try:
        spin_until(executor, lambda: sub.get_publisher_count() > 0
                   and pub.get_subscription_count() > 0)
        good = serialize_message(_joint_state(7))
        pub.publish(good[:30])                          # cut short: refused, not handed on
        pub.publish(_joint_state(8))                    # a typed publish (rclpy's CDR)
        pub.publish(good)                               # bytes
        spin_until(executor, lambda: len(got) == 2)
        assert [v.header.stamp.sec for v in got] == [8, 7]
        assert isinstance(got[0], cdr.View)
        assert got[0].name == ['wheel_fl', 'front_steer'] and got[0].velocity == [20.0, 0.0]
        assert node.input_errors == {'malformed': 1}
    finally:
        executor.shutdown()
        node.destroy_node()
        sender.destroy_node()


@pytest.mark.parametrize('wire', ['cdr', 'rclpy'])
def test_published_views_arrive_as_the_message(ctx, wire):
    node = FourwiaNode('wire_pub', context=ctx,
                       parameter_overrides=[Parameter('wire', value=wire)])
    assert node.get_parameter('wire').value == wire
    listener = Node('wire_listener', context=ctx)
    executor = make_executor(DEFAULT_EXECUTOR, context=ctx)
    executor.add_node(node)
    executor.add_node(listener)
    got = []
    listener.create_subscription(PlantTruth, '/wire_truth', got.append, SENSOR_QOS)
    pub = node.create_publisher(PlantTruth, '/wire_truth', SENSOR_QOS)
    try:
        spin_until(executor, lambda: pub.get_subscription_count() > 0)
        msg = node.new_message(PlantTruth)
        assert isinstance(msg, cdr.View) == (wire == 'cdr')
        msg.header.stamp.sec = 3
        msg.sim_time = 1.25
        msg.k = [30.0, 30.0, 30.0, 9.0]
        msg.x = -4.5
        node.publish(pub, msg)
        spin_until(executor, lambda: len(got) == 1)
        want = PlantTruth(sim_time=1.25, k=[30.0, 30.0, 30.0, 9.0], x=-4.5)
        want.header.stamp.sec = 3
        assert got[0] == want
        assert node.published['/wire_truth'] == 1
    finally:
        executor.shutdown()
        node.destroy_node()
        listener.destroy_node()
