"""Recorder node: serialized (raw) subscriptions written to a rosbag2 MCAP bag.

Behaves like ``ros2 bag record -s mcap``: topics are subscribed once a publisher is
discovered, with a request QoS adapted to the publishers' offers (reliable only if all are,
transient_local only if all are), and each topic's offered profiles go into the bag.
Log time is the node clock at reception (``use_sim_time`` honoured); publish time is the
header stamp where the message has one, else the middleware's source timestamp.

On SIGINT/SIGTERM the node drains what the middleware has already received, then closes the
bag (summary, index, metadata.yaml) and prints the per-topic counts.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import re
import signal
import sys
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from fourwia_bringup.bag import BagWriter, full_type_name
from fourwia_bringup.rosutil import (
    adapt_request_to_offers,
    is_hidden_topic,
    message_class,
    qos_to_dict,
)
from fourwia_ros.base_node import DEFAULT_EXECUTOR, EXECUTORS
from fourwia_ros.dds import use_fourwia_profiles
from fourwia_ros.run import make_executor
from fourwia_ros.take import subscribe_take_all

DEFAULT_QOS_DEPTH = 1000



class Recorder(Node):
    """Record topics to a bag.

    :param output: bag directory to create (None: rosbag2_YYYY_MM_DD-HH_MM_SS in cwd).
    :param topics: topics to record (ignored entries none; duplicates ignored).
    :param record_all: record every discovered topic (hidden ones only if include_hidden).
    :param regex: record the discovered topics this regular expression finds (re.search), as
        ``ros2 bag record --regex``; hidden ones only if include_hidden.
    :param topic_types: topic -> type to subscribe before any publisher is discovered
        (request QoS reliable + volatile, as rosbag2 uses when no publisher is known).
    :param include_hidden: with record_all, also record topics with a '_' path component.
    :param exclude: topics never recorded.
    :param qos_depth: keep_last depth of each subscription (the recorder's slack).
    :param discovery_period_s: how often the graph is polled for new topics.
    :param compression: chunk compression 'zstd', 'lz4' or 'none'.
    :param flush_interval_s: close a chunk at least this often (bounds the loss on SIGKILL).
    :param custom_data: strings for metadata.yaml custom_data.
    :param node_name: the node's name.
    :param context: rclpy context (None: the default one).
    :param message_info: take each message with its middleware info (the source timestamp,
        the publish time of a message without a header stamp). False for rclpy's
        EventsExecutor, which in Jazzy cannot call a callback that takes message info
        (SystemError 'null argument to internal routine'): such messages then get their
        receive time as publish time.
    :raises ValueError: if neither topics nor record_all nor topic_types are given.
    :raises FileExistsError: if the output exists.
    """

    def __init__(self, output: str | None = None, topics: Sequence[str] = (),
                 record_all: bool = False, *, regex: str | None = None,
                 topic_types: dict[str, str] | None = None,
                 include_hidden: bool = False, exclude: Sequence[str] = (),
                 qos_depth: int = DEFAULT_QOS_DEPTH, discovery_period_s: float = 0.1,
                 compression: str = 'zstd', flush_interval_s: float = 1.0,
                 custom_data: dict[str, str] | None = None,
                 node_name: str = 'recorder', context: Context | None = None,
                 message_info: bool = True) -> None:
        if not topics and not record_all and not topic_types and not regex:
            raise ValueError('nothing to record: give topics, topic_types, a regex or '
                             'record_all')
        try:
            self._regex = re.compile(regex) if regex else None
        except re.error as err:
            raise ValueError(f'regex {regex!r}: {err}') from None
        if qos_depth < 1:
            raise ValueError(f'qos_depth must be >= 1, got {qos_depth}')
        super().__init__(node_name, context=context)
        self._wanted = [self.resolve_topic_name(t) for t in topics]
        self._record_all = record_all
        self._include_hidden = include_hidden
        self._exclude = {self.resolve_topic_name(t) for t in exclude}
        self._qos_depth = int(qos_depth)
        self._writer = BagWriter(output, compression=compression,
                                 flush_interval_s=flush_interval_s, custom_data=custom_data)
        self._topic_subs: dict[str, Any] = {}
        self._failed: set[str] = set()
        self._pending_channel: dict[str, str] = {}
        self._received: dict[str, int] = {}
        self._matched: dict[str, int] = {}      # publishers each subscription has matched
        self._closed = False
        self._message_info = message_info
        for topic, type_name in (topic_types or {}).items():
            name = self.resolve_topic_name(topic)
            self._subscribe(name, full_type_name(type_name), [])
            if name not in self._wanted:
                self._wanted.append(name)
        self._discover()
        self._discovery_timer = self.create_timer(discovery_period_s, self._discover)
        self._flush_timer = self.create_timer(max(0.05, flush_interval_s), self._writer.flush)
        self.get_logger().info(f'Recording to {self._writer.path}')

    @property
    def bag_path(self) -> str:
        """The bag directory being written."""
        return self._writer.path

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per subscribed topic."""
        counts = {t: 0 for t in self._topic_subs}
        counts.update(self._writer.message_counts)
        return counts

    @property
    def subscribed_topics(self) -> list[str]:
        """Topics subscribed so far."""
        return sorted(self._topic_subs)

    def _want(self, topic: str) -> bool:
        if topic in self._exclude or topic in self._topic_subs or topic in self._failed:
            return False
        if topic in self._wanted:
            return True
        if not self._include_hidden and is_hidden_topic(topic):
            return False
        if self._regex is not None:
            return self._regex.search(topic) is not None
        return self._record_all

    def _discover(self) -> None:
        if self._closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if not self._want(topic):
                continue
            if len(types) != 1:
                self.get_logger().warn(f'{topic} has several types {types}: not recorded')
                self._failed.add(topic)
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # subscribe once a publisher offers its QoS
            self._subscribe(topic, full_type_name(types[0]), publishers)
        self._log_matches()

    def _log_matches(self) -> None:
        """Log each subscription whose matched-publisher count rose: from then on its reader
        gets what those publishers send (DDS matches the two sides separately, so a publisher
        seeing the recorder does not mean the recorder sees it yet)."""
        for topic, sub in self._topic_subs.items():
            n = sub.get_publisher_count()
            if n > self._matched.get(topic, 0):
                self.get_logger().info(f'{topic}: matched {n} publisher(s)')
            self._matched[topic] = n

    def _subscribe(self, topic: str, type_name: str, publishers: list[Any]) -> None:
        try:
            msg_type = message_class(type_name)
        except (ImportError, ValueError) as err:
            self.get_logger().error(f'{topic}: cannot import {type_name} ({err}): not recorded')
            self._failed.add(topic)
            return
        offered = [p.qos_profile for p in publishers]
        qos = adapt_request_to_offers(offered, self._qos_depth)
        if publishers:
            self._add_channel(topic, type_name, publishers)
        else:
            self._pending_channel[topic] = type_name
        self._received[topic] = 0
        if self._message_info:
            def callback(data, info, t=topic):
                self._on_message(t, data, info)
        else:
            def callback(data, t=topic):
                self._on_message(t, data, None)
        # every event takes all the reader holds (fourwia_ros.run.subscribe_take_all)
        self._topic_subs[topic] = subscribe_take_all(self, msg_type, topic, callback, qos,
                                                     raw=True, with_info=self._message_info)
        self.get_logger().info(
            f'Subscribed to {topic} [{type_name}] reliability={qos.reliability.name} '
            f'durability={qos.durability.name} depth={qos.depth}')

    def _add_channel(self, topic: str, type_name: str, publishers: list[Any]) -> None:
        profiles = [qos_to_dict(p.qos_profile) for p in publishers]
        type_hash = None
        for p in publishers:
            text = str(p.topic_type_hash)
            if text.startswith('RIHS01_'):
                type_hash = text
                break
        try:
            self._writer.add_topic(topic, type_name, profiles, type_description_hash=type_hash)
        except LookupError as err:
            self.get_logger().warn(f'{topic}: {err}; schema left empty')
            self._writer.add_topic(topic, type_name, profiles, type_description_hash=type_hash,
                                   message_definition='')

    def _on_message(self, topic: str, data: bytes, info: dict[str, Any]) -> None:
        if self._closed:
            return
        log_ns = self.get_clock().now().nanoseconds
        if topic in self._pending_channel:
            type_name = self._pending_channel.pop(topic)
            self._add_channel(topic, type_name, self.get_publishers_info_by_topic(topic))
        self._received[topic] += 1
        source = info.get('source_timestamp') if isinstance(info, dict) else None
        self._writer.write(topic, data, log_ns, source_time_ns=source)

    @property
    def received_count(self) -> int:
        """Messages received over all topics."""
        return sum(self._received.values())

    def drain(self, executor: Any, idle_s: float = 0.3,
              max_s: float = 10.0) -> None:
        """Take what the middleware holds: spin until no message came for idle_s.

        :param executor: the executor holding this node.
        :param idle_s: quiet time that ends the drain.
        :param max_s: upper bound of the drain.
        """
        start = time.monotonic()
        last_count, last_change = self.received_count, start
        while True:
            now = time.monotonic()
            if now - last_change >= idle_s or now - start >= max_s:
                return
            executor.spin_once(timeout_sec=0.02)
            if self.received_count != last_count:
                last_count, last_change = self.received_count, time.monotonic()

    def close(self) -> dict[str, Any]:
        """Stop recording and finish the bag.

        :return: the bag information written to metadata.yaml.
        """
        if self._closed and self._writer.info is not None:
            return self._writer.info
        self._closed = True
        for topic, type_name in list(self._pending_channel.items()):
            self._writer.add_topic(topic, type_name, [])
        self._pending_channel.clear()
        return self._writer.close()


def build_arg_parser() -> argparse.ArgumentParser:
    """Return the recorder's command-line parser.

    :return: the parser.
    """
    parser = argparse.ArgumentParser(
        prog='recorder', description='Record topics to a rosbag2-compatible MCAP bag.')
    parser.add_argument('topics', nargs='*', help='topics to record (same as --topics)')
    parser.add_argument('--topics', dest='topic_list', nargs='+', default=[],
                        metavar='TOPIC', help='topics to record')
    parser.add_argument('-a', '--all', action='store_true', help='record all topics')
    parser.add_argument('-e', '--regex', default=None, metavar='REGEX',
                        help='record the topics this regular expression finds (with --all '
                        'too: only those)')
    parser.add_argument('--include-hidden-topics', action='store_true',
                        help='with --all, also record hidden topics')
    parser.add_argument('--exclude', nargs='+', default=[], metavar='TOPIC',
                        help='topics not to record')
    parser.add_argument('--type', dest='types', action='append', default=[],
                        metavar='TOPIC=TYPE',
                        help='subscribe TOPIC as TYPE before its publisher appears (not '
                        "TOPIC:=TYPE: rcl takes a bare 'a:=b' argument as a remap rule)")
    parser.add_argument('-o', '--output', default=None,
                        help='bag directory to create (default rosbag2_YYYY_MM_DD-HH_MM_SS)')
    parser.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                        help='MCAP chunk compression')
    parser.add_argument('--qos-depth', type=int, default=DEFAULT_QOS_DEPTH,
                        help='keep_last depth of each subscription')
    parser.add_argument('--flush-interval', type=float, default=1.0, metavar='S',
                        help='close a chunk at least every S seconds')
    parser.add_argument('--polling-interval', type=float, default=0.1, metavar='S',
                        help='topic discovery period')
    parser.add_argument('--custom-data', nargs='+', default=[], metavar='KEY=VALUE',
                        help='strings stored in metadata.yaml custom_data (as rosbag2 does)')
    parser.add_argument('--executor', choices=EXECUTORS, default=DEFAULT_EXECUTOR,
                        help='executor the recorder spins on: single (SingleThreadedExecutor) '
                        f'or events (EventsExecutor) (default {DEFAULT_EXECUTOR})')
    parser.add_argument('--summary-json', default=None, metavar='FILE',
                        help='write {"bag":..., "counts": {...}} to FILE at exit')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM; print the counts as JSON on stdout.

    :param argv: command-line arguments (default sys.argv; ROS arguments allowed).
    :return: exit code.
    """
    args_in = list(sys.argv if argv is None else ['recorder', *argv])
    use_fourwia_profiles()
    rclpy.init(args=args_in, signal_handler_options=SignalHandlerOptions.NO)
    cli = remove_ros_args(args_in)[1:]
    args = build_arg_parser().parse_args(cli)
    topic_types = {}
    for item in args.types:
        topic, sep, type_name = item.replace(':=', '=', 1).partition('=')
        if not sep or not topic or not type_name:
            print(f'error: --type expects TOPIC=TYPE, got {item!r}', file=sys.stderr)
            rclpy.try_shutdown()
            return 2
        topic_types[topic] = type_name
    custom_data = {}
    for item in args.custom_data:
        key, sep, value = item.partition('=')
        if not sep or not key:
            print(f'error: --custom-data expects KEY=VALUE, got {item!r}', file=sys.stderr)
            rclpy.try_shutdown()
            return 2
        custom_data[key] = value
    stop = {'signal': None}

    def on_signal(signum: int, _frame: Any) -> None:
        stop['signal'] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        recorder = Recorder(args.output, list(args.topics) + list(args.topic_list), args.all,
                            regex=args.regex, topic_types=topic_types,
                            include_hidden=args.include_hidden_topics, exclude=args.exclude,
                            qos_depth=args.qos_depth, discovery_period_s=args.polling_interval,
                            compression=args.compression, flush_interval_s=args.flush_interval,
                            custom_data=custom_data, message_info=args.executor != 'events')
    except (ValueError, FileExistsError, OSError) as err:
        print(f'error: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = make_executor(args.executor)
    executor.add_node(recorder)
    code = 0
    drained = 0
    try:
        while stop['signal'] is None and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
        recorder.drain(executor)
        if args.executor != 'single':
            # a wait set sees every reader still holding data, whatever events were signalled;
            # what it takes is reported (none expected: the events executor takes it all)
            executor.remove_node(recorder)
            single = SingleThreadedExecutor()
            single.add_node(recorder)
            before = recorder.received_count
            recorder.drain(single)
            drained = recorder.received_count - before
            single.remove_node(recorder)
            single.shutdown()
            executor.add_node(recorder)
    except ExternalShutdownException:
        pass
    except Exception as err:  # noqa: BLE001 - still close the bag, then report
        recorder.get_logger().error(f'recorder failed: {err!r}')
        code = 1
    finally:
        info = recorder.close()
        counts = recorder.message_counts
        summary = {'bag': recorder.bag_path, 'message_count': info['message_count'],
                   'counts': counts, 'taken_by_final_drain': drained}
        if args.summary_json:
            with open(args.summary_json, 'w', encoding='utf-8') as f:
                json.dump(summary, f, indent=2)
        print(json.dumps(summary), flush=True)
        executor.remove_node(recorder)
        recorder.destroy_node()
        rclpy.try_shutdown()
    return code


recorder_main = main

if __name__ == '__main__':
    sys.exit(main())
