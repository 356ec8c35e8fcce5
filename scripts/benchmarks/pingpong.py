"""Part pingpong: bare rclpy round trip, what the realtime latencies are divided by.

/bench/ping from this process -> a child process (``python -m benchmarks.pingpong DOMAIN
EXECUTOR``) echoes it on /bench/pong; std_msgs/Float64MultiArray of 16 doubles, default QoS
(reliable, depth 10), 2,000 rounds after 50 warm-up rounds, spin_once loops on both sides,
with each executor (fourwia_ros's make_executor: 'single' / 'events'). The child's resident
memory is the bare-rclpy baseline of the memory figures.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

from .common import bench_domain_id, dig, say, spin_until_sigint, stats_ms, vmrss_kb

ROUNDS = 2000
WARMUP = 50


def _context(domain_id: int, name: str, kind: str) -> tuple:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from fourwia_ros.run import make_executor

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = Node(name, context=ctx)
    ex = make_executor(kind, ctx)
    ex.add_node(node)
    return ctx, node, ex


def _close(ctx: Any, node: Any, ex: Any) -> None:
    import rclpy

    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def serve(domain_id: int, kind: str) -> int:
    """The child: echo /bench/ping to /bench/pong until SIGINT."""
    from std_msgs.msg import Float64MultiArray

    ctx, node, ex = _context(domain_id, 'bench_pong', kind)
    pub = node.create_publisher(Float64MultiArray, '/bench/pong', 10)
    node.create_subscription(Float64MultiArray, '/bench/ping', pub.publish, 10)
    try:
        spin_until_sigint(ctx, ex)
    finally:
        _close(ctx, node, ex)
    return 0


def round_trips(rounds: int, kind: str) -> dict[str, Any]:
    """RTT of `rounds` ping-pongs with both sides on `kind` executors."""
    from std_msgs.msg import Float64MultiArray

    from fourwia_bringup.graph import ros_environment

    say(f'pingpong: {kind} executor, {rounds} rounds of Float64MultiArray (16 doubles)')
    domain = bench_domain_id()
    env = ros_environment(domain)
    here = str(Path(__file__).resolve().parent.parent)
    env['PYTHONPATH'] = os.pathsep.join([here] + [p for p in env.get('PYTHONPATH', '').split(
        os.pathsep) if p])
    child = subprocess.Popen([sys.executable, '-m', 'benchmarks.pingpong', str(domain), kind],
                             env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             start_new_session=True)
    ctx, node, ex = _context(domain, 'bench_ping', kind)
    got: list[int] = []
    pub = node.create_publisher(Float64MultiArray, '/bench/ping', 10)
    node.create_subscription(Float64MultiArray, '/bench/pong', lambda m: got.append(1), 10)
    rtt: list[float] = []
    out: dict[str, Any] = {'rounds': rounds, 'executor': kind}
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() < 1 or node.count_publishers('/bench/pong') < 1:
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline or child.poll() is not None:
                raise RuntimeError('ping-pong child did not match')
        time.sleep(0.2)
        msg = Float64MultiArray(data=[float(i) for i in range(16)])
        for k in range(rounds + WARMUP):
            got.clear()
            t0 = time.perf_counter()
            pub.publish(msg)
            lim = t0 + 1.0
            while not got:
                ex.spin_once(timeout_sec=0.1)
                if time.perf_counter() > lim:
                    pub.publish(msg)              # lost (should not happen, RELIABLE): resend
                    lim = time.perf_counter() + 1.0
            if k >= WARMUP:
                rtt.append(time.perf_counter() - t0)
        out['rss_bare_rclpy_kb'] = vmrss_kb(child.pid)
    finally:
        child.send_signal(signal.SIGINT)
        try:
            child.wait(5)
        except subprocess.TimeoutExpired:
            child.kill()
        _close(ctx, node, ex)
    out['rtt_ms'] = stats_ms(x * 1e3 for x in rtt)
    say(f'   RTT p50 {out["rtt_ms"]["p50"]:.3f} ms, p99 {out["rtt_ms"]["p99"]:.3f} ms')
    return out


def run(quick: bool, results: dict[str, Any]) -> dict[str, Any]:
    from .graph import default_executor

    kind = default_executor()
    kinds = (kind, 'events' if kind == 'single' else 'single')
    by = {k: round_trips(ROUNDS, k) for k in kinds}
    # the default executor's figures at the top (the keys earlier runs wrote), both below
    return {**by[kind], 'by_executor': by}


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    return {'pingpong_rtt_p50_ms': dig(fig, 'rtt_ms', 'p50'),
            'pingpong_rtt_p99_ms': dig(fig, 'rtt_ms', 'p99'),
            'pingpong_by_executor': fig.get('by_executor', {})}


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    out = []
    for k, r in fig.get('by_executor', {}).items():
        rtt = r['rtt_ms']
        out.append((f'bare rclpy ping-pong RTT ({k} executor) p50 / p99 / max, ms',
                    f'{rtt["p50"]:.3f} / {rtt["p99"]:.3f} / {rtt["max"]:.3f}',
                    f'{r["rounds"]} rounds', ''))
    return out


if __name__ == '__main__':
    sys.exit(serve(int(sys.argv[1]), sys.argv[2]))
