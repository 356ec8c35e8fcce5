"""Replay a bag: republish its serialized messages, timed as recorded or in lockstep.

Timed mode behaves like ``ros2 bag play``: messages go out in log-time order at their
recorded spacing divided by ``rate``, from ``start_offset_s`` into the bag, optionally looped,
each topic offered the QoS its recorded publishers offered (when they agree; rosbag2's
default otherwise), and ``/clock`` published from bag time for ``use_sim_time`` nodes.
Before the first message the player waits until every topic has a matched subscription
(bounded by a timeout), so nothing is lost at start; at the end it waits for reliable
readers to acknowledge.

Lockstep mode drops the timing: after each *trigger* message the player waits until the
node under test has answered (an acknowledgement topic carrying the trigger's header stamp,
any new message on it, and/or a caller's condition), then sends the next message. This feeds
a node its inputs in order, each exactly once, however slow the node is.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import sys
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from fourwia_bringup.bag import (
    BagMessage,
    BagReader,
    MessageDefinitionCache,
    adapt_offer_to_recorded_offers,
    full_type_name,
    stamp_from_cdr,
)
from fourwia_bringup.playback import Lockstep, LockstepTimeoutError, PlayOptions, PlayResult
from fourwia_bringup.rosutil import message_class, qos_from_dict
from fourwia_ros.dds import use_fourwia_profiles

CLOCK_TOPIC = '/clock'


class Player(Node):
    """Republish a bag's messages (see the module docstring).

    :param bag: bag directory or .mcap file.
    :param options: play options.
    :param lockstep: lockstep settings (None: timed playback).
    :param node_name: the node's name.
    :param context: rclpy context (None: the default one).
    :raises ValueError: on invalid options or unknown topics.
    """

    def __init__(self, bag: str, options: PlayOptions | None = None,
                 lockstep: Lockstep | None = None, node_name: str = 'player',
                 context: Context | None = None) -> None:
        self.options = options or PlayOptions()
        self.options.validate()
        self.lockstep = lockstep
        if lockstep is not None:
            lockstep.validate()
        super().__init__(node_name, context=context)
        self.reader = BagReader(bag)
        bag_topics = self.reader.topics
        wanted = list(bag_topics) if self.options.topics is None else list(self.options.topics)
        unknown = [t for t in wanted if t not in bag_topics]
        if unknown:
            raise ValueError(f'topics not in the bag: {unknown} (bag has {sorted(bag_topics)})')
        if self.options.clock_hz > 0.0 or self.options.clock_on_message:
            if CLOCK_TOPIC in wanted:
                self.get_logger().warn('bag /clock not replayed: the player publishes /clock')
                wanted.remove(CLOCK_TOPIC)
            # rclcpp's ClockQoS, as the rosbag2 player uses.
            self._clock_pub = self.create_publisher(
                message_class('rosgraph_msgs/msg/Clock'), CLOCK_TOPIC,
                QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.BEST_EFFORT,
                           durability=DurabilityPolicy.VOLATILE))
        else:
            self._clock_pub = None
        self.topics = wanted
        for topic in self.options.wait_topics or ():
            if topic not in wanted:
                raise ValueError(f'wait topic {topic} is not played (played: {wanted})')
        self._publishers_by_topic: dict[str, Any] = {}
        for topic in wanted:
            info = bag_topics[topic]
            profile = adapt_offer_to_recorded_offers(info.offered_qos_profiles)
            qos = qos_from_dict(profile, depth=self.options.publisher_depth or 10)
            out_topic = self.options.remap.get(topic, topic)
            self._publishers_by_topic[topic] = self.create_publisher(
                message_class(info.type), out_topic, qos)
            self.get_logger().info(
                f'{topic} -> {out_topic} [{info.type}] {profile["reliability"]}, '
                f'{profile["durability"]}, {info.message_count} msgs')
        self._definitions = MessageDefinitionCache()
        self._ack_keys: set[Any] = set()
        self._ack_count = 0
        self._triggers = None
        if lockstep is not None:
            self._setup_lockstep(lockstep)
        self._play_executor = SingleThreadedExecutor(context=self.context)
        self._play_executor.add_node(self)

    def _setup_lockstep(self, lockstep: Lockstep) -> None:
        self._triggers = None if lockstep.trigger_topics is None else set(lockstep.trigger_topics)
        if self._triggers is not None:
            unknown = self._triggers - set(self.topics)
            if unknown:
                raise ValueError(f'lockstep trigger topics not played: {sorted(unknown)}')
        if lockstep.match == 'stamp' and lockstep.trigger_key is None:
            for topic in self._triggers or self.topics:
                type_name = self.reader.topics[topic].type
                if not self._definitions.starts_with_stamp(type_name):
                    raise ValueError(f"match='stamp': trigger {topic} [{type_name}] has no "
                                     'header stamp; give trigger_key')
        if lockstep.ack_topic is None:
            return
        played_as = {self.options.remap.get(t, t) for t in self.topics}
        if lockstep.ack_topic in played_as:
            raise ValueError(f'lockstep ack topic {lockstep.ack_topic} is also played: leave it '
                             'out of the topics (or remap it) so only the node answers on it')
        ack_type = lockstep.ack_type
        if ack_type is None and lockstep.ack_topic in self.reader.topics:
            ack_type = self.reader.topics[lockstep.ack_topic].type
        if ack_type is None:
            raise ValueError(f'lockstep ack topic {lockstep.ack_topic}: give ack_type')
        ack_type = full_type_name(ack_type)
        if (lockstep.match == 'stamp' and lockstep.ack_key is None
                and not self._definitions.starts_with_stamp(ack_type)):
            raise ValueError(f"match='stamp': ack {lockstep.ack_topic} [{ack_type}] has no "
                             'header stamp; give ack_key')
        key_of = lockstep.ack_key or stamp_from_cdr

        def on_ack(data: bytes) -> None:
            self._ack_count += 1
            if lockstep.match == 'stamp':
                self._ack_keys.add(key_of(data))

        self._ack_sub = self.create_subscription(
            message_class(ack_type), lockstep.ack_topic, on_ack,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE), raw=True)

    def publisher_for(self, topic: str) -> Any:
        """Return the publisher of a bag topic.

        :param topic: bag topic name.
        :return: the rclpy publisher.
        """
        return self._publishers_by_topic[topic]

    def wait_for_subscribers(self) -> list[str]:
        """Wait until every wait topic has a matched subscription (or the timeout).

        :return: the topics still without a subscriber.
        """
        opts = self.options
        topics = list(self.topics if opts.wait_topics is None else opts.wait_topics)
        deadline = time.monotonic() + opts.wait_timeout_s
        missing = topics
        while True:
            missing = [t for t in topics
                       if self._publishers_by_topic[t].get_subscription_count() < 1]
            if not missing or time.monotonic() >= deadline:
                break
            self._play_executor.spin_once(timeout_sec=0.02)
        if self.lockstep is not None and self.lockstep.ack_topic is not None:
            while (self.count_publishers(self.lockstep.ack_topic) < 1
                   and time.monotonic() < deadline):
                self._play_executor.spin_once(timeout_sec=0.02)
        if missing:
            self.get_logger().warn(f'no subscriber on {missing} after {opts.wait_timeout_s} s')
        settle_until = time.monotonic() + opts.match_delay_s
        while time.monotonic() < settle_until:
            self._play_executor.spin_once(timeout_sec=max(0.0, settle_until - time.monotonic()))
        return missing

    def _publish_clock(self, bag_time_ns: int) -> None:
        if self._clock_pub is None:
            return
        msg = self._clock_pub.msg_type()
        msg.clock.sec, msg.clock.nanosec = divmod(int(bag_time_ns), 1_000_000_000)
        self._clock_pub.publish(msg)

    def _sleep_until(self, wall_target: float, bag_time_at: Callable[[float], int]) -> None:
        opts = self.options
        clock_period = 1.0 / opts.clock_hz if opts.clock_hz > 0.0 else None
        while True:
            now = time.monotonic()
            if clock_period is not None and now >= self._next_clock:
                self._publish_clock(bag_time_at(now))
                self._next_clock = now + clock_period
            remaining = wall_target - now
            if remaining <= 0.0:
                return
            step = remaining
            if clock_period is not None:
                step = min(step, max(0.0, self._next_clock - now))
            self._play_executor.spin_once(timeout_sec=min(step, 0.05))

    def _wait_lockstep(self, msg: BagMessage, ack_before: int) -> bool:
        lockstep = self.lockstep
        assert lockstep is not None
        if lockstep.match == 'stamp' and lockstep.ack_topic is not None:
            key = (lockstep.trigger_key(msg) if lockstep.trigger_key is not None
                   else stamp_from_cdr(msg.data))
        else:
            key = None
        deadline = time.monotonic() + lockstep.timeout_s
        while True:
            done = True
            if lockstep.ack_topic is not None:
                if lockstep.match == 'stamp':
                    done = key in self._ack_keys
                else:
                    done = self._ack_count > ack_before
            if done and lockstep.condition is not None:
                done = bool(lockstep.condition(msg))
            if done:
                if key is not None:
                    self._ack_keys.discard(key)
                return True
            if time.monotonic() >= deadline:
                text = (f'lockstep: no answer to {msg.topic} (stamp/key {key}) within '
                        f'{lockstep.timeout_s} s')
                if lockstep.on_timeout == 'raise':
                    raise LockstepTimeoutError(text)
                self.get_logger().warn(text)
                return False
            self._play_executor.spin_once(timeout_sec=0.005)

    def play(self, messages: Sequence[BagMessage] | None = None) -> PlayResult:
        """Play the bag (blocking) and return what was published.

        :param messages: play these messages of the bag, in this order, instead of the bag's
            log-time order (e.g. a causal order for lockstep); start, duration and topic
            options then do not filter them, timed mode still spaces them by log time.
        :return: the counts and timing.
        :raises LockstepTimeoutError: in lockstep mode with on_timeout='raise'.
        :raises ValueError: if a given message is on a topic that is not played.
        """
        opts = self.options
        if messages is not None:
            messages = list(messages)
            stray = sorted({m.topic for m in messages} - set(self.topics))
            if stray:
                raise ValueError(f'messages on topics not played: {stray}')
        unmatched = self.wait_for_subscribers() if opts.wait_for_subscribers else []
        first_ns, _ = self.reader.time_range_ns()
        start_ns = first_ns + int(round(opts.start_offset_s * 1e9))
        end_ns = (None if opts.duration_s is None
                  else start_ns + int(round(opts.duration_s * 1e9)))
        published = {t: 0 for t in self.topics}
        timeouts = 0
        loops_done = 0
        wall_first = None
        wall_last = time.monotonic()
        self._next_clock = time.monotonic()
        while rclpy.ok(context=self.context) and (opts.loops == 0 or loops_done < opts.loops):
            wall_start = time.monotonic()

            def bag_time_at(now: float, _ws: float = wall_start) -> int:
                return start_ns + int((now - _ws) * opts.rate * 1e9)

            source = (messages if messages is not None else
                      self.reader.messages(topics=self.topics, start_ns=start_ns,
                                           end_ns=end_ns))
            for msg in source:
                if not rclpy.ok(context=self.context):
                    break
                if self.lockstep is None:
                    target = wall_start + (msg.log_time_ns - start_ns) / 1e9 / opts.rate
                    self._sleep_until(target, bag_time_at)
                if opts.clock_on_message or (self.lockstep is not None and opts.clock_hz > 0):
                    self._publish_clock(msg.log_time_ns)
                is_trigger = self.lockstep is not None and (
                    self._triggers is None or msg.topic in self._triggers)
                ack_before = self._ack_count
                publisher = self._publishers_by_topic[msg.topic]
                publisher.publish(msg.data)
                published[msg.topic] += 1
                wall_last = time.monotonic()
                if wall_first is None:
                    wall_first = wall_last
                if self.lockstep is not None:
                    if self.lockstep.wait_for_acked:
                        publisher.wait_for_all_acked(Duration(seconds=self.lockstep.timeout_s))
                    if is_trigger and not self._wait_lockstep(msg, ack_before):
                        timeouts += 1
            else:
                loops_done += 1
                continue
            break
        deadline = Duration(seconds=opts.ack_timeout_s)
        for publisher in self._publishers_by_topic.values():
            if publisher.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
                publisher.wait_for_all_acked(deadline)
        return PlayResult(published=published,
                          wall_time_s=0.0 if wall_first is None else wall_last - wall_first,
                          loops=loops_done, lockstep_timeouts=timeouts,
                          unmatched_topics=unmatched)

    def destroy_node(self) -> None:
        """Destroy the node and its executor."""
        self._play_executor.remove_node(self)
        super().destroy_node()
        self._play_executor.shutdown()


def build_arg_parser() -> argparse.ArgumentParser:
    """Return the player's command-line parser.

    :return: the parser.
    """
    parser = argparse.ArgumentParser(prog='replay', description='Replay a bag.')
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('-r', '--rate', type=float, default=1.0, help='playback speed factor')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='only these topics')
    parser.add_argument('--start', '--start-offset', dest='start', type=float, default=0.0,
                        metavar='S', help='start S seconds into the bag')
    parser.add_argument('--playback-duration', type=float, default=None, metavar='S',
                        help='play only S seconds of the bag from the start point')
    parser.add_argument('-l', '--loop', action='store_true', help='play until interrupted')
    parser.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0,
                        metavar='HZ', help='publish /clock from bag time (default 40 Hz)')
    parser.add_argument('--clock-topics-all', action='store_true',
                        help='also publish /clock before every message')
    parser.add_argument('--remap', nargs='+', default=[], metavar='FROM=TO',
                        help="publish bag topic FROM on TO (not FROM:=TO: rcl takes a bare "
                        "'a:=b' argument as a remap rule of its own)")
    parser.add_argument('--no-wait', action='store_true',
                        help='do not wait for subscribers before the first message')
    parser.add_argument('--wait-topics', nargs='+', default=None, metavar='TOPIC',
                        help='topics whose subscribers to wait for (default: all played)')
    parser.add_argument('--wait-timeout', type=float, default=10.0, metavar='S',
                        help='give up waiting for subscribers after S seconds')
    parser.add_argument('--match-delay', type=float, default=0.5, metavar='S',
                        help='after subscribers matched, wait S seconds before playing')
    parser.add_argument('--publisher-depth', type=int, default=None,
                        help='keep_last depth of the publishers (default 10, as rosbag2)')
    parser.add_argument('--lockstep-ack', default=None, metavar='TOPIC',
                        help='lockstep: wait for an answer on TOPIC after each trigger')
    parser.add_argument('--lockstep-ack-type', default=None, metavar='TYPE',
                        help='type of the ack topic (if not in the bag)')
    parser.add_argument('--lockstep-trigger', nargs='+', default=None, metavar='TOPIC',
                        help='topics that trigger a wait (default: all)')
    parser.add_argument('--lockstep-match', choices=('stamp', 'any'), default='stamp',
                        help='answer must carry the trigger header stamp, or be any message')
    parser.add_argument('--lockstep-timeout', type=float, default=5.0, metavar='S',
                        help='per-trigger timeout')
    parser.add_argument('--lockstep-continue', action='store_true',
                        help='on a lockstep timeout, warn and go on (default: stop, exit 3)')
    return parser


def _parse_remap(items: Sequence[str]) -> dict[str, str]:
    out = {}
    for item in items:
        src, sep, dst = item.replace(':=', '=', 1).partition('=')
        if not sep or not src or not dst:
            raise ValueError(f'--remap expects FROM=TO, got {item!r}')
        out[src] = dst
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Play a bag from the command line.

    :param argv: arguments (default sys.argv; ROS arguments allowed).
    :return: exit code (0 ok, 2 bad arguments, 3 lockstep timeout).
    """
    args_in = list(sys.argv if argv is None else ['replay', *argv])
    use_fourwia_profiles()
    rclpy.init(args=args_in)
    args = build_arg_parser().parse_args(remove_ros_args(args_in)[1:])
    player = None
    code = 0
    try:
        options = PlayOptions(
            rate=args.rate, topics=args.topics, start_offset_s=args.start,
            duration_s=args.playback_duration,
            loops=0 if args.loop else 1, clock_hz=args.clock,
            clock_on_message=args.clock_topics_all, remap=_parse_remap(args.remap),
            wait_for_subscribers=not args.no_wait, wait_topics=args.wait_topics,
            wait_timeout_s=args.wait_timeout, match_delay_s=args.match_delay,
            publisher_depth=args.publisher_depth)
        lockstep = None
        if args.lockstep_ack is not None:
            lockstep = Lockstep(trigger_topics=args.lockstep_trigger,
                                ack_topic=args.lockstep_ack, ack_type=args.lockstep_ack_type,
                                match=args.lockstep_match, timeout_s=args.lockstep_timeout,
                                on_timeout='continue' if args.lockstep_continue else 'raise')
        player = Player(args.bag, options, lockstep)
        result = player.play()
        player.get_logger().info(
            f'published {result.message_count} messages in {result.wall_time_s:.3f} s '
            f'({result.loops} loop(s)): {result.published}')
    except (ValueError, FileNotFoundError) as err:
        print(f'error: {err}', file=sys.stderr)
        code = 2
    except LockstepTimeoutError as err:
        print(f'error: {err}', file=sys.stderr)
        code = 3
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if player is not None:
            player.destroy_node()
        rclpy.try_shutdown()
    return code


replay_main = main

if __name__ == '__main__':
    sys.exit(main())
