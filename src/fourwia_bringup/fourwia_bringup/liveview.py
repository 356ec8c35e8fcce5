"""Live view: the graph's topics served to Foxglove over its WebSocket protocol (foxglove-sdk).

``scripts/bringup.py --foxglove [PORT]`` starts this node as a process beside the graph; it
also runs alone (``install/fourwia_bringup/lib/fourwia_bringup/liveview --port 8765``, or
``ros2 run fourwia_bringup liveview`` on a full install) next to any running graph.

Each topic that has a publisher becomes a Foxglove channel: ``ros2msg`` schema (the full
definition text the bag writer stores, from :class:`fourwia_bringup.bag.MessageDefinitionCache`),
``cdr`` encoding; the node subscribes raw and forwards the serialized bytes unchanged, logged at
the node's clock (``use_sim_time``: the sim clock in lockstep), which it also broadcasts as the
server time. Streams are taken best effort (a viewer that falls behind loses frames, never slows
the graph); the latched topics (:data:`LATCHED_TOPICS`: ``/tf_static``, ``robot_description``,
``/diagnostics``, ``plant/done``) are taken reliable, transient local, so a viewer that connects
late still has them: the server keeps each latched topic's newest message and logs it again
for every new client (foxglove-sdk delivers only what is logged after a client subscribes).

The server listens on 127.0.0.1 unless another host is given (``--host 0.0.0.0`` exposes it to
the network: the protocol has no authentication).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import signal
import sys
import threading
from typing import Any

import foxglove
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from fourwia_bringup.bag import MessageDefinitionCache, full_type_name
from fourwia_bringup.rosutil import adapt_request_to_offers, is_hidden_topic, message_class
from fourwia_ros.dds import use_fourwia_profiles

DEFAULT_PORT = 8765
DEFAULT_HOST = '127.0.0.1'
SUBPROTOCOL = 'foxglove.sdk.v1'
LATCHED_TOPICS = ('/tf_static', '/diagnostics', 'robot_description', 'plant/done')
"""Latched topics of the graph: absolute names as ROS defines them, relative ones under any
namespace."""
LATCHED_DEPTH = 10
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
"""What the live view takes the streams with (matches reliable and best-effort offers)."""



def is_latched(topic: str, offered: Sequence[QoSProfile]) -> bool:
    """True for a latched topic: one of :data:`LATCHED_TOPICS` (under any namespace) offered
    transient local by every publisher.

    By name because discovery does not carry the offered depth, and the graph's streams are
    offered transient local too (fourwia_ros.qos.OUTPUT_QOS).
    """
    named = any(topic == t or (not t.startswith('/') and topic.endswith('/' + t))
                for t in LATCHED_TOPICS)
    return named and bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)


class _Listener(foxglove.ServerListener):
    """Replays the newest message of each latched channel to a client that subscribes."""

    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        # Called before the server sends to the new subscription: replay from the node's
        # next time tick (0.1 s), not from here.
        self.view.request_replay(channel.topic)


class LiveView(Node):
    """Serve the graph's topics on a Foxglove WebSocket server (see the module doc).

    :param host: address the server binds (default loopback).
    :param port: TCP port (0: any free port; :attr:`port` tells which).
    :param topics: topics to serve (empty: every topic with a publisher, hidden ones excepted).
    :param exclude: topics never served.
    :param discovery_period_s: how often the graph is polled for new topics.
    :param node_name: the node's name.
    :param context: rclpy context (None: the default one).
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 topics: Sequence[str] = (), exclude: Sequence[str] = (),
                 discovery_period_s: float = 0.2, node_name: str = 'liveview',
                 context: Any = None) -> None:
        super().__init__(node_name, context=context)
        self._wanted = {self.resolve_topic_name(t) for t in topics}
        self._exclude = {self.resolve_topic_name(t) for t in exclude}
        self._definitions = MessageDefinitionCache()
        self._fox = foxglove.Context()
        self._lock = threading.Lock()
        self._channels: dict[str, Any] = {}
        self._subs: dict[str, Any] = {}
        self._latched: dict[str, tuple[bytes, int] | None] = {}
        self._replay: set[str] = set()
        self._failed: set[str] = set()
        self.received: dict[str, int] = {}
        self.server = foxglove.start_server(
            name='fourwia', host=host, port=port, context=self._fox,
            capabilities=[foxglove.Capability.Time], server_listener=_Listener(self))
        self._discover()
        self.create_timer(discovery_period_s, self._discover)
        self.create_timer(0.1, self._tick)
        self.get_logger().info(f'Foxglove live view on ws://{host}:{self.port} '
                               f'(subprotocol {SUBPROTOCOL})')

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return int(self.server.port)

    @property
    def served_topics(self) -> list[str]:
        """Topics with a channel so far."""
        return sorted(self._channels)

    def _want(self, topic: str) -> bool:
        if topic in self._exclude or topic in self._subs or topic in self._failed:
            return False
        if self._wanted:
            return topic in self._wanted
        return not is_hidden_topic(topic)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if not self._want(topic):
                continue
            if len(types) != 1:
                self.get_logger().warn(f'{topic} has several types {types}: not served')
                self._failed.add(topic)
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if publishers:
                self._serve(topic, full_type_name(types[0]),
                            [p.qos_profile for p in publishers])

    def _serve(self, topic: str, type_name: str, offered: list[QoSProfile]) -> None:
        try:
            msg_type = message_class(type_name)
            definition = self._definitions.full_text(type_name)
        except (ImportError, ValueError, LookupError) as err:
            self.get_logger().error(f'{topic}: no definition of {type_name} ({err}): not served')
            self._failed.add(topic)
            return
        schema = foxglove.Schema(name=type_name, encoding='ros2msg',
                                 data=definition.encode('utf-8'))
        self._channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding='cdr',
                                                 context=self._fox)
        latched = is_latched(topic, offered)
        if latched:
            self._latched[topic] = None
        qos = adapt_request_to_offers(offered, LATCHED_DEPTH) if latched else STREAM_QOS
        self.received[topic] = 0
        self._subs[topic] = self.create_subscription(
            msg_type, topic, lambda data, t=topic: self._forward(t, data), qos, raw=True)
        self.get_logger().info(f'serving {topic} [{type_name}]'
                               + (' (latched)' if latched else ''))

    def _forward(self, topic: str, data: bytes) -> None:
        log_ns = self.get_clock().now().nanoseconds
        self.received[topic] += 1
        with self._lock:
            if topic in self._latched:
                self._latched[topic] = (data, log_ns)
                # a replay still pending is served by this message (no second copy)
                self._replay.discard(topic)
        self._channels[topic].log(data, log_time=log_ns)

    def request_replay(self, topic: str) -> None:
        """Log a latched topic's newest message again at the next tick (a client subscribed;
        the other subscribers of the channel get the copy too)."""
        with self._lock:
            if topic in self._latched:
                self._replay.add(topic)

    def _tick(self) -> None:
        with self._lock:
            held = [(t, self._latched[t]) for t in self._replay]
            self._replay.clear()
        for topic, item in held:
            if item is not None:
                self._channels[topic].log(item[0], log_time=item[1])
        self.server.broadcast_time(self.get_clock().now().nanoseconds)

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def build_arg_parser() -> argparse.ArgumentParser:
    """The live view's command line."""
    ap = argparse.ArgumentParser(prog='liveview', description='Serve the ROS graph to Foxglove '
                                 '(WebSocket, ros2msg schemas, cdr messages).')
    ap.add_argument('--host', default=DEFAULT_HOST,
                    help=f'address to bind (default {DEFAULT_HOST}; 0.0.0.0 = every interface)')
    ap.add_argument('--port', type=int, default=DEFAULT_PORT,
                    help=f'TCP port (default {DEFAULT_PORT}; 0 = any free port)')
    ap.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                    help='serve only these topics (default: all)')
    ap.add_argument('--exclude', nargs='+', default=[], metavar='TOPIC')
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv if argv is None else argv)
    opts = build_arg_parser().parse_args(remove_ros_args(args_in)[1:])
    if not 0 <= opts.port <= 65535:
        print(f'liveview: error: --port {opts.port} outside [0, 65535]', file=sys.stderr)
        return 2
    use_fourwia_profiles()
    rclpy.init(args=args_in)
    try:
        view = LiveView(opts.host, opts.port, opts.topics, opts.exclude)
    except RuntimeError as err:      # the port is taken, or the host cannot be bound
        print(f'liveview: error: cannot serve on {opts.host}:{opts.port}: {err}',
              file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = SingleThreadedExecutor()
    executor.add_node(view)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print(f'liveview: forwarded {sum(view.received.values())} messages on '
              f'{len(view.received)} topics', flush=True)
        view.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
