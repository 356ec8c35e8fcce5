"""Bring the fourwia graph up as processes, run a scenario to its end, stop, and score it.

``scripts/bringup.py`` is the command; this module is its body, also used by the tests.

1. Start ``plant_node``, ``diagnosis_node`` and ``controller_node`` (and optionally the recorder)
   as separate processes through their installed executables, in one ``ROS_DOMAIN_ID``, as
   managed nodes waiting for a manager (``autostart:=false``).
2. The lifecycle manager (fourwia_bringup.lifecycle_manager) configures every node in order
   (a refused parameter fails the run with the node's reason); wait until every
   publisher/subscriber pair of the graph has matched (and fail with the list of what is
   missing); then the manager activates the nodes in order, the plant last: its activation
   starts the run.
3. Spin a monitor node that collects the evaluation truth, diagnosis, commands and controller
   status, show progress, and fail loudly if a node process dies or the manager sees a node
   fail (no answer to ``get_state``, stale lifecycle status): the graph is then taken down
   (controller deactivated first).
4. When the plant latches ``plant/done``, the manager takes the graph down (controller first,
   then the others in reverse; every node shut down ends its process), any process left gets
   SIGINT; check exit codes, read the per-topic publish counts the nodes print at exit, and
   score the run with the same function as ``scripts/simulate.py``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from fourwia_bringup.graph import GraphError, ProcessGraph, pick_domain_id, ros_args
from fourwia_bringup.launchfile import qualify
from fourwia_bringup.lifecycle_manager import LifecycleError, LifecycleManager
from fourwia_bringup.options import (
    CAN_PORT_BASE,
    RUN_INFO_KEY,
    build_parser,
    process_commands,
    run_info_from_opts,
    validate,
)
from fourwia_bringup.ready import (
    MANAGED_ORDER,
    let_matches_settle,
    spin_once,
    wait_for_endpoints,
    wait_for_matched,
)
from fourwia_bringup.runlog import RunRecords, score
from fourwia_eval.plots import plot_log
from fourwia_msgs.msg import ControllerStatus, DriverReference, FaultDiagnosis, PlantTruth
from fourwia_plant.scenarios import load_scenario
from fourwia_ros import cdr
from fourwia_ros.base_node import COUNTS_MARKER
from fourwia_ros.dds import use_fourwia_profiles
from fourwia_ros.qos import DIAGNOSIS_QOS, LATCHED_QOS, RECORD_QOS
from fourwia_ros.run import make_executor
from fourwia_ros.take import subscribe_take_all

# topic -> (publishers, subscribers) of the three nodes; the monitor (and recorder) add one
# subscriber to the topics they listen to. wheel_torque_cmd: the plant (or the CAN bridge) only;
# the diagnosis takes u from the samples (wheel_states effort).
GRAPH_ENDPOINTS = {
    '/wheel_states': (1, 2), '/odom': (1, 2), '/imu': (1, 2), '/driver/reference': (1, 1),
    '/wheel_torque_cmd': (1, 1), '/fault_diagnosis': (1, 1),
}
MONITORED = ('/truth/plant', '/fault_diagnosis', '/wheel_torque_cmd', '/controller/status',
             '/plant/done', '/driver/reference')


def graph_endpoints(namespace: str | None) -> dict[str, tuple[int, int]]:
    """:data:`GRAPH_ENDPOINTS` with the topics under ``namespace`` (None: the root)."""
    return {qualify(t.lstrip('/'), namespace or '/'): v for t, v in GRAPH_ENDPOINTS.items()}


class Monitor:
    """Collects what scoring needs, keyed by header stamp (rows in sim-time order).

    The messages of :data:`fourwia_bringup.runlog.LOG_TOPICS` go into ``records`` (a
    RunRecords, as the bag report collects them); ``/plant/done`` sets ``done``. It subscribes
    the relative names, so a monitor node in a namespace watches the graph of that namespace;
    ``received`` and ``subscriptions`` are keyed by the fully qualified topic names.

    Subscriptions are raw, each message decoded once by fourwia_ros.cdr into a view with the
    message's field names (what the nodes do: a fraction of rclpy's conversion cost), with
    RECORD_QOS's deep reliable queues: the monitor keeps up with the graph on either executor
    (the graph tests run it on the nodes' executor). ``lost`` counts the messages whose bytes
    did not decode (none expected).
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        ns = node.get_namespace()
        self.records = RunRecords()
        self.done = False
        self.received: dict[str, int] = {}
        self.last_sim_time = 0.0
        self.subscriptions: dict[str, Any] = {}
        self.lost = 0

        def subscribe(msg_type: Any, topic: str, callback: Any, qos: Any) -> Any:
            decode = cdr.codec_for(msg_type).decode

            def on_bytes(data: bytes) -> None:
                try:
                    msg = decode(data)
                except cdr.CdrError:
                    self.lost += 1
                    return
                callback(msg)
            return subscribe_take_all(node, msg_type, topic, on_bytes, qos, raw=True)

        def full(topic: str) -> str:
            return qualify(topic.lstrip('/'), ns)

        def keep(topic: str):
            name = full(topic)

            def cb(msg):
                self.records.add(topic, msg)
                self.received[name] = self.received.get(name, 0) + 1
            return cb

        keep_truth = keep('/truth/plant')

        def on_truth(msg):
            keep_truth(msg)
            self.last_sim_time = msg.sim_time

        self.subscriptions[full('truth/plant')] = subscribe(
            PlantTruth, 'truth/plant', on_truth, RECORD_QOS)
        dq = type(DIAGNOSIS_QOS)(history=DIAGNOSIS_QOS.history, depth=1000,
                                 reliability=DIAGNOSIS_QOS.reliability,
                                 durability=DIAGNOSIS_QOS.durability)
        for topic, msg_type, qos in (('/fault_diagnosis', FaultDiagnosis, dq),
                                     ('/wheel_torque_cmd', JointState, RECORD_QOS),
                                     ('/controller/status', ControllerStatus, RECORD_QOS),
                                     ('/driver/reference', DriverReference, RECORD_QOS)):
            self.subscriptions[full(topic)] = subscribe(
                msg_type, topic.lstrip('/'), keep(topic), qos)

        def on_done(msg):
            self.done = self.done or bool(msg.data)
        node.create_subscription(Bool, 'plant/done', on_done, LATCHED_QOS)

    align_lag_ns: int = 0
    """--vehicle can: > 0 re-keys the truth to the bridge's sample stamps (runlog.align_truth)."""

    def log(self) -> dict[str, Any]:
        """Arrays in the layout of fourwia_eval.closed_loop's log (rows: truth samples)."""
        return self.records.log(self.align_lag_ns)


def drain_with_wait_set(node: Any, executor: Any, context: Any, count: Any,
                        idle_s: float = 0.3, max_s: float = 5.0) -> None:
    """Take what the node's readers still hold with a wait set (SingleThreadedExecutor), then
    put the node back on ``executor``.

    A wait set sees every reader that holds data, whatever events were or were not signalled;
    after the run this makes sure that nothing an events executor might have left untaken is
    lost to the scoring (``count()`` rising = messages taken; spun until it has been still for
    ``idle_s``, at most ``max_s``).
    """
    executor.remove_node(node)
    single = SingleThreadedExecutor(context=context)
    single.add_node(node)
    try:
        start = last_change = time.monotonic()
        last = count()
        while time.monotonic() - last_change < idle_s and time.monotonic() - start < max_s:
            single.spin_once(timeout_sec=0.02)
            if count() != last:
                last, last_change = count(), time.monotonic()
    finally:
        single.remove_node(node)
        single.shutdown()
        executor.add_node(node)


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
    ns = getattr(opts, 'namespace', None) or '/'
    clock = qualify('clock', ns) if ns != '/' and lockstep else '/clock'
    extra = {qualify('controller/status', ns): (1, 1), qualify('plant/done', ns): (1, 1),
             '/diagnostics': (3, 0),
             clock: (1, 2 if lockstep else 0),   # diagnosis and controller use sim time
             # the odometry source's frames (fourwia_ros.frames); /tf and /tf_static are absolute
             '/tf': (1, 0), '/tf_static': (1, 0), qualify('robot_description', ns): (1, 0)}
    return {t: v for t, v in extra.items() if t not in expected}


def start_recorder(graph: ProcessGraph, node: Any, opts: argparse.Namespace) -> None:
    """Start the recorder before the nodes and wait until it listens.

    It records every topic (subscribing each once a publisher appears, with a QoS adapted to
    the offers, deep reliable queues). The nodes publish /diagnostics on a wall timer from their
    start, before the run, transient local (depth 10): the recorder, subscribing transient local
    to match, also gets the reports sent before discovery matched it. The run's options go into
    the bag's custom_data (fourwia_bringup.options.RUN_INFO_KEY) for report and re-diagnosis.
    """
    info = json.dumps(run_info_from_opts(opts), sort_keys=True)
    only = []
    ns = getattr(opts, 'namespace', None)
    if ns:   # another graph may share the domain: only this one's topics, and the absolute
        # ones it publishes on (its /tf frames carry the namespace as their prefix)
        only = ['--regex', f'^({re.escape(ns)}/.*|/diagnostics|/tf|/tf_static)$']
    graph.start_node('recorder', 'fourwia_bringup', 'recorder',
                     ['--all', *only, '--output', str(opts.record), '--executor', opts.executor,
                      '--custom-data', f'{RUN_INFO_KEY}={info}'])


def start_liveview(graph: ProcessGraph, opts: argparse.Namespace) -> None:
    """--foxglove: the live view (fourwia_bringup.liveview) as one more process, on the sim
    clock in lockstep; it takes the streams best effort, so it never holds the graph back."""
    lockstep = opts.clock == 'lockstep'
    ns = getattr(opts, 'namespace', None) or '/'
    remaps = {'/clock': qualify('clock', ns)} if lockstep and ns != '/' else None
    graph.start_node('liveview', 'fourwia_bringup', 'liveview',
                     ['--host', opts.foxglove_host, '--port', str(opts.foxglove),
                      *ros_args(params={'use_sim_time': lockstep}, remaps=remaps)])


def stop_graph(graph: ProcessGraph, last: Sequence[str] = ('recorder',),
               timeout_s: float = 10.0) -> dict[str, int]:
    """Stop the nodes (SIGINT together), then the processes in ``last`` (the recorder).

    The recorder stops after every node has exited, so it has all they published; it then
    drains its queues and closes the bag. Return name -> exit code of every process.
    """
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


def recorder_report(graph: ProcessGraph) -> dict[str, Any]:
    """What the recorder printed at exit (its last JSON line: bag, per-topic ``counts``,
    ``taken_by_final_drain``); {} if none."""
    proc = graph.processes.get('recorder')
    if proc is None:
        return {}
    for line in reversed(proc.stdout_text().splitlines()):
        if line.startswith('{'):
            return json.loads(line)
    return {}


def wait_exit(graph: ProcessGraph, timeout_s: float = 10.0,
              keep: Sequence[str] = ('recorder',)) -> None:
    """Wait until every node process (not those in ``keep``) has exited by itself (after a
    lifecycle shutdown), at most timeout_s: a signal sent while one is already ending would
    kill it mid-exit."""
    deadline = time.monotonic() + timeout_s
    for name, proc in graph.processes.items():
        if name in keep:
            continue
        try:
            proc.popen.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            return


def take_down_after(graph: ProcessGraph, manager: LifecycleManager | None,
                    say: Any) -> None:
    """A run failed: take the live part of the graph down through the lifecycle manager
    (controller deactivated first), short timeouts, before the processes are stopped."""
    if manager is None:
        return
    for name in graph.dead():
        try:
            manager.mark_failed(name, 'process died')
        except KeyError:
            pass                           # not a managed node (the recorder)
    problems = manager.take_down(timeout_s=2.0)
    if problems:
        say(f'taking the graph down: {problems}')
    wait_exit(graph, timeout_s=5.0)


def run(opts: argparse.Namespace, progress: Any = None,
        log_out: dict | None = None) -> dict[str, Any]:
    """Run the graph for these options; return the summary dict (see module doc).

    :param log_out: if given, filled with the run's log (closed_loop column names, one row per
        sensor stamp), for tests and tools that compare trajectories

    :raises GraphError: a node died, the graph never matched, or the run timed out.
    """
    scenario = load_scenario(opts.scenario)
    duration = opts.duration if opts.duration is not None else scenario.duration_s
    timeout = opts.timeout if opts.timeout is not None else 30.0 + 20.0 * duration
    domain = opts.domain_id if opts.domain_id is not None else pick_domain_id()
    log_dir = Path(opts.log_dir) if opts.log_dir else Path(tempfile.mkdtemp(prefix='fourwia-'))
    say = progress or (lambda text: None)

    ns = getattr(opts, 'namespace', None) or '/'
    use_fourwia_profiles()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node('bringup_monitor', namespace=ns, context=ctx)
    executor = make_executor(opts.executor, ctx)
    executor.add_node(node)
    graph = ProcessGraph(log_dir, domain_id=domain)
    t_start = time.monotonic()
    ok = False
    manager: LifecycleManager | None = None
    try:
        monitor = Monitor(node)
        if opts.record:
            start_recorder(graph, node, opts)
        if getattr(opts, 'foxglove', None) is not None:
            start_liveview(graph, opts)
            say(f'live view: Foxglove -> ws://{opts.foxglove_host}:{opts.foxglove}')
        can = getattr(opts, 'vehicle', 'sim') == 'can'
        if can:
            monitor.align_lag_ns = int(4e9 / opts.rate)   # 4 periods
        if can and opts.can_port is None:
            opts.can_port = CAN_PORT_BASE + domain     # one bus per domain: no crosstalk
        for name, pkg, exe, args in process_commands(opts, scenario, log_dir):
            graph.start_node(name, pkg, exe, args)
        expected = graph_endpoints(ns)
        for topic in ('truth/plant', 'wheel_torque_cmd', 'fault_diagnosis',
                      'driver/reference'):
            topic = qualify(topic, ns)
            pubs, subs = expected.get(topic, (1, 0))
            expected[topic] = (pubs, subs + 1)     # the monitor
        if opts.record:
            expected.update(recorded_extra_endpoints(opts, expected))
            if can:   # the bridge's CAN-side topics, and one more /diagnostics publisher
                expected.update({qualify('motor/states', ns): (1, 0), '/diagnostics': (4, 0)})
            expected = {t: (p, s + 1) for t, (p, s) in expected.items()}
        t_ready = 0.0

        def wait_graph() -> None:
            nonlocal t_ready
            say(f'graph: domain {domain}, logs in {log_dir}; nodes configured, waiting for '
                'endpoints to match')
            wait_for_endpoints(node, expected, timeout_s=60.0, check=graph.check_alive)
            wait_for_matched(node, monitor.subscriptions, timeout_s=30.0,
                             check=graph.check_alive)
            if opts.clock == 'realtime':
                let_matches_settle(lambda t: spin_once(node, t), graph.check_alive)
            t_ready = time.monotonic() - t_start

        manager = LifecycleManager(node, MANAGED_ORDER['can' if can else 'sim'],
                                   lambda t: spin_once(node, t), graph.check_alive)
        try:
            manager.bring_up(between=wait_graph)
        except LifecycleError as err:
            raise GraphError(f'bring-up failed: {err}') from None
        say(f'graph ready in {t_ready:.1f} s; running {scenario.name} for {duration:g} s '
            f'({opts.clock}, {opts.rate:g} Hz, {opts.controller})')
        t_run0 = time.monotonic()
        next_report = t_run0 + 2.0
        while not monitor.done:
            spin_once(node, 0.02)
            graph.check_alive()
            try:
                manager.watch()
            except LifecycleError as err:
                raise GraphError(f'lifecycle manager: {err}') from None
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
        records = monitor.records
        while time.monotonic() < settle_end:
            spin_once(node, 0.02)
            want = len(records.truth)
            if want >= stamps_expected and all(
                    len(store) >= want for store in (records.diag, records.cmd,
                                                     records.status, records.ref)):
                break
            total = sum(monitor.received.values())
            if total != last_total:
                quiet_since, last_total = time.monotonic(), total
            elif time.monotonic() - quiet_since > 1.0:
                break
        before = sum(monitor.received.values())
        drain_with_wait_set(node, executor, ctx, lambda: sum(monitor.received.values()))
        late = sum(monitor.received.values()) - before
        if late and not isinstance(executor, SingleThreadedExecutor):
            say(f'the final wait-set drain took {late} messages the events executor had left')
        problems = manager.take_down()
        if problems:
            raise GraphError(f'graph did not go down cleanly: {problems}')
        manager = None
        wait_exit(graph)        # finalized nodes end their processes themselves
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
        summary['graph'] = {'domain_id': domain, 'namespace': ns, 'clock': opts.clock,
                            'rate_hz': opts.rate,
                            'ready_s': t_ready, 'wall_time_s': wall_run,
                            'received_by_monitor': dict(sorted(monitor.received.items())),
                            'taken_by_final_drain': late,
                            'log_dir': str(log_dir)}
        if opts.record:
            summary['graph']['bag'] = str(opts.record)
            report = recorder_report(graph)
            recorded = dict(sorted(report.get('counts', {}).items()))
            summary['graph']['recorded'] = recorded
            summary['graph']['recorder_taken_by_final_drain'] = report.get(
                'taken_by_final_drain', 0)
            lost = {t: (n, recorded.get(t, 0)) for t, n in summary['messages'].items()
                    if recorded.get(t, 0) != n}
            if lost:
                say(f'recorded counts differ from published (published, recorded): {lost}')
        ok = True
        if opts.plot:
            plot_log(run_log, summary, opts.plot)
        return summary
    finally:
        if not ok:
            try:
                take_down_after(graph, manager, say)
            except Exception as err:  # noqa: BLE001  (the run's own error is the one to show)
                say(f'taking the graph down failed: {err}')
        stop_graph(graph)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        if not ok:
            say(f'node logs kept in {log_dir}')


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
