"""Processes for the graph tests (run as scripts): publisher, subscriber, lockstep echo node.

    graph_helpers.py pub N RATE_HZ [config] [gate]   publish N JointState on /wheel_speeds after
                                              matching (and /config, latched, if 'config')
    graph_helpers.py sub N             count /wheel_speeds, /vehicle_state and /clock; print JSON
    graph_helpers.py echo              answer each /sample JointState on /answer, same stamp,
                                       until stdin closes
"""

import json
import random
import sys
import threading
import time

from nav_msgs.msg import Odometry
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def publish(node: Node, n: int, rate_hz: float, wait_config: bool, gate: bool = False) -> None:
    """Publish the latched config, wait for matches, then n wheel-speed samples; with gate,
    after 'matched' wait for a line on stdin first (the reader side's readiness)."""
    config = node.create_publisher(String, '/config', LATCHED)
    config.publish(String(data='mu=0.8'))
    pub = node.create_publisher(JointState, '/wheel_speeds', 10)
    deadline = time.monotonic() + 20.0
    while ((pub.get_subscription_count() < 1
            or (wait_config and config.get_subscription_count() < 1))
           and time.monotonic() < deadline):
        rclpy.spin_once(node, timeout_sec=0.02)
    print('matched', flush=True)
    if gate:
        sys.stdin.readline()
    msg = JointState()
    msg.name = ['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr']
    t_next = time.monotonic()
    for i in range(n):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod((i + 1) * 5_000_000, 10**9)
        msg.velocity = [float(i)] * 4
        pub.publish(msg)
        if i == 0:
            print('publishing', flush=True)
        t_next += 1.0 / rate_hz
        time.sleep(max(0.0, t_next - time.monotonic()))
    acked = pub.wait_for_all_acked(Duration(seconds=5.0))
    print(json.dumps({'published': n, 'acked': bool(acked)}), flush=True)


def subscribe(node: Node, n: int) -> None:
    """Count until n wheel-speed samples came (or 30 s), then print what came, as JSON."""
    got = {'/wheel_speeds': [], '/vehicle_state': [], '/clock': []}
    arrival = []

    def on_js(m: JointState) -> None:
        got['/wheel_speeds'].append(m.velocity[0])
        arrival.append(time.monotonic())

    node.create_subscription(JointState, '/wheel_speeds', on_js, RELIABLE)
    node.create_subscription(
        Odometry, '/vehicle_state',
        lambda m: got['/vehicle_state'].append(m.pose.pose.position.x), RELIABLE)
    node.create_subscription(
        Clock, '/clock',
        lambda m: got['/clock'].append(m.clock.sec * 10**9 + m.clock.nanosec),
        QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))  # as rclpy's TimeSource
    print('ready', flush=True)
    deadline = time.monotonic() + 30.0
    while len(got['/wheel_speeds']) < n and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    span = arrival[-1] - arrival[0] if arrival else 0.0
    print(json.dumps({'got': got, 'span_s': span}), flush=True)


def echo(node: Node) -> None:
    """Answer each /sample on /answer with its stamp after a random delay; count what came."""
    pub = node.create_publisher(JointState, '/answer', RELIABLE)
    seen = []

    def on_sample(m: JointState) -> None:
        time.sleep(random.uniform(0.0, 0.01))  # a slow, uneven node
        seen.append(m.velocity[0])
        out = JointState(header=m.header, velocity=list(m.velocity))
        pub.publish(out)

    node.create_subscription(JointState, '/sample', on_sample, RELIABLE)
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    print('ready', flush=True)
    deadline = time.monotonic() + 60.0
    while not stop.is_set() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({'seen': seen}), flush=True)


def main() -> int:
    """Run the helper named by argv[1]."""
    rclpy.init()
    node = Node('graph_helper_' + sys.argv[1])
    try:
        if sys.argv[1] == 'pub':
            publish(node, int(sys.argv[2]), float(sys.argv[3]), 'config' in sys.argv[4:],
                    'gate' in sys.argv[4:])
        elif sys.argv[1] == 'sub':
            subscribe(node, int(sys.argv[2]))
        else:
            echo(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
