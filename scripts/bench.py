#!/usr/bin/env python3
"""Benchmarks of the fourwia project: speed of the loop and the graph, command latency, allocation.

    source scripts/env.sh
    scripts/bench.py [--quick] [--json FILE] [--only PART,...]

Parts (each timing beside its baseline from the same run: this 2-core machine is shared):

1. inprocess: the in-process closed loop (fourwia_eval.closed_loop.run_scenario, the loop of
   scripts/simulate.py, j-turn at 200 Hz): simulated s per wall s; and the same loop replicated
   here with perf_counter around each call: plant (PlantSim.step + driver reference), diagnosis
   (FaultDiagnoser.update), controller (FaultTolerantController.update; inside it the SMC law,
   the reference model + equivalent-control terms) and allocation (its own solve_time_s);
2. allocation: us per solve for ControlAllocator.allocate as used (active-set) and with OSQP,
   OSQP alone as configured, tuned and polished, and fourwia_ftc.active_set (warm, cold, numpy),
   on the problems of a closed-loop j-turn and on 10,000 random feasible problems, with the
   largest solution differences against OSQP at eps 1e-9 and the active-set KKT residual;
3. lockstep: the graph (the three node processes with scripts/bringup.py's command lines, and
   bringup's Monitor subscriptions in this process: the load of scripts/bringup.py) at 100, 200,
   500 and 1000 Hz, beside (1); CPU per step of each process (/proc); at 200 Hz the run is as
   long as (1)'s and its summary is compared with (1)'s (detections, tracking figures); then
   A/B at 200 Hz, interleaved: executor (FOURWIA_EXECUTOR single / events) x wire
   (FOURWIA_WIRE rclpy / cdr), and bringup's Monitor on decoded raw subscriptions;
4. pingpong: bare rclpy round trip between this process and a child process
   (std_msgs/Float64MultiArray, 16 doubles, 2,000 rounds, spin_once loop), with each executor:
   what (5)'s latency is divided by;
5. realtime: the graph on the wall clock at 200, 500 and 1000 Hz (30 s each; 5 s with --quick):
   for every sample, its header stamp (the plant's wall clock when it was sent) to the time this
   process receives the command that answers it: p50/p99/max; missed deadlines (no command
   received before the next sample's stamp);
6. memory and start-up: resident memory (VmRSS, max) of each node process over the graph runs,
   beside the bare rclpy ping-pong child; start-up of the graph to ready (processes started to
   every endpoint matched).

Node processes can be profiled: FOURWIA_PROFILE=DIR makes each write DIR/<node>.prof (cProfile
of the spinning thread's CPU time; FOURWIA_PROFILE_CLOCK=wall for wall time).

Full run about 4 minutes on an idle machine (under 5 minutes), --quick about 1.5 minutes.
Progress goes to stderr; the table (markdown) to stdout; --json FILE writes every figure, with
the headline keys of issue 8 at the top level.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
from pathlib import Path
import platform
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable

from _srcpath import add_source_paths

HERE = Path(__file__).resolve().parent
SCENARIO = 'j-turn'
PINGPONG_ROUNDS = 2000
RANDOM_CASES = 10_000
LOCKSTEP_RATES = (100, 200, 500, 1000)
REALTIME_RATES = (200, 500, 1000)


def say(text: str) -> None:
    print(f'[bench] {text}', file=sys.stderr, flush=True)


def pct(values, q: float) -> float:
    """q-th percentile (0..100) by linear interpolation; nan for no values."""
    vals = sorted(values)
    if not vals:
        return math.nan
    pos = (len(vals) - 1) * q / 100.0
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(vals) - 1)
    return vals[lo] + (vals[hi] - vals[lo]) * (pos - lo)


def stats_us(seconds) -> dict[str, float]:
    us = [s * 1e6 for s in seconds]
    return {'p50': pct(us, 50), 'p99': pct(us, 99), 'max': max(us) if us else math.nan,
            'mean': statistics.fmean(us) if us else math.nan, 'n': len(us)}


@contextlib.contextmanager
def quiet_stdout():
    """Silence file descriptor 1 (OSQP's polish prints from C even with verbose off)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


# ---------------------------------------------------------------------------------- machine
def machine() -> dict[str, Any]:
    import numpy
    import osqp

    cpu = 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return {'cpu': cpu, 'cores': os.cpu_count(), 'python': platform.python_version(),
            'numpy': numpy.__version__, 'osqp': osqp.__version__,
            'rmw': os.environ.get('RMW_IMPLEMENTATION', 'default (rmw_fastrtps_cpp)'),
            'kernel': platform.release(), 'load_avg_start': list(os.getloadavg())}


# ---------------------------------------------------------------------------------- part 1, 6
def _closed_loop_parts(scn_name: str, duration_s: float, control_dt: float = 0.005):
    """Objects of fourwia_eval.closed_loop.run_scenario's loop, set up the same way."""
    import dataclasses

    from fourwia_diagnosis.estimator import FaultDiagnoser
    from fourwia_ftc.config import load_controller_config
    from fourwia_ftc.controller import FaultTolerantController
    from fourwia_model.params import load_vehicle_params, with_overrides
    from fourwia_model.tire import load_tire_model
    from fourwia_plant.scenarios import load_scenario
    from fourwia_plant.sim import PlantSim

    scn = load_scenario(scn_name)
    scn_run = dataclasses.replace(scn, driver=None)
    nom = load_vehicle_params()
    if scn.k0_override is not None:
        nom = with_overrides(nom, k0=scn.k0_override)
    tire = load_tire_model()
    try:
        from fourwia_diagnosis.config import load_diagnosis_config
        dcfg = load_diagnosis_config()
    except OSError:
        from fourwia_diagnosis.config import DiagnosisConfig
        dcfg = DiagnosisConfig()
    sim = PlantSim(scn_run, None, None, None, 0, control_dt)
    diagnoser = FaultDiagnoser(nom, tire, dcfg, control_dt)
    ctrl = FaultTolerantController(nom, tire, load_controller_config(), control_dt, mode='ftc')
    n = int(round(duration_s / control_dt))
    return sim, diagnoser, ctrl, n


def run_loop(duration_s: float, record: list | None = None, parts=None) -> dict[str, Any]:
    """The in-process loop with perf_counter around each call; optionally records allocations.

    Inside the controller update, the sliding-mode law (SlidingModeController.control, eqs.
    41-45) and the reference model + equivalent-control terms are timed by wrapping the methods
    (a wrapper costs ~0.2 us, counted in them).

    :param parts: (sim, diagnoser, controller, cycles) already set up (default: set up here)
    """
    sim, diagnoser, ctrl, n = parts or _closed_loop_parts(SCENARIO, duration_s)
    if record is not None:
        orig = ctrl.allocator.allocate

        def recording(v, b_mat, u_lo, u_hi, b_nominal=None, weights=None):
            record.append((v.copy(), b_mat.copy(), u_lo.copy(), u_hi.copy(),
                           None if weights is None else weights.copy()))
            return orig(v, b_mat, u_lo, u_hi, b_nominal=b_nominal, weights=weights)
        ctrl.allocator.allocate = recording
    pc = time.perf_counter
    t_smc: list[float] = []
    t_model: list[float] = []

    def timed_into(store: list, fn: Callable) -> Callable:
        def wrapper(*args, **kwargs):
            t0 = pc()
            out = fn(*args, **kwargs)
            store.append(pc() - t0)
            return out
        return wrapper
    ctrl.smc.control = timed_into(t_smc, ctrl.smc.control)
    ctrl.reference.update = timed_into(t_model, ctrl.reference.update)
    ctrl.terms.evaluate = timed_into(t_model, ctrl.terms.evaluate)
    t_plant, t_diag, t_ctrl, t_alloc = [], [], [], []
    sample = sim.reset()
    diag = None
    t_start = pc()
    for _ in range(n):
        t0 = pc()
        v_des, delta = sim.driver_reference()
        t1 = pc()
        out = ctrl.update(sample, v_des, delta, diag)
        t2 = pc()
        sample = sim.step(out.u)
        t3 = pc()
        diag = diagnoser.update(sample, out.u)
        t4 = pc()
        t_plant.append((t1 - t0) + (t3 - t2))
        t_ctrl.append(t2 - t1)
        t_alloc.append(out.solve_time_s)
        t_diag.append(t4 - t3)
    wall = pc() - t_start
    # reference.update and terms.evaluate both run once per cycle: pair them
    model = [a + b for a, b in zip(t_model[0::2], t_model[1::2])]
    return {'wall_s': wall, 'sim_s': n * sim.control_dt, 'plant': t_plant, 'diagnosis': t_diag,
            'controller': t_ctrl, 'allocation': t_alloc, 'smc': t_smc, 'model': model}


def part_inprocess(quick: bool) -> dict[str, Any]:
    from fourwia_eval.closed_loop import run_scenario

    duration = 5.0 if quick else 10.0
    say(f'1: in-process closed loop, {SCENARIO} {duration:g} s at 200 Hz')
    out: dict[str, Any] = {'scenario': SCENARIO, 'duration_s': duration, 'control_dt_s': 0.005}
    t0 = time.perf_counter()
    _, summary = run_scenario(SCENARIO, 'ftc', None, None, duration)
    out['run_scenario_wall_incl_scoring_s'] = time.perf_counter() - t0
    out['run_scenario_realtime_factor'] = summary['performance']['realtime_factor']
    out['summary'] = summary            # the reference of the graph equivalence check (part 2)
    loop = run_loop(duration)
    rf = loop['sim_s'] / loop['wall_s']
    out['loop_realtime_factor'] = rf
    out['loop_wall_s'] = loop['wall_s']
    tot = loop['wall_s']
    ctrl_only = [c - a for c, a in zip(loop['controller'], loop['allocation'])]
    parts = {'plant': loop['plant'], 'diagnosis': loop['diagnosis'],
             'controller_excl_allocation': ctrl_only, 'allocation': loop['allocation']}
    out['breakdown'] = {k: {'share': sum(v) / tot, 'us_per_cycle': stats_us(v)}
                        for k, v in parts.items()}
    accounted = sum(sum(v) for v in parts.values())
    out['breakdown']['loop_overhead'] = {'share': (tot - accounted) / tot}
    out['diagnosis_update_us'] = stats_us(loop['diagnosis'])
    out['controller_update_us'] = stats_us(loop['controller'])
    out['smc_update_us'] = stats_us(loop['smc'])
    out['reference_and_terms_us'] = stats_us(loop['model'])
    out['plant_step_us'] = stats_us(loop['plant'])
    out['allocation_in_loop_us'] = stats_us(loop['allocation'])
    out['inprocess_realtime_factor'] = out['run_scenario_realtime_factor']
    say(f'   run_scenario {out["inprocess_realtime_factor"]:.1f}x real time, bare loop {rf:.1f}x')
    return out


# ---------------------------------------------------------------------------------- ROS helpers
_domain_counter = [0]


def bench_domain_id() -> int:
    """A ROS_DOMAIN_ID in 201..232: outside the 1..200 that fourwia_bringup.graph.pick_domain_id
    hands to other runs and tests on this machine, so their graphs never mix with ours."""
    _domain_counter[0] += 1
    return 201 + (os.getpid() + 7 * _domain_counter[0]) % 32


def _stamp_ns_from_cdr(data: bytes) -> int:
    # CDR: 4-byte encapsulation header, then std_msgs/Header.stamp (int32 sec, uint32 nanosec)
    little = data[1] == 1
    sec, nsec = struct.unpack('<iI' if little else '>iI', data[4:12])
    return sec * 1_000_000_000 + nsec


def _vmrss_kb(pid: int) -> int:
    """VmRSS of pid plus its child processes (kB); 0 if gone."""
    total = 0
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                total += int(line.split()[1])
                break
    except OSError:
        return 0
    try:
        for task in Path(f'/proc/{pid}/task').iterdir():
            kids = (task / 'children').read_text().split()
            total += sum(_vmrss_kb(int(k)) for k in kids)
    except OSError:
        pass
    return total


class Probe:
    """This process's ROS node: sample and command stamps with receive times, raw (no decode).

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

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node('bench_probe', context=self.ctx)
        self.executor = _executor(executor, self.ctx)
        self.executor.add_node(self.node)
        self.samples: list[tuple[int, int]] = []
        self.commands: list[tuple[int, int]] = []
        self.done = False
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        from fourwia_ros.base_node import LATCHED_QOS
        if listen:
            now = time.time_ns
            stamp = _stamp_ns_from_cdr
            samples, commands = self.samples, self.commands
            self.node.create_subscription(
                JointState, '/wheel_states', lambda d: samples.append((stamp(d), now())), qos,
                raw=True)
            self.node.create_subscription(
                JointState, '/wheel_torque_cmd', lambda d: commands.append((stamp(d), now())),
                qos, raw=True)

        def on_done(msg):
            self.done = self.done or bool(msg.data)
        self.node.create_subscription(Bool, '/plant/done', on_done, LATCHED_QOS)

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of pid (from /proc/pid/stat); nan if gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _decoded_subscriptions(node: Any) -> None:
    """Make `node.create_subscription` subscribe raw and hand callbacks fourwia_ros.cdr views
    (what FourwiaNode.create_decoded_subscription does in the nodes), for types it encodes."""
    from fourwia_ros.cdr import codec_for

    orig = node.create_subscription

    def create(msg_type, topic, callback, qos, **kwargs):
        try:
            decode = codec_for(msg_type).decode
        except NotImplementedError:
            return orig(msg_type, topic, callback, qos, **kwargs)
        return orig(msg_type, topic, lambda data: callback(decode(data)), qos, raw=True,
                    **kwargs)
    node.create_subscription = create


def run_graph(rate_hz: int, clock: str, duration_s: float, listen: bool, monitor: bool = False,
              env: dict[str, str] | None = None, monitor_wire: str = 'rclpy') -> dict[str, Any]:
    """Start the three nodes (bringup's command lines), run to plant/done, stop; measure.

    :param listen: record raw stamps of /wheel_states and /wheel_torque_cmd (latency figures)
    :param monitor: also subscribe like scripts/bringup.py's monitor (fourwia_bringup.bringup.
        Monitor: truth, diagnosis, commands, status, reference, deserialised), so the load is
        that of `scripts/bringup.py`; its log gives the run's summary (``summary``)
    :param env: extra environment of the node processes (e.g. FOURWIA_EXECUTOR)
    :param monitor_wire: 'rclpy' (bringup's Monitor as it is: typed subscriptions) or 'cdr'
        (the same Monitor on raw subscriptions decoded by fourwia_ros.cdr)
    """
    from std_srvs.srv import Trigger

    from fourwia_bringup.bringup import GRAPH_ENDPOINTS, Monitor, build_parser, node_commands
    from fourwia_bringup.graph import ProcessGraph
    from fourwia_bringup.ready import wait_for_endpoints
    from fourwia_plant.scenarios import load_scenario

    opts = build_parser().parse_args(['--scenario', SCENARIO, '--duration', f'{duration_s:g}',
                                      '--rate', str(rate_hz), '--clock', clock, '--quiet'])
    scenario = load_scenario(opts.scenario)
    domain = bench_domain_id()
    log_dir = Path(tempfile.mkdtemp(prefix='fourwia-bench-'))
    graph = ProcessGraph(log_dir, domain_id=domain, env=env)
    probe = Probe(domain, listen, executor='single' if monitor else 'events')
    if monitor and monitor_wire == 'cdr':
        _decoded_subscriptions(probe.node)
    mon = Monitor(probe.node) if monitor else None
    res: dict[str, Any] = {'rate_hz': rate_hz, 'clock': clock, 'duration_s': duration_s,
                           'env': dict(env or {}), 'monitor': monitor,
                           'monitor_wire': monitor_wire if monitor else None}
    rss: dict[str, int] = {}
    ok = False
    try:
        t0 = time.monotonic()
        for name, pkg, exe, args in node_commands(opts, scenario):
            graph.start_node(name, pkg, exe, args)
        expected = dict(GRAPH_ENDPOINTS)
        extra = set()
        if listen:
            extra |= {'/wheel_states', '/wheel_torque_cmd'}
        if monitor:
            extra |= {'/truth/plant', '/wheel_torque_cmd', '/fault_diagnosis',
                      '/driver/reference'}
        for topic in extra:
            pubs, subs = expected.get(topic, (1, 0))
            expected[topic] = (pubs, subs + (2 if listen and monitor
                                             and topic == '/wheel_torque_cmd' else 1))
        wait_for_endpoints(probe.node, expected, timeout_s=60.0, check=graph.check_alive)
        res['ready_s'] = time.monotonic() - t0
        client = probe.node.create_client(Trigger, '/plant_node/start')
        if not client.wait_for_service(timeout_sec=30.0):
            raise RuntimeError('plant_node/start service not available')
        pids = {name: proc.popen.pid for name, proc in graph.processes.items()}
        cpu0 = {name: _cpu_s(pid) for name, pid in pids.items()}
        cpu0_self = time.process_time()
        # rmw drops a service response whose client reader is not matched yet ("failed to
        # send response (timeout)" on the plant's stderr): ask again after 5 s; a plant that
        # did start says 'already started'
        deadline = time.monotonic() + 30.0
        future = client.call_async(Trigger.Request())
        asked = time.monotonic()
        while not future.done():
            probe.spin_once(0.01)
            graph.check_alive()
            now = time.monotonic()
            if now > deadline:
                raise RuntimeError('plant_node did not answer ~/start within 30 s')
            if now - asked > 5.0:
                future = client.call_async(Trigger.Request())
                asked = now
                res['start_retries'] = res.get('start_retries', 0) + 1
        reply = future.result()
        if not (reply.success or reply.message == 'already started'):
            raise RuntimeError(f'plant refused to start: {reply.message}')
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
                for name, proc in graph.processes.items():
                    rss[name] = max(rss.get(name, 0), _vmrss_kb(proc.popen.pid))
            if now > limit:
                raise RuntimeError(f'{clock} {rate_hz} Hz run did not finish in time')
        res['wall_s'] = time.monotonic() - t_run
        cpu = {name: _cpu_s(pid) - cpu0[name] for name, pid in pids.items()}
        cpu['bench_probe' + ('_and_monitor' if monitor else '')] = (time.process_time()
                                                                   - cpu0_self)
        for name, proc in graph.processes.items():
            rss[name] = max(rss.get(name, 0), _vmrss_kb(proc.popen.pid))
        settle = time.monotonic() + 0.3
        while time.monotonic() < settle:
            probe.spin_once(0.02)
        res['vmrss_max_kb'] = rss
        steps = max(int(round(duration_s * rate_hz)), 1)
        res['cpu_s'] = cpu
        res['cpu_us_per_step'] = {k: 1e6 * v / steps for k, v in cpu.items()}
        res['cpu_share_of_wall'] = {k: v / res['wall_s'] for k, v in cpu.items()}
        codes = graph.stop()
        res['exit_codes'] = codes
        res['tracebacks'] = sorted(graph.tracebacks())
        res['warnings'] = {name: [ln for ln in p.stderr_text().splitlines()
                                  if ln.startswith(('[WARN]', '[ERROR]'))
                                  and 'FAULT on wheel' not in ln][:5]
                           for name, p in graph.processes.items()}
        if mon is not None:
            from fourwia_bringup.bringup import read_counts, score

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


def turnaround_figures(samples: list, commands: list) -> dict[str, Any]:
    """Lockstep step split, as this process receives the messages: sample k -> its command
    (the controller's part: the sample's messages in, control, command out) and command k ->
    sample k+1 (the plant's part: command in, step, sample out), ms."""
    first_s: dict[int, int] = {}
    for st, r in samples:
        first_s.setdefault(st, r)
    first_c: dict[int, int] = {}
    for st, r in commands:
        first_c.setdefault(st, r)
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
    """Latency stamp -> command received, and missed deadlines, from (stamp, receive) pairs."""
    stamps = sorted({s for s, _ in samples})
    cmd: dict[int, int] = {}
    for s, r in commands:
        if s not in cmd or r < cmd[s]:
            cmd[s] = r
    lat = [(r - s) * 1e-9 for s, r in cmd.items()]
    first_sample: dict[int, int] = {}
    for s, r in samples:
        if s not in first_sample or r < first_sample[s]:
            first_sample[s] = r
    # stamp -> this process receiving the sample itself: one hop, plus this process's own lag
    hop = sorted((r - s) * 1e-6 for s, r in first_sample.items())
    missed = no_cmd = 0
    for k in range(len(stamps) - 1):
        r = cmd.get(stamps[k])
        if r is None:
            no_cmd += 1
            missed += 1
        elif r > stamps[k + 1]:
            missed += 1
    periods = max(len(stamps) - 1, 1)
    gaps = [(b - a) * 1e-9 for a, b in zip(stamps, stamps[1:])]
    ms = [x * 1e3 for x in lat]
    return {
        'samples': len(stamps), 'commands': len(cmd),
        'latency_ms': {'p50': pct(ms, 50), 'p99': pct(ms, 99), 'max': max(ms) if ms else math.nan,
                       'mean': statistics.fmean(ms) if ms else math.nan},
        'sample_to_probe_ms': {'p50': pct(hop, 50), 'p99': pct(hop, 99),
                               'max': hop[-1] if hop else math.nan},
        'missed': missed, 'missed_no_command': no_cmd, 'missed_fraction': missed / periods,
        'sample_period_ms': {'p50': pct(gaps, 50) * 1e3, 'p99': pct(gaps, 99) * 1e3,
                             'max': max(gaps) * 1e3 if gaps else math.nan,
                             'nominal': period_s * 1e3},
    }


# ---------------------------------------------------------------------------------- part 4
def _executor(kind: str, context: Any) -> Any:
    from rclpy.executors import SingleThreadedExecutor

    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def pong_server(domain_id: int, kind: str) -> int:
    """Child process of the ping-pong: echo /bench/ping to /bench/pong (spin_once loop)."""
    import signal

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = Node('bench_pong', context=ctx)
    pub = node.create_publisher(Float64MultiArray, '/bench/pong', 10)
    node.create_subscription(Float64MultiArray, '/bench/ping', pub.publish, 10)
    ex = _executor(kind, ctx)
    ex.add_node(node)
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    try:
        while not stop and rclpy.ok(context=ctx):
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return 0


def part_pingpong(rounds: int, kind: str = 'single') -> dict[str, Any]:
    """Round trip /bench/ping -> child process -> /bench/pong, both sides on `kind` executors
    (rclpy's SingleThreadedExecutor or EventsExecutor), default QoS (reliable, depth 10)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from fourwia_bringup.graph import ros_environment

    say(f'4: bare rclpy ping-pong ({kind} executor), {rounds} rounds of Float64MultiArray '
        '(16 doubles)')
    domain = bench_domain_id()
    child = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), '--pong-server',
                              str(domain), '--pong-executor', kind],
                             env=ros_environment(domain), stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, start_new_session=True)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node('bench_ping', context=ctx)
    ex = _executor(kind, ctx)
    ex.add_node(node)
    got: list[int] = []
    pub = node.create_publisher(Float64MultiArray, '/bench/ping', 10)
    node.create_subscription(Float64MultiArray, '/bench/pong', lambda m: got.append(1), 10)
    rtt: list[float] = []
    out: dict[str, Any] = {'rounds': rounds, 'executor': kind}
    try:
        deadline = time.monotonic() + 30.0
        while (pub.get_subscription_count() < 1 or node.count_publishers('/bench/pong') < 1):
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline or child.poll() is not None:
                raise RuntimeError('ping-pong child did not match')
        time.sleep(0.2)
        msg = Float64MultiArray(data=[float(i) for i in range(16)])
        for k in range(rounds + 50):               # 50 warm-up rounds not counted
            got.clear()
            t0 = time.perf_counter()
            pub.publish(msg)
            lim = t0 + 1.0
            while not got:
                ex.spin_once(timeout_sec=0.1)
                if time.perf_counter() > lim:
                    pub.publish(msg)              # lost (should not happen, RELIABLE): resend
                    lim = time.perf_counter() + 1.0
            if k >= 50:
                rtt.append(time.perf_counter() - t0)
        out['rss_bare_rclpy_kb'] = _vmrss_kb(child.pid)
    finally:
        child.send_signal(2)
        try:
            child.wait(5)
        except subprocess.TimeoutExpired:
            child.kill()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    ms = [x * 1e3 for x in rtt]
    out.update({'rtt_ms': {'p50': pct(ms, 50), 'p99': pct(ms, 99), 'max': max(ms),
                           'mean': statistics.fmean(ms)}})
    say(f'   RTT p50 {out["rtt_ms"]["p50"]:.3f} ms, p99 {out["rtt_ms"]["p99"]:.3f} ms')
    return out


# ---------------------------------------------------------------------------------- part 2, 3, 7
def node_executor() -> str:
    """The executor the node processes use by default (fourwia_ros.base_node)."""
    from fourwia_ros.base_node import DEFAULT_EXECUTOR

    return os.environ.get('FOURWIA_EXECUTOR', DEFAULT_EXECUTOR)


def _graph_entry(g: dict[str, Any]) -> dict[str, Any]:
    keep = ('rate_hz', 'duration_s', 'env', 'wall_s', 'ready_s', 'realtime_factor',
            'cpu_us_per_step', 'cpu_share_of_wall', 'vmrss_max_kb', 'warnings', 'exit_codes',
            'tracebacks', 'messages', 'monitor_lost', 'monitor_wire')
    return {k: g[k] for k in keep if k in g}


def equivalence(graph: dict[str, Any], inproc: dict[str, Any]) -> dict[str, Any]:
    """Graph run's summary against the in-process one: detections and tracking figures."""
    def det(summary):
        return [(d['wheel'], round(d['time_s'], 6)) for d in summary['diagnosis']['detected']]

    diffs = {k: abs(v - inproc['tracking'][k]) for k, v in graph['tracking'].items()
             if isinstance(v, float) and isinstance(inproc['tracking'].get(k), float)}
    k_g = graph['diagnosis']['final']['k_hat']
    k_i = inproc['diagnosis']['final']['k_hat']
    out = {'detected_graph': det(graph), 'detected_inprocess': det(inproc),
           'same_detections': det(graph) == det(inproc),
           'tracking_max_abs_diff': max(diffs.values()) if diffs else math.nan,
           'tracking_diffs': diffs,
           'final_k_hat_max_abs_diff': max(abs(a - b) for a, b in zip(k_g, k_i)),
           'lateral_error_max_m': graph['tracking'].get('lateral_error_max_m')}
    out['equivalent'] = bool(out['same_detections'] and out['tracking_max_abs_diff'] < 1e-6)
    return out


def part_lockstep(quick: bool, reference: dict[str, Any] | None) -> dict[str, Any]:
    """Lockstep graph with scripts/bringup.py's monitor load, at each rate; executors A/B."""
    short = 1.0 if quick else 3.0
    ref_duration = reference['duration_s'] if reference else (5.0 if quick else 10.0)
    kind = node_executor()
    out: dict[str, Any] = {'duration_s': short, 'executor': kind, 'rates': {},
                           'source': 'bench harness: bringup node command lines + bringup.Monitor'
                           ' subscriptions in this process (the load of scripts/bringup.py)'}
    for rate in LOCKSTEP_RATES:
        dur = ref_duration if rate == 200 else short
        say(f'3: graph in lockstep at {rate} Hz, {dur:g} s simulated ({kind} executor)')
        g = run_graph(rate, 'lockstep', dur, listen=False, monitor=True,
                      env={'FOURWIA_EXECUTOR': kind})
        entry = _graph_entry(g)
        if rate == 200 and reference is not None and dur == ref_duration:
            entry['equivalence'] = equivalence(g['summary'], reference['summary'])
            eq = entry['equivalence']
            say(f'   equivalence with in-process: detections {eq["detected_graph"]} vs '
                f'{eq["detected_inprocess"]}, tracking max diff {eq["tracking_max_abs_diff"]:.1e}')
        out['rates'][str(rate)] = entry
        cpu = ', '.join(f'{k} {v:.0f}' for k, v in g['cpu_us_per_step'].items())
        say(f'   {g["realtime_factor"]:.2f}x real time, ready in {g["ready_s"]:.1f} s; CPU us '
            f'per step: {cpu}')
    # side by side, interleaved: what the nodes spin on (executor) x how they (de)serialize
    # (wire); 'single' + 'rclpy' is the graph before issue 8, 'events' + 'cdr' the default now.
    # Last, the same default graph with bringup's monitor on decoded raw subscriptions.
    rounds = 1 if quick else 2
    combos = [('single', 'rclpy', 'rclpy'), ('events', 'rclpy', 'rclpy'),
              ('single', 'cdr', 'rclpy'), ('events', 'cdr', 'rclpy'), ('events', 'cdr', 'cdr')]
    ab: dict[str, list] = {f'{e}+{w}' + ('+cdr_monitor' if m == 'cdr' else ''): []
                           for e, w, m in combos}
    for r in range(rounds):
        for (ex, wire, mon_wire), key in zip(combos, ab):
            say(f'3: A/B round {r + 1}: lockstep 200 Hz {short:g} s, {key}')
            g = run_graph(200, 'lockstep', short, listen=False, monitor=True,
                          env={'FOURWIA_EXECUTOR': ex, 'FOURWIA_WIRE': wire},
                          monitor_wire=mon_wire)
            ab[key].append(_graph_entry(g))
            say(f'   {g["realtime_factor"]:.2f}x real time, CPU us/step '
                f'{sum(g["cpu_us_per_step"].values()):.0f}')
    out['ab_200hz'] = {
        k: {'realtime_factor': [e['realtime_factor'] for e in v],
            'realtime_factor_median': statistics.median(e['realtime_factor'] for e in v),
            'cpu_us_per_step_median': {
                name: statistics.median(e['cpu_us_per_step'][name] for e in v)
                for name in v[0]['cpu_us_per_step']},
            'cpu_us_per_step_total_median': statistics.median(
                sum(e['cpu_us_per_step'].values()) for e in v),
            'runs': v} for k, v in ab.items()}
    return out


def part_realtime(quick: bool) -> dict[str, Any]:
    duration = 5.0 if quick else 30.0
    kind = node_executor()
    other = 'events' if kind == 'single' else 'single'
    out: dict[str, Any] = {'duration_s': duration, 'executor': kind, 'rates': {},
                           'other_executor': {}}
    runs = [(rate, kind, duration) for rate in REALTIME_RATES]
    runs.append((1000, other, 5.0 if quick else 10.0))     # the target rate, other executor
    for rate, ex, dur in runs:
        say(f'5: graph in realtime at {rate} Hz for {dur:g} s ({ex} executor)')
        g = run_graph(rate, 'realtime', dur, listen=True, env={'FOURWIA_EXECUTOR': ex})
        g['executor'] = ex
        (out['rates'] if ex == kind else out['other_executor'])[str(rate)] = g
        lat = g['latency_ms']
        say(f'   latency p50 {lat["p50"]:.3f} ms, p99 {lat["p99"]:.3f} ms, max '
            f'{lat["max"]:.2f} ms; missed {g["missed"]} of {g["samples"]}')
    return out


# ---------------------------------------------------------------------------------- part 5
def _random_case(rng):
    """Random feasible allocation QP (fourwia_ftc.active_set.random_case), in the halves
    fourwia_ftc.allocation hands to OSQP (same minimiser)."""
    from fourwia_ftc.active_set import random_case

    h, f, lo, hi = random_case(rng)
    return 0.5 * h, 0.5 * f, lo, hi


def _allocator_qp(alloc, v, b_mat, u_lo, u_hi, weights):
    """The QP ControlAllocator.allocate builds (normalised units, attainable clip, weights)."""
    import numpy as np

    u_lo = np.asarray(u_lo, dtype=float)
    u_hi = np.maximum(np.asarray(u_hi, dtype=float), u_lo)
    tn = alloc._to_norm
    bn = tn[:, None] * b_mat
    vn = tn * v
    w = alloc.q if weights is None else weights
    if alloc.cfg.alloc_clip_to_attainable:
        pos = np.maximum(bn, 0.0)
        neg = bn - pos
        vn = np.minimum(np.maximum(vn, pos @ u_lo + neg @ u_hi), pos @ u_hi + neg @ u_lo)
    bw = bn * w[:, None]
    hess = bn.T @ bw
    hess.flat[::5] += alloc.b
    return hess, -(vn @ bw), u_lo, u_hi, (bn, w, alloc.b, vn, u_lo, u_hi)


class _Osqp:
    """One OSQP problem (dense upper-triangular P pattern) updated and solved per call."""

    def __init__(self, settings: dict[str, Any]) -> None:
        import numpy as np
        import osqp
        from scipy import sparse

        self.rows = np.array([0, 0, 1, 0, 1, 2, 0, 1, 2, 3])
        self.cols = np.array([0, 1, 1, 2, 2, 2, 3, 3, 3, 3])
        indptr = np.array([0, 1, 3, 6, 10])
        p0 = np.eye(4) + 0.1
        self.solver = osqp.OSQP()
        with quiet_stdout():
            self.solver.setup(sparse.csc_matrix((p0[self.rows, self.cols], self.rows, indptr),
                                                shape=(4, 4)), np.zeros(4),
                              sparse.identity(4, format='csc'), np.zeros(4), np.ones(4),
                              **settings)
        self.core = self.solver._solver

    def solve(self, h, f, lo, hi):
        import numpy as np

        core = self.core
        core.update_data_mat(P_x=h[self.rows, self.cols], P_i=None, A_x=None, A_i=None)
        core.update_data_vec(q=f, l=lo, u=hi)
        core.solve()
        return (np.minimum(np.maximum(np.array(core.solution.x), lo), hi), int(core.info.iter),
                str(core.info.status))


def _osqp_fresh(h, f, lo, hi, settings: dict[str, Any]):
    """OSQP set up for this one problem (its own scaling): the reference answer."""
    import numpy as np
    import osqp
    from scipy import sparse

    solver = osqp.OSQP()
    solver.setup(sparse.csc_matrix(np.triu(h)), f, sparse.identity(4, format='csc'), lo, hi,
                 **settings)
    res = solver.solve(raise_error=False)
    x = res.x if res.x is not None else np.full(4, np.nan)
    return np.minimum(np.maximum(x, lo), hi), int(res.info.iter), str(res.info.status)


def _numpy_active_set(h, f, lo, hi, active):
    """The same primal active-set with numpy linear algebra (to compare with plain floats)."""
    import numpy as np

    state = np.array(active)
    pinned = lo == hi
    state[pinned] = -1
    u = np.where(state < 0, lo, np.where(state > 0, hi, np.clip(0.5 * (lo + hi), lo, hi)))
    for _ in range(50):
        free = state == 0
        if free.any():
            fx = ~free
            x = np.linalg.solve(h[np.ix_(free, free)], -(f[free] + h[np.ix_(free, fx)] @ u[fx]))
            uf = u[free]
            lof, hif = lo[free], hi[free]
            with np.errstate(divide='ignore', invalid='ignore'):
                a = np.where(x < lof - 1e-12, (lof - uf) / (x - uf),
                             np.where(x > hif + 1e-12, (hif - uf) / (x - uf), np.inf))
            k = int(np.argmin(a))
            if a[k] < 1.0:
                u[free] = np.clip(uf + max(a[k], 0.0) * (x - uf), lof, hif)
                idx = np.flatnonzero(free)[k]
                state[idx] = -1 if x[k] < lof[k] else 1
                u[idx] = lo[idx] if state[idx] < 0 else hi[idx]
                continue
            u[free] = np.clip(x, lof, hif)
        g = h @ u + f
        lam = np.where(state < 0, g, -g)
        lam[(state == 0) | pinned] = np.inf
        k = int(np.argmin(lam))
        if lam[k] >= -1e-12 * (1.0 + np.abs(f).max() + np.abs(h).max() * np.abs(u).max()):
            return u, tuple(int(s) for s in state)
        state[k] = 0
    raise RuntimeError('numpy active-set did not converge')


def part_allocation(quick: bool) -> dict[str, Any]:
    import numpy as np

    from fourwia_ftc.active_set import (
        ActiveSetSolver,
        kkt_violation,
        solve_box_qp,
        solve_box_qp_enumerate,
    )
    from fourwia_ftc.allocation import ControlAllocator
    from fourwia_ftc.config import load_controller_config
    from fourwia_model.params import load_vehicle_params

    duration = 5.0 if quick else 10.0
    say(f'2: allocation: recording the problems of a closed-loop {SCENARIO} ({duration:g} s)')
    problems: list = []
    run_loop(duration, record=problems)
    cfg = load_controller_config()
    params = load_vehicle_params()
    used = ControlAllocator(params, cfg)
    as_used_settings = dict(used._settings)
    # tuned on these closed-loop problems (grid over eps 1e-6..1e-4, rho 0.1..10, adaptive rho,
    # check_termination 1..25): the time is ~10 us of fixed cost whatever the iterations, so
    # tuning buys accuracy, not speed; this one is the most accurate of the fastest
    tuned_settings = dict(verbose=False, polishing=False, warm_starting=True, eps_abs=1e-5,
                          eps_rel=1e-5, max_iter=1000, rho=10.0, adaptive_rho=True,
                          adaptive_rho_interval=25, check_termination=25)
    polished_settings = dict(tuned_settings, polishing=True)
    tight_settings = dict(verbose=False, polishing=True, warm_starting=False, eps_abs=1e-9,
                          eps_rel=1e-9, max_iter=200_000)
    built = [_allocator_qp(used, *p) for p in problems]
    qps = [b[:4] for b in built]
    wls_inputs = [b[4] for b in built]
    pc = time.perf_counter
    out: dict[str, Any] = {'closed_loop_problems': len(qps),
                           'osqp_as_used_settings': as_used_settings,
                           'osqp_tuned_settings': tuned_settings,
                           'osqp_polished_settings': polished_settings,
                           'osqp_reference_settings': tight_settings}

    def timed(fn: Callable, items, reps: int = 3):
        """Best of reps passes (per item minimum over passes), answers of the last pass."""
        best = [math.inf] * len(items)
        answers = []
        for _ in range(reps):
            answers = []
            for i, it in enumerate(items):
                t0 = pc()
                a = fn(*it)
                dt = pc() - t0
                if dt < best[i]:
                    best[i] = dt
                answers.append(a)
        return best, answers

    # -- closed-loop sequence (warm starts meaningful), all variants interleaved per pass
    say(f'   timing {len(qps)} closed-loop problems x 3 passes per solver')
    alloc_fresh = ControlAllocator(params, cfg)
    t_used, r_used = timed(lambda v, b, lo, hi, w: alloc_fresh.allocate(v, b, lo, hi, weights=w),
                           problems)
    alloc_osqp = ControlAllocator(params, cfg, solver='osqp')
    t_aosqp, r_aosqp = timed(lambda v, b, lo, hi, w: alloc_osqp.allocate(v, b, lo, hi,
                                                                         weights=w), problems)
    osq_used = _Osqp(as_used_settings)
    t_osqp, r_osqp = timed(osq_used.solve, qps)
    osq_tuned = _Osqp(tuned_settings)
    t_tuned, r_tuned = timed(osq_tuned.solve, qps)
    osq_pol = _Osqp(polished_settings)
    with quiet_stdout():
        t_pol, r_pol = timed(osq_pol.solve, qps)
    warm = ActiveSetSolver()
    t_as, r_as = timed(warm.solve, qps)
    t_cold, r_cold = timed(lambda h, f, lo, hi: solve_box_qp(h, f, lo, hi), qps)
    warm_wls = ActiveSetSolver()
    t_wls, r_wls = timed(warm_wls.solve_wls, wls_inputs)
    act = [r.active for r in r_as]
    t_np, r_np = timed(lambda h, f, lo, hi, a: _numpy_active_set(h, f, lo, hi, a),
                       [(*q, a) for q, a in zip(qps, [act[0]] + act[:-1])])
    exact = [r.u for r in r_cold]
    with quiet_stdout():
        ref_full = [_osqp_fresh(*q, tight_settings) for q in qps]
    ref = [r[0] for r in ref_full]

    def maxdiff(a, b):
        return float(max(np.max(np.abs(x - y)) for x, y in zip(a, b)))

    iters_as = [r.iterations for r in r_as]
    out['closed_loop'] = {
        'allocate_as_used_us': stats_us(t_used),
        'allocate_solver_as_used': cfg.alloc_solver,
        'allocate_with_osqp_us': stats_us(t_aosqp),
        'max_diff_allocate_osqp_vs_active_set': maxdiff([r.u for r in r_aosqp], exact),
        'osqp_as_configured_us': stats_us(t_osqp),
        'osqp_tuned_us': stats_us(t_tuned),
        'osqp_tuned_polished_us': stats_us(t_pol),
        'active_set_warm_us': stats_us(t_as),
        'active_set_cold_us': stats_us(t_cold),
        'active_set_wls_from_b_warm_us': stats_us(t_wls),
        'active_set_numpy_warm_us': stats_us(t_np),
        'osqp_as_configured_iterations_mean': statistics.fmean(r[1] for r in r_osqp),
        'osqp_tuned_iterations_mean': statistics.fmean(r[1] for r in r_tuned),
        'osqp_as_configured_not_solved': sum(r[2] != 'solved' for r in r_osqp),
        'osqp_tuned_not_solved': sum(r[2] != 'solved' for r in r_tuned),
        'osqp_reference_not_solved': sum(r[2] != 'solved' for r in ref_full),
        'active_set_warm_solves_mean': statistics.fmean(iters_as),
        'active_set_warm_solves_max': max(iters_as),
        'max_diff_active_set_vs_osqp_reference': maxdiff(exact, ref),
        'max_diff_allocate_vs_active_set': maxdiff([r.u for r in r_used], exact),
        'max_diff_osqp_as_configured_vs_active_set': maxdiff([r[0] for r in r_osqp], exact),
        'max_diff_osqp_tuned_vs_active_set': maxdiff([r[0] for r in r_tuned], exact),
        'max_diff_osqp_polished_vs_active_set': maxdiff([r[0] for r in r_pol], exact),
        'active_set_max_kkt_residual': max(kkt_violation(*q, u) for q, u in zip(qps, exact)),
        'max_diff_numpy_vs_plain_active_set': maxdiff([u for u, _ in r_np], exact),
        'max_diff_warm_vs_cold_active_set': maxdiff([r.u for r in r_as], exact),
        'max_diff_wls_from_b_vs_active_set': maxdiff([r.u for r in r_wls], exact),
    }
    # -- random feasible problems
    n_rand = RANDOM_CASES
    say(f'   {n_rand} random feasible problems: active-set vs OSQP (reference, as configured, '
        'tuned)')
    rng = np.random.default_rng(8)
    cases = [_random_case(rng) for _ in range(n_rand)]
    t_r_as, r_r_as = timed(lambda h, f, lo, hi: solve_box_qp(h, f, lo, hi), cases, reps=1)
    o1, o2 = _Osqp(as_used_settings), _Osqp(tuned_settings)
    t_r_used, r_r_used = timed(o1.solve, cases, reps=1)
    t_r_tuned, r_r_tuned = timed(o2.solve, cases, reps=1)
    with quiet_stdout():
        r_r_ref = [_osqp_fresh(*c, tight_settings) for c in cases]
    ex = [r.u for r in r_r_as]
    ok = [k for k, r in enumerate(r_r_ref) if r[2] == 'solved']
    n_enum = 300 if quick else 1000
    t_r_enum, r_r_enum = timed(lambda h, f, lo, hi: solve_box_qp_enumerate(h, f, lo, hi),
                               cases[:n_enum], reps=1)
    out['random'] = {
        'cases': n_rand,
        'active_set_cold_us': stats_us(t_r_as),
        'osqp_as_configured_us': stats_us(t_r_used),
        'osqp_tuned_us': stats_us(t_r_tuned),
        'enumeration_us': stats_us(t_r_enum),
        'enumeration_cases': n_enum,
        'max_diff_active_set_vs_osqp_reference': maxdiff([ex[k] for k in ok],
                                                         [r_r_ref[k][0] for k in ok]),
        'max_diff_active_set_vs_osqp_reference_all': maxdiff(ex, [r[0] for r in r_r_ref]),
        'osqp_reference_not_solved': len(cases) - len(ok),
        'osqp_as_configured_not_solved': sum(r[2] != 'solved' for r in r_r_used),
        'osqp_tuned_not_solved': sum(r[2] != 'solved' for r in r_r_tuned),
        'max_diff_osqp_as_configured_vs_active_set': maxdiff([r[0] for r in r_r_used], ex),
        'max_diff_osqp_tuned_vs_active_set': maxdiff([r[0] for r in r_r_tuned], ex),
        'max_diff_enumeration_vs_active_set': maxdiff([r.u for r in r_r_enum], ex[:n_enum]),
        'active_set_max_kkt_residual': max(kkt_violation(*c, u) for c, u in zip(cases, ex)),
    }
    return out


# ---------------------------------------------------------------------------------- table
def table(res: dict[str, Any]) -> str:
    lines: list[str] = []
    m = res['machine']
    nan = math.nan

    def row(name: str, value: str, base: str = '', ratio: str = '') -> None:
        lines.append(f'| {name} | {value} | {base} | {ratio} |')

    def f3(d: dict, fmt: str = '.3f', keys=('p50', 'p99', 'max')) -> str:
        return ' / '.join(format(d.get(k, nan), fmt) for k in keys)

    lines.append(f'Machine: {m["cpu"]}, {m["cores"]} cores (nproc), Python {m["python"]}, numpy '
                 f'{m["numpy"]}, osqp {m["osqp"]}, {m["rmw"]}, node executor '
                 f'{res.get("node_executor")}; load average at start '
                 f'{m["load_avg_start"][0]:.1f}, at end {m.get("load_avg_end", [nan])[0]:.1f}'
                 f'{"; --quick" if res["quick"] else ""}')
    lines.append('')
    lines.append('| figure | value | baseline (same run) | ratio |')
    lines.append('|---|---|---|---|')
    ip = res.get('inprocess', {})
    rf_in = ip.get('inprocess_realtime_factor', nan)
    if ip:
        row(f'in-process closed loop ({SCENARIO}, run_scenario), x real time', f'{rf_in:.1f}x',
            'target 20x', f'{rf_in / 20:.2f}')
        row('in-process loop without logging (replica), x real time',
            f'{ip["loop_realtime_factor"]:.1f}x', '', '')
        for k, v in ip['breakdown'].items():
            us = v.get('us_per_cycle', {}).get('mean', nan)
            row(f'  share of loop: {k}', f'{100 * v["share"]:.0f} %',
                f'{us:.0f} us/cycle (mean)' if math.isfinite(us) else '', '')
        d, c = ip['diagnosis_update_us'], ip['controller_update_us']
        smc, model = ip['smc_update_us'], ip['reference_and_terms_us']
        row('diagnosis update (4 wheels), us p50 / p99', f'{d["p50"]:.0f} / {d["p99"]:.0f}',
            '5000 us period', f'{d["p50"] / 5000:.3f}')
        row('SMC update (eqs. 41-45), us p50 / p99', f'{smc["p50"]:.1f} / {smc["p99"]:.1f}',
            '5000 us period', f'{smc["p50"] / 5000:.4f}')
        row('reference model + equivalent-control terms, us p50 / p99',
            f'{model["p50"]:.0f} / {model["p99"]:.0f}', '', '')
        row('controller update (all, with allocation), us p50 / p99',
            f'{c["p50"]:.0f} / {c["p99"]:.0f}', '5000 us period', f'{c["p50"] / 5000:.3f}')
    ls = res.get('lockstep', {})
    for rate, e in ls.get('rates', {}).items():
        row(f'graph lockstep {rate} Hz ({e["duration_s"]:g} s), x real time',
            f'{e["realtime_factor"]:.2f}x', f'in-process {rf_in:.1f}x',
            f'{e["realtime_factor"] / rf_in:.3f}')
        cpu = e.get('cpu_us_per_step', {})
        if cpu and rate == '200':
            row('  CPU per step at 200 Hz, us: ' + ' / '.join(cpu),
                ' / '.join(f'{v:.0f}' for v in cpu.values()),
                f'total {sum(cpu.values()):.0f}', '')
        if e.get('monitor_lost'):
            row(f'  lockstep {rate} Hz: messages the monitor did not get', str(e['monitor_lost']),
                '', '')
        eq = e.get('equivalence')
        if eq:
            row('  lockstep 200 Hz = in-process: detections; max tracking difference',
                f'{eq["detected_graph"]}; {eq["tracking_max_abs_diff"]:.1e}',
                f'in-process {eq["detected_inprocess"]}',
                'equal' if eq['equivalent'] else 'DIFFERENT')
    ab = ls.get('ab_200hz', {})
    if ab:
        items = list(ab.items())
        base_k, base_v = items[0]
        for k, v in items:
            cpu = v['cpu_us_per_step_median']
            row(f'  A/B lockstep 200 Hz, {k}: x real time (median of '
                f'{len(v["realtime_factor"])}); CPU us/step plant / diagnosis / controller / '
                'monitor', f'{v["realtime_factor_median"]:.2f}x; '
                + ' / '.join(f'{x:.0f}' for x in cpu.values()),
                f'{base_k} {base_v["realtime_factor_median"]:.2f}x; '
                f'{base_v["cpu_us_per_step_total_median"]:.0f} total',
                f'{v["realtime_factor_median"] / base_v["realtime_factor_median"]:.2f}x; '
                f'{v["cpu_us_per_step_total_median"] / base_v["cpu_us_per_step_total_median"]:.2f}'
                )
            lost = [r.get('monitor_lost') for r in v['runs'] if r.get('monitor_lost')]
            if lost:
                row(f'    {k}: messages the monitor did not get', str(lost), '', '')
    pp = res.get('pingpong', {})
    rtt = pp.get('rtt_ms', {})
    for k, other in res.get('pingpong_by_executor', {}).items():
        row(f'bare rclpy ping-pong RTT ({k} executor) p50 / p99 / max, ms',
            f3(other.get('rtt_ms', {})), f'{other.get("rounds")} rounds', '')
    rt = res.get('realtime', {})
    pp_by = res.get('pingpong_by_executor', {})
    graphs = list(rt.get('rates', {}).items()) + list(rt.get('other_executor', {}).items())
    for rate, g in graphs:
        lat = g['latency_ms']
        ex = g.get('executor', '')
        base = pp_by.get(ex, pp).get('rtt_ms', rtt)
        row(f'realtime {rate} Hz ({g["duration_s"]:g} s, {ex} executor): sample stamp to '
            'command received p50 / p99 / max, ms', f3(lat),
            f'ping-pong RTT ({ex}) {f3(base)}',
            ' / '.join(f'{lat[q] / base.get(q, nan):.2f}' for q in ('p50', 'p99', 'max')))
        cpu = g.get('cpu_us_per_step', {})
        if cpu:
            period_us = 1e6 / float(rate)
            row(f'realtime {rate} Hz ({ex}): CPU per period, us: ' + ' / '.join(cpu),
                ' / '.join(f'{v:.0f}' for v in cpu.values()),
                f'period {period_us:.0f} us x {res["machine"]["cores"]} cores',
                f'{sum(cpu.values()) / (period_us * res["machine"]["cores"]):.2f} of the machine')
        row(f'realtime {rate} Hz ({ex}) missed deadlines (no command before the next sample)',
            f'{g["missed"]} of {g["samples"]} ({100 * g["missed_fraction"]:.2f} %)',
            'target 0.1 %', f'{g["missed_fraction"] / 0.001:.1f}')
        row(f'realtime {rate} Hz ({ex}): sample period p50 / p99 / max, ms; sim s per wall s',
            f'{f3(g["sample_period_ms"], ".2f")}; {g["realtime_factor"]:.2f}',
            f'nominal {g["sample_period_ms"]["nominal"]:.2f}', '')
    al = res.get('allocation', {})
    if al:
        cl = al['closed_loop']
        base = cl['allocate_with_osqp_us']['p50']
        for key, name in (('allocate_as_used_us',
                           f'ControlAllocator.allocate as used ({cl["allocate_solver_as_used"]})'),
                          ('allocate_with_osqp_us', 'ControlAllocator.allocate with OSQP'),
                          ('osqp_as_configured_us', 'OSQP solve alone, as configured'),
                          ('osqp_tuned_us', 'OSQP solve alone, tuned'),
                          ('osqp_tuned_polished_us', 'OSQP tuned + polish'),
                          ('active_set_warm_us', 'active-set solve alone, warm start'),
                          ('active_set_cold_us', 'active-set solve alone, cold start'),
                          ('active_set_numpy_warm_us', 'active-set written with numpy, warm')):
            st = cl[key]
            row(f'allocation: {name}, us p50 / p99 ({al["closed_loop_problems"]} closed-loop '
                'problems)', f'{st["p50"]:.1f} / {st["p99"]:.1f}',
                f'allocate with OSQP {base:.1f}', f'{st["p50"] / base:.2f}')
        rd = al['random']
        row(f'allocation, {rd["cases"]} random feasible cases, us p50: active-set cold / OSQP '
            'as configured / OSQP tuned', f'{rd["active_set_cold_us"]["p50"]:.1f} / '
            f'{rd["osqp_as_configured_us"]["p50"]:.1f} / {rd["osqp_tuned_us"]["p50"]:.1f}',
            f'enumeration of 3^4 patterns {rd["enumeration_us"]["p50"]:.0f}', '')
        row(f'max abs u difference over {rd["cases"]} random cases: active-set vs OSQP eps 1e-9 '
            f'+ polish ({rd["osqp_reference_not_solved"]} not solved by OSQP)',
            f'{rd["max_diff_active_set_vs_osqp_reference"]:.2e}', '', '')
        row('max abs u difference, random: OSQP as configured / tuned vs active-set',
            f'{rd["max_diff_osqp_as_configured_vs_active_set"]:.2e} / '
            f'{rd["max_diff_osqp_tuned_vs_active_set"]:.2e}', '', '')
        row('max abs u difference, closed loop: allocate (OSQP) / OSQP tuned / OSQP eps 1e-9 vs '
            'active-set', f'{cl["max_diff_allocate_osqp_vs_active_set"]:.2e} / '
            f'{cl["max_diff_osqp_tuned_vs_active_set"]:.2e} / '
            f'{cl["max_diff_active_set_vs_osqp_reference"]:.2e}', '', '')
        row('active-set KKT residual, max (closed loop / random)',
            f'{cl["active_set_max_kkt_residual"]:.1e} / {rd["active_set_max_kkt_residual"]:.1e}',
            '', '')
    mem = res.get('memory', {})
    for name, kb in mem.get('vmrss_max_kb', {}).items():
        row(f'VmRSS {name}, MB (max over graph runs)', f'{kb / 1024:.1f}',
            f'bare rclpy process {mem.get("bare_rclpy_kb", nan) / 1024:.1f}',
            f'{kb / mem.get("bare_rclpy_kb", nan):.2f}')
    if mem.get('ready_s'):
        r = mem['ready_s']
        row('graph start-up to ready (processes started to all endpoints matched), s: median '
            '/ max', f'{statistics.median(r):.2f} / {max(r):.2f}', f'{len(r)} starts', '')
    row('bench wall time, s', f'{res.get("bench_wall_s", nan):.0f}', 'limit 300 (full)', '')
    for err in res.get('errors', []):
        lines.append(f'ERROR: {err}')
    return '\n'.join(lines)


def _finite_json(obj: Any) -> Any:
    """NaN / inf -> None, numpy scalars -> float, tuples -> lists (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_json(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    try:
        val = float(obj)
    except (TypeError, ValueError):
        return str(obj)
    return val if math.isfinite(val) else None


def profile_loop(duration_s: float, top: int) -> None:
    """cProfile of the in-process loop (part 1's replica): top functions by own time."""
    import cProfile
    import pstats

    parts = _closed_loop_parts(SCENARIO, duration_s)   # set-up (imports, YAML) not profiled
    prof = cProfile.Profile()
    prof.enable()
    run_loop(duration_s, parts=parts)
    prof.disable()
    st = pstats.Stats(prof, stream=sys.stdout)
    st.sort_stats('tottime').print_stats(top)
    st.sort_stats('cumulative').print_stats(top)
    st.print_callees(r'estimator.py:\d+\((update|_core)\)')
    st.print_callees(r'controller.py:\d+\(update\)')
    st.print_callees(r'allocation.py:\d+\(allocate\)')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench.py', description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='short runs (about 1.5 minutes)')
    ap.add_argument('--json', metavar='FILE', help='write every figure as JSON here')
    ap.add_argument('--only', default='', help='comma-separated parts: inprocess, allocation, '
                    'lockstep, pingpong, realtime (default: all)')
    ap.add_argument('--profile', action='store_true',
                    help='only print a cProfile of the in-process loop (10 s of j-turn)')
    ap.add_argument('--pong-server', type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument('--pong-executor', default='single', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.pong_server is not None:
        return pong_server(args.pong_server, args.pong_executor)
    add_source_paths(prefer_source=True)
    if args.profile:
        profile_loop(10.0, 40)
        return 0
    t_start = time.monotonic()
    res: dict[str, Any] = {'quick': args.quick, 'machine': machine(), 'errors': [],
                           'node_executor': node_executor()}
    only = set(args.only.split(',')) if args.only else None

    def part(key: str, fn: Callable) -> None:
        if only is not None and key not in only:
            return
        t0 = time.monotonic()
        try:
            res[key] = fn(args.quick)
        except Exception as err:  # noqa: BLE001  (one part failing must not hide the others)
            import traceback

            traceback.print_exc()
            res['errors'].append(f'{key}: {err!r}')
        say(f'   ({key}: {time.monotonic() - t0:.1f} s)')

    part('inprocess', part_inprocess)
    part('allocation', part_allocation)
    part('lockstep', lambda quick: part_lockstep(quick, res.get('inprocess')))

    def pingpong(quick: bool) -> dict[str, Any]:
        kinds = (node_executor(), 'events' if node_executor() == 'single' else 'single')
        res['pingpong_by_executor'] = {k: part_pingpong(PINGPONG_ROUNDS, k) for k in kinds}
        return res['pingpong_by_executor'][node_executor()]
    part('pingpong', pingpong)
    part('realtime', part_realtime)
    # memory and start-up from the graph runs
    mem: dict[str, Any] = {'vmrss_max_kb': {}, 'ready_s': []}
    graphs = list(res.get('realtime', {}).get('rates', {}).values())
    graphs += list(res.get('realtime', {}).get('other_executor', {}).values())
    graphs += list(res.get('lockstep', {}).get('rates', {}).values())
    for g in graphs:
        for name, kb in g.get('vmrss_max_kb', {}).items():
            mem['vmrss_max_kb'][name] = max(mem['vmrss_max_kb'].get(name, 0), kb)
        mem['ready_s'].append(g['ready_s'])
    mem['bare_rclpy_kb'] = res.get('pingpong', {}).get('rss_bare_rclpy_kb', math.nan)
    res['memory'] = mem
    res['machine']['load_avg_end'] = list(os.getloadavg())
    res['bench_wall_s'] = time.monotonic() - t_start

    # headline keys of issue 8
    def get(path: list, default=math.nan):
        cur: Any = res
        for p in path:
            if not isinstance(cur, dict) or p not in cur:
                return default
            cur = cur[p]
        return cur

    res['inprocess_realtime_factor'] = get(['inprocess', 'inprocess_realtime_factor'])
    for rate in LOCKSTEP_RATES:
        res[f'lockstep_realtime_factor_{rate}hz'] = get(['lockstep', 'rates', str(rate),
                                                         'realtime_factor'])
    res['lockstep_200hz_equivalent_to_inprocess'] = get(['lockstep', 'rates', '200',
                                                         'equivalence', 'equivalent'], None)
    for rate in REALTIME_RATES:
        base = ['realtime', 'rates', str(rate)]
        res[f'realtime_{rate}hz_latency_p50_ms'] = get(base + ['latency_ms', 'p50'])
        res[f'realtime_{rate}hz_latency_p99_ms'] = get(base + ['latency_ms', 'p99'])
        res[f'realtime_{rate}hz_latency_max_ms'] = get(base + ['latency_ms', 'max'])
        res[f'realtime_{rate}hz_missed_fraction'] = get(base + ['missed_fraction'])
    for key, val in get(['lockstep', 'ab_200hz'], {}).items():
        res[f'lockstep_realtime_factor_200hz_{key.replace("+", "_")}'] = val[
            'realtime_factor_median']
    for rate, g in get(['realtime', 'other_executor'], {}).items():
        ex = g.get('executor')
        res[f'realtime_{rate}hz_{ex}_latency_p99_ms'] = g['latency_ms']['p99']
        res[f'realtime_{rate}hz_{ex}_missed_fraction'] = g['missed_fraction']
    res['pingpong_rtt_p50_ms'] = get(['pingpong', 'rtt_ms', 'p50'])
    res['pingpong_rtt_p99_ms'] = get(['pingpong', 'rtt_ms', 'p99'])
    res['realtime_1000hz_latency_p99_over_pingpong_p99'] = (
        res['realtime_1000hz_latency_p99_ms'] / res['pingpong_rtt_p99_ms'])
    res['allocation_us_p50'] = get(['allocation', 'closed_loop', 'allocate_as_used_us', 'p50'])
    res['allocation_solver'] = get(['allocation', 'closed_loop', 'allocate_solver_as_used'], None)
    res['allocation_osqp_allocate_us_p50'] = get(['allocation', 'closed_loop',
                                                  'allocate_with_osqp_us', 'p50'])
    res['allocation_osqp_us_p50'] = get(['allocation', 'closed_loop', 'osqp_as_configured_us',
                                         'p50'])
    res['allocation_osqp_tuned_us_p50'] = get(['allocation', 'closed_loop', 'osqp_tuned_us',
                                               'p50'])
    res['allocation_active_set_us_p50'] = get(['allocation', 'closed_loop', 'active_set_warm_us',
                                               'p50'])
    res['allocation_max_diff_random'] = get(['allocation', 'random',
                                             'max_diff_active_set_vs_osqp_reference'])
    res['diagnosis_update_us_p50'] = get(['inprocess', 'diagnosis_update_us', 'p50'])
    res['smc_update_us_p50'] = get(['inprocess', 'smc_update_us', 'p50'])
    res['controller_update_us_p50'] = get(['inprocess', 'controller_update_us', 'p50'])
    res['graph_ready_s_median'] = (statistics.median(mem['ready_s']) if mem['ready_s']
                                   else math.nan)
    res['vmrss_mb'] = {k: v / 1024 for k, v in mem['vmrss_max_kb'].items()}
    print(table(res))
    if args.json:
        Path(args.json).write_text(json.dumps(_finite_json(res), indent=2) + '\n')
        say(f'JSON written to {args.json}')
    say(f'done in {res["bench_wall_s"]:.0f} s')
    return 1 if res['errors'] else 0


if __name__ == '__main__':
    sys.exit(main())
