"""One run of the node graph, measured from outside: the harness of parts lockstep and realtime.

The node processes are started with scripts/bringup.py's command lines
(fourwia_bringup.options.build_parser + process_commands: executor, wire format and process
layout reach the nodes as bringup gives them), in a ROS domain of their own; or, with
``floor=True``, the transport floor of benchmarks.floor in the same layout. ``loaded=True``
adds one busy-loop process for the whole run (the "one extra busy process" of the targets).
This process runs one probe node: optionally bringup's Monitor (the subscriptions of
scripts/bringup.py, so the load is that of a bringup run, and its log gives the run's
summary) and/or raw subscriptions that record each sample's and command's header stamp with
its receive time (latency figures). CPU per process comes from /proc/<pid>/stat, resident
memory (max) from /proc/<pid>/status; each node's deadline report (fourwia_ros.timing) from
its exit output.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import shutil
import statistics
import struct
import sys
import tempfile
import time
from typing import Any

from .common import SCENARIO, cpu_s, pct, say, vmrss_kb


def default_executor() -> str:
    """The executor the nodes spin on when bringup is not told otherwise."""
    from fourwia_bringup.options import build_parser

    return build_parser().parse_args([]).executor


def _stamp_ns_from_cdr(data: bytes) -> int:
    # CDR: 4-byte encapsulation header, then std_msgs/Header.stamp (int32 sec, uint32 nanosec)
    little = data[1] == 1
    sec, nsec = struct.unpack('<iI' if little else '>iI', data[4:12])
    return sec * 1_000_000_000 + nsec


class Probe:
    """This process's ROS node: raw sample / command stamps with receive times, plant/done.

    :param listen: record (stamp, receive ns) of /wheel_states and /wheel_torque_cmd
    :param executor: 'events' (least load of the measuring process on the machine) or
        'single' (as scripts/bringup.py's monitor spins)
    """

    def __init__(self, domain_id: int, listen: bool, executor: str = 'events') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool

        from fourwia_ros.qos import LATCHED_QOS
        from fourwia_ros.run import make_executor

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node('bench_probe', context=self.ctx)
        self.executor = make_executor(executor, self.ctx)
        self.executor.add_node(self.node)
        self.samples: list[tuple[int, int]] = []
        self.commands: list[tuple[int, int]] = []
        self.done = False
        # deep: the probe must not lose a stamp when it falls behind for a moment
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.subscriptions: dict[str, Any] = {}
        if listen:
            now, stamp = time.time_ns, _stamp_ns_from_cdr
            samples, commands = self.samples, self.commands
            self.subscriptions['/wheel_states'] = self.node.create_subscription(
                JointState, '/wheel_states', lambda d: samples.append((stamp(d), now())), qos,
                raw=True)
            self.subscriptions['/wheel_torque_cmd'] = self.node.create_subscription(
                JointState, '/wheel_torque_cmd', lambda d: commands.append((stamp(d), now())),
                qos, raw=True)
        self._start_pub = self.node.create_publisher(Bool, '/bench/start', LATCHED_QOS)

        def on_done(msg):
            self.done = self.done or bool(msg.data)
        self.node.create_subscription(Bool, '/plant/done', on_done, LATCHED_QOS)

    def start_floor(self) -> None:
        """Let the floor's plant start (benchmarks.floor)."""
        from std_msgs.msg import Bool

        self._start_pub.publish(Bool(data=True))

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


BUSY_LOOP = ('import signal, sys\n'
             'signal.signal(signal.SIGINT, lambda *a: sys.exit(0))\n'
             'while True:\n    pass\n')
"""The extra busy process of the loaded runs: one core's worth of pure-Python spinning."""


def floor_commands(executor: str, process: str, rate_hz: int, duration_s: float,
                   domain: int, subscribers: int) -> list[tuple[str, list[str]]]:
    """(name, command) of the floor's processes: one with the three roles (composed), or one
    per role (split)."""
    import sys

    from .floor import ROLES

    groups = [','.join(ROLES)] if process == 'composed' else list(ROLES)
    return [(f'floor_{g.replace(",", "_")}',
             [sys.executable, '-m', 'benchmarks.floor', str(domain), executor, g, str(rate_hz),
              f'{duration_s:g}', str(subscribers)]) for g in groups]


def timing_reports(graph: Any) -> dict[str, dict[str, Any]]:
    """node -> the deadline figures it printed at exit (fourwia_ros.timing.TIMING_MARKER)."""
    import json

    from fourwia_ros.timing import TIMING_MARKER

    out: dict[str, dict[str, Any]] = {}
    for proc in graph.processes.values():
        for line in proc.stdout_text().splitlines():
            if line.startswith(TIMING_MARKER):
                data = json.loads(line[len(TIMING_MARKER):])
                out[data.pop('node', proc.name)] = data
    return out


def run_graph(rate_hz: int, clock: str, duration_s: float, listen: bool, monitor: bool = False,
              executor: str | None = None, wire: str | None = None,
              process: str | None = None, loaded: bool = False, floor: bool = False,
              scenario: str = SCENARIO,
              node_extra: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Start the three nodes, run the scenario to plant/done, stop; measure.

    :param listen: record raw stamps of /wheel_states and /wheel_torque_cmd (latency figures)
    :param monitor: also run bringup's Monitor in this process (the load of scripts/bringup.py);
        its log gives the run's summary (``summary``)
    :param executor: the nodes' executor ('single' / 'events'; None: bringup's default)
    :param wire: the nodes' wire format ('cdr' / 'rclpy'; None: bringup's default)
    :param process: 'split' / 'composed' (None: bringup's default)
    :param loaded: one extra busy-loop process for the whole run
    :param floor: the transport floor (benchmarks.floor) instead of the nodes (realtime only)
    :param node_extra: node name -> extra parameters (A/B runs)
    """
    from fourwia_bringup.bringup import GRAPH_ENDPOINTS, Monitor, read_counts
    from fourwia_bringup.graph import ProcessGraph
    from fourwia_bringup.options import build_parser, process_commands
    from fourwia_bringup.ready import (
        bring_up,
        let_matches_settle,
        wait_for_endpoints,
        wait_for_matched,
    )
    from fourwia_bringup.runlog import score
    from fourwia_plant.scenarios import load_scenario

    from .common import bench_domain_id

    argv = ['--scenario', scenario, '--duration', f'{duration_s:g}', '--rate', str(rate_hz),
            '--clock', clock, '--quiet']
    argv += ['--executor', executor] if executor else []
    argv += ['--wire', wire] if wire else []
    argv += ['--process', process] if process else []
    opts = build_parser().parse_args(argv)
    opts.node_extra = node_extra
    scenario = load_scenario(opts.scenario)
    domain = bench_domain_id()
    log_dir = Path(tempfile.mkdtemp(prefix='fourwia-bench-'))
    here = str(Path(__file__).resolve().parent.parent)
    graph = ProcessGraph(log_dir, domain_id=domain, env={'PYTHONPATH': os.pathsep.join(
        [here] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p])})
    # the probe (and monitor) spin on the nodes' executor, as scripts/bringup.py's monitor does
    probe = Probe(domain, listen, executor=opts.executor)
    mon = Monitor(probe.node) if monitor else None
    res: dict[str, Any] = {'rate_hz': rate_hz, 'clock': clock, 'duration_s': duration_s,
                           'node_extra': node_extra or {},
                           'executor': opts.executor, 'wire': opts.wire, 'monitor': monitor,
                           'process': opts.process, 'loaded': loaded, 'floor': floor,
                           'load_avg_start': list(os.getloadavg())}
    rss: dict[str, int] = {}
    ok = False
    try:
        t0 = time.monotonic()
        if loaded:
            graph.start('busy_loop', [sys.executable, '-c', BUSY_LOOP])
        if floor:
            subs = 2 + (1 if listen else 0)
            for name, cmd in floor_commands(opts.executor, opts.process, rate_hz, duration_s,
                                            domain, subs):
                graph.start(name, cmd)
            expected = {'/wheel_states': (1, subs), '/wheel_torque_cmd': (1, 2 if listen else 1),
                        '/fault_diagnosis': (1, 1)}
        else:
            for name, pkg, exe, args in process_commands(opts, scenario, log_dir):
                graph.start_node(name, pkg, exe, args)
            expected = dict(GRAPH_ENDPOINTS)
        extra: dict[str, int] = {}
        if listen:
            extra.update({'/wheel_states': 1, '/wheel_torque_cmd': 1})
        if monitor:
            for topic in ('/truth/plant', '/wheel_torque_cmd', '/fault_diagnosis',
                          '/driver/reference'):
                extra[topic] = extra.get(topic, 0) + 1
        for topic, n in ({} if floor else extra).items():
            pubs, subs = expected.get(topic, (1, 0))
            expected[topic] = (pubs, subs + n)
        pids = {name: proc.popen.pid for name, proc in graph.processes.items()
                if name != 'busy_loop'}
        cpu0: dict[str, float] = {}
        cpu0_self = 0.0

        def ready() -> None:
            # every node configured: wait for the endpoints; the CPU count starts here (the
            # plant activates last: the run starts)
            nonlocal cpu0_self
            wait_for_endpoints(probe.node, expected, timeout_s=60.0, check=graph.check_alive)
            if floor or clock == 'realtime':
                wait_for_matched(probe.node, probe.subscriptions, timeout_s=30.0,
                                 check=graph.check_alive)
            if not floor and clock == 'realtime':
                let_matches_settle(probe.spin_once, graph.check_alive)
            res['ready_s'] = time.monotonic() - t0
            cpu0.update({name: cpu_s(pid) for name, pid in pids.items()})
            cpu0_self = time.process_time()

        if floor:
            ready()
            probe.start_floor()             # the floor's plant settles by itself
        else:
            bring_up(probe.node, probe.spin_once, graph.check_alive, between=ready)
        res['start_retries'] = 0
        t_run = time.monotonic()
        next_rss = t_run + 0.5
        limit = t_run + 30.0 + 20.0 * duration_s
        # realtime: a plant that cannot keep its rate would stretch the run; stop it here
        wall_cap = t_run + duration_s + 6.0 if clock == 'realtime' else math.inf
        res['stopped_at_wall_cap'] = False
        done = (lambda: mon.done) if mon is not None else (lambda: probe.done)
        while not done():
            probe.spin_once(0.05)
            now = time.monotonic()
            if now > wall_cap:
                res['stopped_at_wall_cap'] = True
                break
            if now >= next_rss:
                next_rss = now + 1.0
                graph.check_alive()
                for name, pid in pids.items():
                    rss[name] = max(rss.get(name, 0), vmrss_kb(pid))
            if now > limit:
                raise RuntimeError(f'{clock} {rate_hz} Hz run did not finish in time')
        res['wall_s'] = time.monotonic() - t_run
        cpu = {name: cpu_s(pid) - cpu0[name] for name, pid in pids.items()}
        cpu['bench_probe' + ('_and_monitor' if monitor else '')] = (time.process_time()
                                                                   - cpu0_self)
        for name, pid in pids.items():
            rss[name] = max(rss.get(name, 0), vmrss_kb(pid))
        settle = time.monotonic() + 0.3
        while time.monotonic() < settle:
            probe.spin_once(0.02)
        res['vmrss_max_kb'] = rss
        steps = max(int(round(duration_s * rate_hz)), 1)
        res['cpu_s'] = cpu
        res['cpu_us_per_step'] = {k: 1e6 * v / steps for k, v in cpu.items()}
        res['cpu_share_of_wall'] = {k: v / res['wall_s'] for k, v in cpu.items()}
        codes = graph.stop()
        res['load_avg_end'] = list(os.getloadavg())
        res['exit_codes'] = codes
        res['node_timing'] = timing_reports(graph)
        res['tracebacks'] = sorted(graph.tracebacks())
        res['warnings'] = {name: [ln for ln in p.stderr_text().splitlines()
                                  if ln.startswith(('[WARN]', '[ERROR]'))
                                  and 'FAULT on wheel' not in ln][:5]
                           for name, p in graph.processes.items()}
        if mon is not None:
            res['messages'] = read_counts(graph)
            res['summary'] = score(mon.log(), opts, scenario, duration_s, res['wall_s'])
            res['monitor_lost'] = {t: res['messages'].get(t, 0) - n
                                   for t, n in mon.received.items()
                                   if res['messages'].get(t, 0) != n}
        ok = not res['tracebacks'] and all(c == 0 for c in codes.values())
    finally:
        graph.stop()
        probe.close()
        if ok and not os.environ.get('FOURWIA_BENCH_KEEP_LOGS'):
            shutil.rmtree(log_dir, ignore_errors=True)
        else:
            say(f'node logs kept in {log_dir}')
    res['log_dir'] = str(log_dir)
    res['realtime_factor'] = duration_s / res['wall_s']
    if listen and clock == 'realtime':
        # simulated time reached = samples stepped (one per tick) x period
        res['sim_s_reached'] = len({st for st, _ in probe.samples}) / rate_hz
        res['realtime_factor'] = res['sim_s_reached'] / res['wall_s']
        res.update(latency_figures(probe.samples, probe.commands, 1.0 / rate_hz))
    elif listen:
        res['turnaround'] = turnaround_figures(probe.samples, probe.commands)
    return res


def _first(pairs: list) -> dict[int, int]:
    """stamp -> earliest receive time."""
    out: dict[int, int] = {}
    for s, r in pairs:
        if s not in out or r < out[s]:
            out[s] = r
    return out


def turnaround_figures(samples: list, commands: list) -> dict[str, Any]:
    """Lockstep step split, as this process receives the messages: sample k -> its command
    (the controller's part) and command k -> sample k+1 (the plant's part), ms."""
    first_s, first_c = _first(samples), _first(commands)
    stamps = sorted(first_s)
    ctrl = [(first_c[a] - first_s[a]) * 1e-6 for a in stamps if a in first_c]
    plant = [(first_s[b] - first_c[a]) * 1e-6 for a, b in zip(stamps, stamps[1:])
             if a in first_c]
    step = [(first_s[b] - first_s[a]) * 1e-6 for a, b in zip(stamps, stamps[1:])]
    total = sum(step)
    return {'sample_to_command_ms': {'p50': pct(ctrl, 50), 'p99': pct(ctrl, 99)},
            'command_to_next_sample_ms': {'p50': pct(plant, 50), 'p99': pct(plant, 99)},
            'step_ms': {'p10': pct(step, 10), 'p50': pct(step, 50), 'p90': pct(step, 90),
                        'p99': pct(step, 99), 'max': max(step) if step else math.nan,
                        'mean': statistics.fmean(step) if step else math.nan},
            'share_of_time_in_steps_over_5ms': (sum(x for x in step if x > 5.0) / total
                                                if total else math.nan),
            'steps': len(stamps)}


def latency_figures(samples: list, commands: list, period_s: float) -> dict[str, Any]:
    """Latency stamp -> command received, and missed deadlines (no command received before the
    next sample's stamp), from (stamp, receive) pairs."""
    from .common import stats_ms

    stamps = sorted({s for s, _ in samples})
    cmd = _first(commands)
    # stamp -> this process receiving the sample itself: one hop, plus this process's own lag
    hop = sorted((r - s) * 1e-6 for s, r in _first(samples).items())
    missed = no_cmd = 0
    for k in range(len(stamps) - 1):
        r = cmd.get(stamps[k])
        if r is None:
            no_cmd += 1
            missed += 1
        elif r > stamps[k + 1]:
            missed += 1
    gaps = [(b - a) * 1e-6 for a, b in zip(stamps, stamps[1:])]
    period = stats_ms(gaps)
    period['nominal'] = period_s * 1e3
    span_s = (stamps[-1] - stamps[0]) * 1e-9 if len(stamps) > 1 else math.nan
    return {
        'rate_fraction': (len(stamps) - 1) * period_s / span_s if span_s > 0 else math.nan,
        'samples': len(stamps), 'commands': len(cmd),
        'latency_ms': stats_ms((r - s) * 1e-6 for s, r in cmd.items()),
        'sample_to_probe_ms': {'p50': pct(hop, 50), 'p99': pct(hop, 99),
                               'max': hop[-1] if hop else math.nan},
        'missed': missed, 'missed_no_command': no_cmd,
        'missed_fraction': missed / max(len(stamps) - 1, 1),
        'sample_period_ms': period,
    }
