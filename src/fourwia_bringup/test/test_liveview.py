"""fourwia_bringup.liveview: a Foxglove WebSocket client sees the channels and the messages."""

from __future__ import annotations

import json
import os
import socket
import struct
import threading
import time

from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from fourwia_bringup.bag import MessageDefinitionCache
from fourwia_bringup.bringup import run
from fourwia_bringup.graph import pick_domain_id
from fourwia_bringup.liveview import SUBPROTOCOL, LiveView, build_arg_parser, is_latched, main
from fourwia_bringup.options import build_parser, validate
from fourwia_ros.qos import LATCHED_QOS, OUTPUT_QOS, TF_QOS

pytestmark = pytest.mark.graph


class FoxgloveClient:
    """The client side of the protocol, as much as the tests need."""

    def __init__(self, port: int) -> None:
        self.ws = connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                          open_timeout=10).__enter__()
        self.channels: dict[str, dict] = {}
        self.server_info: dict | None = None
        self.times: list[int] = []
        self._subs: dict[int, str] = {}

    def read(self, timeout_s: float):
        """One frame: ('json', dict) or ('message', topic, log_time_ns, payload)."""
        frame = self.ws.recv(timeout=timeout_s)
        if isinstance(frame, str):
            op = json.loads(frame)
            if op['op'] == 'serverInfo':
                self.server_info = op
            elif op['op'] == 'advertise':
                for ch in op['channels']:
                    self.channels[ch['topic']] = ch
            return ('json', op)
        if frame[0] == 1:
            sub_id, log_ns = struct.unpack_from('<IQ', frame, 1)
            return ('message', self._subs[sub_id], log_ns, bytes(frame[13:]))
        if frame[0] == 2:
            self.times.append(struct.unpack_from('<Q', frame, 1)[0])
        return ('other', frame[0])

    def wait_channels(self, topics, timeout_s: float = 15.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not set(topics) <= set(self.channels):
            assert time.monotonic() < deadline, f'advertised only {sorted(self.channels)}'
            try:
                self.read(0.2)
            except TimeoutError:
                pass

    def subscribe(self, topics) -> None:
        subs = []
        for i, topic in enumerate(topics, start=len(self._subs) + 1):
            self._subs[i] = topic
            subs.append({'id': i, 'channelId': self.channels[topic]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def messages(self, want: dict[str, int], timeout_s: float = 15.0) -> dict[str, list]:
        got: dict[str, list] = {t: [] for t in want}
        deadline = time.monotonic() + timeout_s
        while any(len(got[t]) < n for t, n in want.items()):
            assert time.monotonic() < deadline, {t: len(v) for t, v in got.items()}
            try:
                frame = self.read(0.2)
            except TimeoutError:
                continue
            if frame[0] == 'message':
                got[frame[1]].append(frame[2:])
        return got

    def close(self) -> None:
        self.ws.__exit__(None, None, None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture
def ros():
    ctx = Context()
    domain_id = pick_domain_id(int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())))
    rclpy.init(context=ctx, domain_id=domain_id)
    executor = SingleThreadedExecutor(context=ctx)
    stop = threading.Event()
    nodes = []

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.02)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield ctx, add
    finally:
        stop.set()
        thread.join(5.0)
        for node in nodes:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)


def test_channels_advertised_and_messages_forwarded(ros):
    ctx, add = ros
    source = add(Node('source', context=ctx))
    pub_odom = source.create_publisher(Odometry, '/odom', OUTPUT_QOS)
    pub_desc = source.create_publisher(String, 'robot_description', LATCHED_QOS)
    pub_desc.publish(String(data='<robot name="x"/>'))     # latched before anyone listens
    view = add(LiveView(port=0, context=ctx))
    sent = []

    def tick():
        msg = Odometry()
        msg.header.frame_id = 'odom'
        msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 5_000_000 * len(sent)
        msg.pose.pose.position.x = 0.5 * len(sent)
        pub_odom.publish(serialize_message(msg))
        sent.append(msg)
    source.create_timer(0.01, tick)

    client = FoxgloveClient(view.port)
    try:
        client.wait_channels(['/odom', '/robot_description'])
        assert client.server_info['name'] == 'fourwia'
        defs = MessageDefinitionCache()
        for topic, type_name in (('/odom', 'nav_msgs/msg/Odometry'),
                                 ('/robot_description', 'std_msgs/msg/String')):
            ch = client.channels[topic]
            assert (ch['encoding'], ch['schemaName'], ch['schemaEncoding']) == \
                ('cdr', type_name, 'ros2msg')
            assert ch['schema'] == defs.full_text(type_name)    # the bag writer's schema text
        client.subscribe(['/odom', '/robot_description'])
        got = client.messages({'/odom': 20, '/robot_description': 1})
        # the latched description reaches a client that came after it was published
        (_, payload), = got['/robot_description']
        assert deserialize_message(payload, String).data == '<robot name="x"/>'
        # stream messages arrive as published (bytes forwarded), in order
        xs = [deserialize_message(p, Odometry).pose.pose.position.x for _, p in got['/odom']]
        assert xs == sorted(xs) and len(set(xs)) == len(xs)
        assert all(x in [m.pose.pose.position.x for m in sent] for x in xs)
        # log time = the node clock (wall here: no use_sim_time), broadcast as server time too
        now = time.time_ns()
        assert all(abs(now - t) < 30e9 for t, _ in got['/odom'])
        assert view.received['/odom'] >= 20
    finally:
        client.close()


def test_refuses_the_old_subprotocol_and_a_taken_port(ros, capsys):
    ctx, add = ros
    view = add(LiveView(port=0, context=ctx))
    with pytest.raises(InvalidStatus):
        connect(f'ws://127.0.0.1:{view.port}', subprotocols=['foxglove.websocket.v1'],
                open_timeout=5)
    # a second server on the same port: a clear error, exit 1
    assert main(['liveview', '--port', str(view.port)]) == 1
    assert 'cannot serve on 127.0.0.1' in capsys.readouterr().err


def test_command_line_and_latched_topics():
    opts = build_arg_parser().parse_args([])
    assert (opts.host, opts.port) == ('127.0.0.1', 8765)
    assert main(['liveview', '--port', '70000']) == 2
    tl = [LATCHED_QOS]
    assert is_latched('/tf_static', tl) and is_latched('/car1/robot_description', tl)
    assert is_latched('/robot_description', tl) and is_latched('/car2/plant/done', tl)
    assert not is_latched('/car1/tf_static', tl)        # /tf_static is absolute
    assert not is_latched('/wheel_states', [OUTPUT_QOS])  # a stream, though transient local
    assert not is_latched('/robot_description', [LATCHED_QOS, TF_QOS])   # one volatile offer


def test_bringup_serves_the_running_graph(tmp_path):
    """scripts/bringup.py --foxglove PORT: the graph's channels are advertised, /tf and the
    sensor streams arrive logged at the sim clock, the latched description reaches a client."""
    port = _free_port()
    opts = build_parser().parse_args([
        '--scenario', 'j-turn', '--duration', '3', '--foxglove', str(port), '--quiet',
        '--domain-id', str(pick_domain_id()), '--log-dir', str(tmp_path / 'logs')])
    validate(opts)
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(summary=run(opts)), daemon=True)
    runner.start()
    deadline = time.monotonic() + 60.0
    client = None
    while client is None:
        assert runner.is_alive() and time.monotonic() < deadline, 'no live view server'
        try:
            client = FoxgloveClient(port)
        except OSError:
            time.sleep(0.2)
    try:
        topics = ['/tf', '/tf_static', '/robot_description', '/wheel_states', '/odom',
                  '/fault_diagnosis', '/wheel_torque_cmd', '/controller/status', '/clock']
        client.wait_channels(topics, timeout_s=60.0)
        assert client.channels['/tf']['schemaName'] == 'tf2_msgs/msg/TFMessage'
        client.subscribe(['/tf', '/robot_description', '/fault_diagnosis', '/tf_static'])
        got = client.messages({'/tf': 50, '/robot_description': 1, '/fault_diagnosis': 50,
                               '/tf_static': 1}, timeout_s=60.0)
    finally:
        client.close()
    runner.join(120.0)
    assert 'summary' in result, 'the run did not finish'
    for log_ns, payload in got['/tf']:
        tf, *moving = deserialize_message(payload, TFMessage).transforms
        assert len(moving) == 6          # steering x 2, spin x 4
        assert (tf.header.frame_id, tf.child_frame_id) == ('odom', 'base_link')
        stamp_ns = tf.header.stamp.sec * 10**9 + tf.header.stamp.nanosec
        assert stamp_ns <= 3.0e9
        assert abs(log_ns - stamp_ns) < 0.5e9      # logged at the sim clock, not wall time
    (_, desc), *_ = got['/robot_description']
    assert '<robot name="fourwia">' in deserialize_message(desc, String).data
    (_, static), *_ = got['/tf_static']
    assert len(deserialize_message(static, TFMessage).transforms) == 4


def test_bringup_foxglove_options():
    parse = build_parser().parse_args
    assert parse([]).foxglove is None
    opts = parse(['--foxglove'])
    assert (opts.foxglove, opts.foxglove_host) == (8765, '127.0.0.1')
    opts = parse(['--foxglove', '9001', '--foxglove-host', '0.0.0.0'])
    assert (opts.foxglove, opts.foxglove_host) == (9001, '0.0.0.0')
    validate(opts)
    for bad in ('0', '70000'):
        with pytest.raises(ValueError, match='a TCP port'):
            validate(parse(['--foxglove', bad]))
