"""Bring the fourwia graph up as processes, run a scenario to its end, stop, and score it.

``scripts/bringup.py`` is the command; this module is its body, also used by the tests.

1. Start ``plant_node``, ``diagnosis_node`` and ``controller_node`` (and optionally the recorder)
   as separate processes through their installed executables, in one ``ROS_DOMAIN_ID``.
2. Wait until every publisher/subscriber pair of the graph has matched (and fail with the list
   of what is missing); then start the plant (``~/start``).
3. Spin a monitor node that collects the evaluation truth, diagnosis, commands and controller
   status, show progress, and fail loudly if a node process dies.
4. When the plant latches ``plant/done``, stop every process with SIGINT, check exit codes, read
   the per-topic publish counts the nodes print at exit, and score the run with the same
   function as ``scripts/simulate.py``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import tempfile
import time
from typing import Any, Sequence

from fourwia_bringup.graph import GraphError, ProcessGraph, pick_domain_id, ros_args
from fourwia_bringup.ready import spin_once, wait_for_endpoints, wait_for_matched
from fourwia_ros.base_node import COUNTS_MARKER

# topic -> (publishers, subscribers) of the three nodes; the monitor (and recorder) add one
# subscriber to the topics they listen to.
GRAPH_ENDPOINTS = {
    '/wheel_states': (1, 2), '/odom': (1, 2), '/imu': (1, 2), '/driver/reference': (1, 1),
    '/wheel_torque_cmd': (1, 2), '/fault_diagnosis': (1, 1),
}
MONITORED = ('/truth/plant', '/fault_diagnosis', '/wheel_torque_cmd', '/controller/status',
             '/plant/done', '/driver/reference')


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog='bringup.py', description='Run a fourwia scenario through the node graph (three '
        'processes over DDS) and score it like scripts/simulate.py.')
    ap.add_argument('--scenario', default='j-turn', help='scenario name (default j-turn)')
    ap.add_argument('--mu', type=float, default=None, help='true friction override')
    ap.add_argument('--fault', action='append', default=None, metavar='WHEEL:FACTOR@SECONDS',
                    help="replaces the scenario's faults (repeatable); 'none' = fault-free")
    ap.add_argument('--controller', default='ftc', choices=('ftc', 'no-reconfig', 'open-loop'))
    ap.add_argument('--driver-lag', type=float, default=None, metavar='SECONDS',
                    help='driver corrective steering (eq. 47) with this lag; default: none')
    ap.add_argument('--duration', type=float, default=None, metavar='SECONDS')
    ap.add_argument('--summary', default=None, metavar='FILE.json')
    ap.add_argument('--plot', default=None, metavar='DIR')
    ap.add_argument('--clock', default='lockstep', choices=('lockstep', 'realtime'))
    ap.add_argument('--rate', type=float, default=200.0, metavar='HZ',
                    help='sensor and control rate (default 200)')
    ap.add_argument('--domain-id', type=int, default=None, metavar='N',
                    help='ROS_DOMAIN_ID (default: one picked for this run)')
    ap.add_argument('--record', default=None, metavar='DIR',
                    help='record every topic to a rosbag2-layout MCAP bag: DIR is the bag '
                    'directory to create (as ros2 bag record -o); it must not exist')
    ap.add_argument('--log-dir', default=None, metavar='DIR',
                    help='where node logs go (default: a temporary folder, kept on failure)')
    ap.add_argument('--timeout', type=float, default=None, metavar='SECONDS',
                    help='wall-time limit of the run (default: 30 s + 20 x duration)')
    ap.add_argument('--seed', type=int, default=0, help='sensor-noise seed')
    ap.add_argument('--quiet', action='store_true', help='no progress lines')
    return ap


def validate(opts: argparse.Namespace) -> None:
    """Check option values the parser cannot; raise ValueError with a one-line reason."""
    from fourwia_plant.motors import parse_faults
    from fourwia_plant.scenarios import load_scenario

    load_scenario(opts.scenario)
    if opts.fault:
        parse_faults([f for f in opts.fault])
    if opts.mu is not None and not (0.05 <= opts.mu <= 1.5):
        raise ValueError(f'--mu {opts.mu} outside [0.05, 1.5]')
    if opts.driver_lag is not None and not (0.0 <= opts.driver_lag <= 30.0):
        raise ValueError(f'--driver-lag {opts.driver_lag} outside [0, 30] s')
    if opts.duration is not None and not (0.0 < opts.duration <= 3600.0):
        raise ValueError(f'--duration {opts.duration} outside (0, 3600] s')
    if not 10.0 <= opts.rate <= 2000.0:
        raise ValueError(f'--rate {opts.rate} outside [10, 2000] Hz')
    if abs(1e3 / opts.rate - round(1e3 / opts.rate)) > 1e-9:
        raise ValueError(f'--rate {opts.rate}: the period must be a whole number of ms')
    if opts.domain_id is not None and not 0 <= opts.domain_id <= 232:
        raise ValueError(f'--domain-id {opts.domain_id} outside [0, 232]')
    if opts.record is not None and Path(opts.record).exists():
        raise ValueError(f'--record {opts.record}: exists (the bag directory is created by the '
                         'recorder; bags are never overwritten)')


def node_commands(opts: argparse.Namespace, scenario: Any) -> list[tuple[str, str, str, list]]:
    """(name, package, executable, args) of each node for these options."""
    lockstep = opts.clock == 'lockstep'
    faults = 'scenario' if not opts.fault else ','.join(opts.fault)
    plant = {'scenario': opts.scenario, 'clock_mode': opts.clock, 'rate_hz': opts.rate,
             'faults': faults, 'autostart': False, 'seed': opts.seed}
    if opts.mu is not None:
        plant['mu'] = opts.mu
    if opts.driver_lag is not None:
        plant['driver_lag_s'] = opts.driver_lag
    if opts.duration is not None:
        plant['duration_s'] = opts.duration
    diag = {'rate_hz': opts.rate, 'use_sim_time': lockstep}
    ctrl = {'rate_hz': opts.rate, 'use_sim_time': lockstep, 'mode': opts.controller}
    if scenario.k0_override is not None:
        diag['k0'] = ctrl['k0'] = float(scenario.k0_override)
    if scenario.known_mu:
        diag['friction.known_mu'] = True
        diag['friction.mu_known'] = float(opts.mu if opts.mu is not None else scenario.mu)
    if scenario.constant_torque_nm is not None:
        ctrl['constant_torque_nm'] = float(scenario.constant_torque_nm)
    return [('plant_node', 'fourwia_plant', 'plant_node', ros_args(params=plant)),
            ('diagnosis_node', 'fourwia_diagnosis', 'diagnosis_node', ros_args(params=diag)),
            ('controller_node', 'fourwia_ftc', 'controller_node', ros_args(params=ctrl))]


class Monitor:
    """Collects what scoring needs, keyed by header stamp (rows in sim-time order)."""

    def __init__(self, node: Any) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool

        from fourwia_msgs.msg import ControllerStatus, DriverReference, FaultDiagnosis, PlantTruth
        from fourwia_ros.base_node import DIAGNOSIS_QOS, LATCHED_QOS, RECORD_QOS

        self.node = node
        self.truth: dict[int, Any] = {}
        self.diag: dict[int, Any] = {}
        self.cmd: dict[int, Any] = {}
        self.status: dict[int, Any] = {}
        self.ref: dict[int, Any] = {}
        self.done = False
        self.received: dict[str, int] = {}
        self.last_sim_time = 0.0
        self.subscriptions: dict[str, Any] = {}
        stamp = self._stamp

        def keep(store: dict, topic: str):
            def cb(msg):
                store[stamp(msg)] = msg
                self.received[topic] = self.received.get(topic, 0) + 1
            return cb

        def on_truth(msg):
            self.truth[stamp(msg)] = msg
            self.last_sim_time = msg.sim_time
            self.received['/truth/plant'] = self.received.get('/truth/plant', 0) + 1

        self.subscriptions['/truth/plant'] = node.create_subscription(
            PlantTruth, '/truth/plant', on_truth, RECORD_QOS)
        dq = type(DIAGNOSIS_QOS)(history=DIAGNOSIS_QOS.history, depth=1000,
                                 reliability=DIAGNOSIS_QOS.reliability,
                                 durability=DIAGNOSIS_QOS.durability)
        self.subscriptions['/fault_diagnosis'] = node.create_subscription(
            FaultDiagnosis, '/fault_diagnosis', keep(self.diag, '/fault_diagnosis'), dq)
        self.subscriptions['/wheel_torque_cmd'] = node.create_subscription(
            JointState, '/wheel_torque_cmd', keep(self.cmd, '/wheel_torque_cmd'), RECORD_QOS)
        self.subscriptions['/controller/status'] = node.create_subscription(
            ControllerStatus, '/controller/status', keep(self.status, '/controller/status'),
            RECORD_QOS)
        self.subscriptions['/driver/reference'] = node.create_subscription(
            DriverReference, '/driver/reference', keep(self.ref, '/driver/reference'),
            RECORD_QOS)

        def on_done(msg):
            self.done = self.done or bool(msg.data)
        node.create_subscription(Bool, '/plant/done', on_done, LATCHED_QOS)

    @staticmethod
    def _stamp(msg: Any) -> int:
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    def log(self) -> dict[str, Any]:
        """Arrays in the layout of fourwia_eval.closed_loop's log (rows: truth samples)."""
        from fourwia_bringup.runlog import build_log

        return build_log(self.truth, self.diag, self.cmd, self.status, self.ref)


def read_counts(graph: ProcessGraph) -> dict[str, int]:
    """Per-topic publish counts summed over the nodes' exit reports."""
    counts: dict[str, int] = {}
    for proc in graph.processes.values():
        for line in proc.stdout_text().splitlines():
            if line.startswith(COUNTS_MARKER):
                data = json.loads(line[len(COUNTS_MARKER):])
                data.pop('node', None)
                for topic, n in data.items():
                    counts[topic] = counts.get(topic, 0) + int(n)
    return dict(sorted(counts.items()))


# Node-published topics the readiness wait does not list for the monitor, with their
# (publishers, subscribers) before the recorder; used when recording.
def recorded_extra_endpoints(opts: argparse.Namespace,
                             expected: dict[str, tuple[int, int]]) -> dict[str, tuple[int, int]]:
    """Endpoints to wait for so that the recorder has subscribed every node-published topic."""
    lockstep = opts.clock == 'lockstep'
    extra = {'/controller/status': (1, 1), '/plant/done': (1, 1), '/diagnostics': (3, 0),
             '/clock': (1, 2 if lockstep else 0)}   # diagnosis and controller use sim time
    return {t: v for t, v in extra.items() if t not in expected}


def start_recorder(graph: ProcessGraph, node: Any, opts: argparse.Namespace) -> None:
    """Start the recorder before the nodes and wait until it listens.

    It records every topic (subscribing each once a publisher appears, with a QoS adapted to
    the offers, deep reliable queues). The nodes publish /diagnostics on a wall timer from their
    start, before the run, transient local (depth 10): the recorder, subscribing transient local
    to match, also gets the reports sent before discovery matched it. The run's options go into
    the bag's custom_data (fourwia_bringup.runlog.RUN_INFO_KEY) for report and re-diagnosis.
    """
    from fourwia_bringup.runlog import RUN_INFO_KEY, run_info_from_opts

    info = json.dumps(run_info_from_opts(opts), sort_keys=True)
    graph.start_node('recorder', 'fourwia_bringup', 'recorder',
                     ['--all', '--output', str(opts.record),
                      '--custom-data', f'{RUN_INFO_KEY}={info}'])


def stop_graph(graph: ProcessGraph, last: Sequence[str] = ('recorder',),
               timeout_s: float = 10.0) -> dict[str, int]:
    """Stop the nodes (SIGINT together), then the processes in ``last`` (the recorder).

    The recorder stops after every node has exited, so it has all they published; it then
    drains its queues and closes the bag. Return name -> exit code of every process.
    """
    import signal
    import subprocess

    first = [n for n, p in graph.processes.items() if n not in last and p.returncode is None]
    for name in first:
        graph.signal(name, signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    for name in first:
        try:
            graph.processes[name].popen.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for name in first:
        if graph.processes[name].returncode is None:
            graph.stop_one(name, timeout_s=1.0)   # escalates to SIGTERM/SIGKILL
    for name in last:
        if name in graph.processes:
            graph.stop_one(name, timeout_s=30.0)
    return graph.stop()


def recorder_counts(graph: ProcessGraph) -> dict[str, int]:
    """Per-topic counts the recorder printed at exit (its last JSON line); {} if none."""
    proc = graph.processes.get('recorder')
    if proc is None:
        return {}
    for line in reversed(proc.stdout_text().splitlines()):
        if line.startswith('{'):
            return dict(sorted(json.loads(line).get('counts', {}).items()))
    return {}


def run(opts: argparse.Namespace, progress: Any = None,
        log_out: dict | None = None) -> dict[str, Any]:
    """Run the graph for these options; return the summary dict (see module doc).

    :param log_out: if given, filled with the run's log (closed_loop column names, one row per
        sensor stamp), for tests and tools that compare trajectories

    :raises GraphError: a node died, the graph never matched, or the run timed out.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    from fourwia_plant.scenarios import load_scenario

    scenario = load_scenario(opts.scenario)
    duration = opts.duration if opts.duration is not None else scenario.duration_s
    timeout = opts.timeout if opts.timeout is not None else 30.0 + 20.0 * duration
    domain = opts.domain_id if opts.domain_id is not None else pick_domain_id()
    log_dir = Path(opts.log_dir) if opts.log_dir else Path(tempfile.mkdtemp(prefix='fourwia-'))
    say = progress or (lambda text: None)

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node('bringup_monitor', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    graph = ProcessGraph(log_dir, domain_id=domain)
    t_start = time.monotonic()
    ok = False
    try:
        monitor = Monitor(node)
        if opts.record:
            start_recorder(graph, node, opts)
        for name, pkg, exe, args in node_commands(opts, scenario):
            graph.start_node(name, pkg, exe, args)
        expected = dict(GRAPH_ENDPOINTS)
        for topic in ('/truth/plant', '/wheel_torque_cmd', '/fault_diagnosis',
                      '/driver/reference'):
            pubs, subs = expected.get(topic, (1, 0))
            expected[topic] = (pubs, subs + 1)     # the monitor
        if opts.record:
            expected.update(recorded_extra_endpoints(opts, expected))
            expected = {t: (p, s + 1) for t, (p, s) in expected.items()}
        say(f'graph: domain {domain}, logs in {log_dir}; waiting for endpoints to match')
        wait_for_endpoints(node, expected, timeout_s=60.0, check=graph.check_alive)
        wait_for_matched(node, monitor.subscriptions, timeout_s=30.0, check=graph.check_alive)
        t_ready = time.monotonic() - t_start
        client = node.create_client(Trigger, '/plant_node/start')
        if not client.wait_for_service(timeout_sec=30.0):
            raise GraphError('plant_node/start service not available after 30 s')
        # A service reply can be lost right after discovery (seen once): the plant has started
        # when its first truth sample arrives, answered or not; unanswered, ask again (the plant
        # says 'already started' when the first request did reach it).
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + 30.0
        retry_at = time.monotonic() + 5.0
        while not future.done() and not monitor.truth:
            spin_once(node, 0.05)
            graph.check_alive()
            now = time.monotonic()
            if now > deadline:
                raise GraphError('plant_node did not answer ~/start within 30 s')
            if now > retry_at:
                say('no answer to ~/start after 5 s: asking again')
                future = client.call_async(Trigger.Request())
                retry_at = now + 5.0
        if future.done() and not future.result().success and \
                future.result().message != 'already started':
            raise GraphError(f'plant_node refused to start: {future.result().message}')
        say(f'graph ready in {t_ready:.1f} s; running {scenario.name} for {duration:g} s '
            f'({opts.clock}, {opts.rate:g} Hz, {opts.controller})')
        t_run0 = time.monotonic()
        next_report = t_run0 + 2.0
        while not monitor.done:
            spin_once(node, 0.02)
            graph.check_alive()
            now = time.monotonic()
            if now - t_start > timeout:
                raise GraphError(f'run timed out after {timeout:.0f} s at sim time '
                                 f'{monitor.last_sim_time:.2f} s of {duration:g} s')
            if now >= next_report:
                next_report = now + 2.0
                sim = monitor.last_sim_time
                say(f'  t = {sim:6.2f} / {duration:g} s  ({sim / max(now - t_run0, 1e-9):.2f}x '
                    'real time)')
        wall_run = time.monotonic() - t_run0
        # Let the last messages in flight arrive: until every stream the monitor scores has as
        # many stamps as the truth, or nothing arrived for 1 s (at most 15 s).
        settle_end = time.monotonic() + 15.0
        quiet_since, last_total = time.monotonic(), -1
        stamps_expected = int(round(duration * opts.rate)) + 1
        while time.monotonic() < settle_end:
            spin_once(node, 0.02)
            want = len(monitor.truth)
            if want >= stamps_expected and all(
                    len(store) >= want for store in (monitor.diag, monitor.cmd,
                                                     monitor.status, monitor.ref)):
                break
            total = sum(monitor.received.values())
            if total != last_total:
                quiet_since, last_total = time.monotonic(), total
            elif time.monotonic() - quiet_since > 1.0:
                break
        codes = stop_graph(graph)
        bad = {n: c for n, c in codes.items() if c != 0}
        if bad:
            raise GraphError('node exited non-zero at shutdown: ' + ', '.join(
                f'{n}={c}: {graph.processes[n].tail(5)}' for n, c in bad.items()))
        tracebacks = graph.tracebacks()
        if tracebacks:
            raise GraphError(f'traceback on stderr of {", ".join(tracebacks)}')
        run_log = monitor.log()
        if log_out is not None:
            log_out.update(run_log)
        summary = score(run_log, opts, scenario, duration, wall_run)
        summary['messages'] = read_counts(graph)
        summary['graph'] = {'domain_id': domain, 'clock': opts.clock, 'rate_hz': opts.rate,
                            'ready_s': t_ready, 'wall_time_s': wall_run,
                            'received_by_monitor': dict(sorted(monitor.received.items())),
                            'log_dir': str(log_dir)}
        if opts.record:
            summary['graph']['bag'] = str(opts.record)
            recorded = recorder_counts(graph)
            summary['graph']['recorded'] = recorded
            lost = {t: (n, recorded.get(t, 0)) for t, n in summary['messages'].items()
                    if recorded.get(t, 0) != n}
            if lost:
                say(f'recorded counts differ from published (published, recorded): {lost}')
        ok = True
        if opts.plot:
            plot_run(run_log, summary, opts.plot)
        return summary
    finally:
        stop_graph(graph)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        if not ok:
            say(f'node logs kept in {log_dir}')


def score(log: dict[str, Any], opts: argparse.Namespace, scenario: Any, duration: float,
          wall_s: float) -> dict[str, Any]:
    """Summary of a graph run with the keys and definitions of scripts/simulate.py."""
    from fourwia_eval.closed_loop import summarize

    return summarize(log, scenario, controller=opts.controller,
                     faults=opts.fault, mu=opts.mu, driver_lag_s=opts.driver_lag,
                     duration_s=duration, wall_s=wall_s, rng_seed=opts.seed,
                     control_dt=1.0 / opts.rate)


def plot_run(log: dict[str, Any], summary: dict[str, Any], out_dir: str) -> None:
    from fourwia_eval.plots import plot_log

    plot_log(log, summary, out_dir)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    opts = parser.parse_args(argv)
    try:
        validate(opts)
    except ValueError as err:
        print(f'bringup.py: error: {err}', file=sys.stderr)
        return 2

    def progress(text: str) -> None:
        if not opts.quiet:
            print(f'[bringup] {text}', file=sys.stderr, flush=True)

    try:
        summary = run(opts, progress)
    except (GraphError, TimeoutError) as err:
        print(f'[bringup] FAILED: {err}', file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        print('[bringup] interrupted: all nodes stopped', file=sys.stderr)
        return 130
    text = json.dumps(summary, indent=2, default=float)
    if opts.summary:
        Path(opts.summary).write_text(text + '\n')
        progress(f'summary written to {opts.summary}')
    det = summary.get('diagnosis', {}).get('detected', [])
    tr = summary.get('tracking', {})
    lat = tr.get('lateral_error_max_m', math.nan)
    progress(f'done: detected {det}, lateral error max {lat:.3f} m, '
             f'vx rms {tr.get("vx_rms_error_mps", math.nan):.3f} m/s')
    if not opts.summary:
        print(text)
    return 0
