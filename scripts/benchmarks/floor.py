"""The transport floor: three minimal rclpy nodes with the graph's message set and no algorithm.

What the realtime graph figures are set beside (part realtime runs it in the same run, with the
same executor, composed and split, measured by the same probe):

* plant side: once ``/bench/start`` (latched Bool) says so and its writers see their readers,
  and 0.5 s later (fourwia_bringup.ready.MATCH_SETTLE_S), on a wall timer at the rate,
  ``busy`` 70 us, then ``/wheel_states`` (JointState), ``/odom`` (Odometry) and ``/imu``
  (Imu) stamped with the wall clock; it takes ``/wheel_torque_cmd``; after the duration it
  latches ``/plant/done``;
* diagnosis side: once the three messages of a stamp are in, 50 us, then one
  ``/fault_diagnosis`` (FaultDiagnosis) stamped like the sample;
* controller side: once the three messages of a stamp are in, 70 us, then one
  ``/wheel_torque_cmd`` (JointState) stamped like the sample; it also takes
  ``/fault_diagnosis``.

Every subscription is raw (bytes: only the stamp is read) and every message is serialized once
at start and re-stamped in place: this is the least Python a node on this transport can do.
QoS as the graph's (fourwia_ros.qos). The nodes of one process share one executor
(``python -m benchmarks.floor DOMAIN EXECUTOR ROLES RATE DURATION SUBSCRIBERS``, ROLES e.g.
``plant,diagnosis,controller`` for the composed floor, one role per process split).
"""

from __future__ import annotations

import struct
import sys
import time
from typing import Any

BUSY_US = {'plant': 70, 'diagnosis': 50, 'controller': 70}
ROLES = tuple(BUSY_US)


def busy(us: float) -> None:
    """Spin the CPU for us microseconds (what the algorithms cost in the graph)."""
    end = time.perf_counter() + us * 1e-6
    while time.perf_counter() < end:
        pass


def _stamp(data: bytes) -> int:
    sec, nsec = struct.unpack_from('<iI', data, 4)
    return sec * 1_000_000_000 + nsec


class _Stamped:
    """A message serialized once; :meth:`at` returns its bytes with a new header stamp."""

    def __init__(self, msg: Any) -> None:
        from rclpy.serialization import serialize_message

        self.buf = bytearray(serialize_message(msg))
        if self.buf[1] != 1:
            raise RuntimeError('expected little-endian CDR')

    def at(self, t_ns: int) -> bytes:
        struct.pack_into('<iI', self.buf, 4, t_ns // 1_000_000_000, t_ns % 1_000_000_000)
        return bytes(self.buf)


def make_nodes(ctx: Any, roles: list[str], rate_hz: float, duration_s: float,
               subscribers: int, settle_s: float = 0.5) -> list[Any]:
    """The floor nodes of ``roles`` on context ctx; the plant starts ``settle_s`` after its
    writers see their readers (fourwia_bringup.ready.MATCH_SETTLE_S)."""
    from nav_msgs.msg import Odometry
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Bool

    from fourwia_msgs.msg import FaultDiagnosis
    from fourwia_ros.qos import DIAGNOSIS_QOS, LATCHED_QOS, OUTPUT_QOS, SENSOR_QOS

    wheels = JointState(name=['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr', 'front_steer'],
                        position=[0.0] * 5, velocity=[80.0] * 5, effort=[])
    cmd = JointState(name=['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr'], effort=[90.0] * 4)
    nodes = []
    sensors = (('/wheel_states', JointState), ('/odom', Odometry), ('/imu', Imu))

    def answerer(role: str, out_topic: str, out_type: Any, template: Any, qos: Any) -> Any:
        node = Node(f'floor_{role}', context=ctx)
        pub = node.create_publisher(out_type, out_topic, qos)
        msg = _Stamped(template)
        parts: dict[int, int] = {}
        cost = BUSY_US[role]

        def on_part(data: bytes) -> None:
            t = _stamp(data)
            n = parts.get(t, 0) + 1
            if n < 3:
                parts[t] = n
                return
            parts.pop(t, None)
            for old in [k for k in parts if k < t]:
                del parts[old]
            busy(cost)
            pub.publish(msg.at(t))

        for topic, mtype in sensors:
            node.create_subscription(mtype, topic, on_part, SENSOR_QOS, raw=True)
        return node

    if 'plant' in roles:
        node = Node('floor_plant', context=ctx)
        pubs = [(node.create_publisher(t, name, OUTPUT_QOS), _Stamped(m)) for (name, t), m in
                zip(sensors, (wheels, Odometry(), Imu()))]
        done_pub = node.create_publisher(Bool, '/plant/done', LATCHED_QOS)
        done_pub.publish(Bool(data=False))
        got = [0]
        node.create_subscription(JointState, '/wheel_torque_cmd',
                                 lambda d: got.__setitem__(0, got[0] + 1), SENSOR_QOS, raw=True)
        state = {'t0': None, 'n': 0, 'go': False}
        node.create_subscription(Bool, '/bench/start',
                                 lambda m: state.__setitem__('go', bool(m.data)), LATCHED_QOS)
        steps = int(round(duration_s * rate_hz))
        wall = Clock(clock_type=ClockType.STEADY_TIME)

        def ready() -> bool:
            return (state['go'] and pubs[0][0].get_subscription_count() >= subscribers
                    and node.count_publishers('/wheel_torque_cmd') >= 1
                    and node.count_publishers('/fault_diagnosis') >= 1)

        def tick() -> None:
            if state['t0'] is None:
                if not ready():
                    return
                state['t0'] = time.monotonic()
            if time.monotonic() - state['t0'] < settle_s:
                return          # both halves of every match (fourwia_bringup.ready)
            if state['n'] >= steps:
                if state['n'] == steps:
                    done_pub.publish(Bool(data=True))
                    state['n'] += 1
                return
            busy(BUSY_US['plant'])
            t = time.time_ns()
            for pub, msg in pubs:
                pub.publish(msg.at(t))
            state['n'] += 1

        node.create_timer(1.0 / rate_hz, tick, clock=wall)
        nodes.append(node)
    if 'diagnosis' in roles:
        nodes.append(answerer('diagnosis', '/fault_diagnosis', FaultDiagnosis,
                              FaultDiagnosis(), DIAGNOSIS_QOS))
    if 'controller' in roles:
        node = answerer('controller', '/wheel_torque_cmd', JointState, cmd, OUTPUT_QOS)
        node.create_subscription(FaultDiagnosis, '/fault_diagnosis', lambda d: None,
                                 SENSOR_QOS, raw=True)
        nodes.append(node)
    return nodes


def serve(domain_id: int, executor: str, roles: list[str], rate_hz: float, duration_s: float,
          subscribers: int) -> int:
    """A floor process: these roles' nodes on one executor until SIGINT."""
    import rclpy
    from rclpy.context import Context

    from fourwia_bringup.ready import MATCH_SETTLE_S
    from fourwia_ros.run import make_executor
    from fourwia_ros.timing import settle_gc

    from .common import spin_until_sigint

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)

    nodes = make_nodes(ctx, roles, rate_hz, duration_s, subscribers, MATCH_SETTLE_S)
    ex = make_executor(executor, ctx)
    for n in nodes:
        ex.add_node(n)
    settle_gc()
    try:
        spin_until_sigint(ctx, ex)
    finally:
        ex.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return 0


if __name__ == '__main__':
    a = sys.argv[1:]
    sys.exit(serve(int(a[0]), a[1], a[2].split(','), float(a[3]), float(a[4]), int(a[5])))
