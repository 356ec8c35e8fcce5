"""fourwia_ros.run.subscribe_take_all: every message once, in order, on either executor."""

from __future__ import annotations

import os
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Header

from fourwia_ros.qos import RECORD_QOS
from fourwia_ros.run import make_executor
from fourwia_ros.take import subscribe_take_all

_DOMAIN = (int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())) + 61) % 100 + 1


# (not events with message info: Jazzy's EventsExecutor cannot call such a callback)
@pytest.mark.parametrize('kind, with_info', [('events', False), ('single', False),
                                             ('single', True)])
def test_every_message_once_in_order(kind, with_info):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=_DOMAIN)
    try:
        node = Node('take_all_probe', context=ctx)
        got: list[int] = []
        infos: list[object] = []

        if with_info:
            def on_msg(msg, info):
                got.append(int(msg.frame_id))
                infos.append(info)
        else:
            def on_msg(msg):
                got.append(int(msg.frame_id))
        sub = subscribe_take_all(node, Header, 'take_all', on_msg, RECORD_QOS,
                                 with_info=with_info)
        pub = node.create_publisher(Header, 'take_all', RECORD_QOS)
        deadline = time.monotonic() + 10.0
        while sub.get_publisher_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        for i in range(200):              # all queued before the first spin: one burst
            pub.publish(Header(frame_id=str(i)))
        executor = make_executor(kind, ctx)
        executor.add_node(node)
        while len(got) < 200 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert got == list(range(200))
        if with_info:
            assert all(isinstance(i, dict) and 'source_timestamp' in i for i in infos)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
