"""Shared rclpy glue for the fourwia nodes: the Jazzy main() shape, parameters, counters, QoS.

Only node modules import this file; the algorithm cores never import rclpy.

QoS of the graph (one place, so every node agrees):

* ``SENSOR_QOS`` for wheel_states, odom, imu, driver/reference, wheel_torque_cmd, truth/plant,
  controller/status: RELIABLE, VOLATILE, KEEP_LAST 100. The loop is on one host, where
  reliability costs nothing measurable; lockstep must lose nothing, and a recorder must get every
  message published. The publisher's depth is what a slow reliable reader can fall behind before
  it loses samples (0.5 s at 200 Hz); the control nodes never act on a backlog: they pair by
  stamp and drop what is older than the newest complete sample.
* ``OUTPUT_QOS``: what the nodes *publish* those streams with: as SENSOR_QOS but
  TRANSIENT_LOCAL. The control nodes subscribe VOLATILE (SENSOR_QOS) and so never get history
  (a restarted node does not act on old samples); a recorder or monitor subscribes
  TRANSIENT_LOCAL (``RECORD_QOS``) and gets the samples published in the moment between its
  reader matching the writer and the writer matching the reader (DDS discovery is two one-way
  matches): without it the first messages of a run were seen lost to the monitor.
* ``RECORD_QOS``: what recorders and monitors subscribe with: RELIABLE, TRANSIENT_LOCAL,
  KEEP_LAST 1000.
* ``DIAGNOSIS_QOS`` for fault_diagnosis: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 100: every
  estimate reaches the controller (which pairs it by stamp: depth 1 would let a newer estimate
  overwrite one not yet delivered), and a late-joining controller gets the newest at once.
* ``LATCHED_QOS`` for plant/done: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 (as nav2 latches poses).
* ``/diagnostics``: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 10. The standard aggregators subscribe
  volatile, which matches; a recorder subscribing transient local also gets the 1 Hz reports a
  node sent before discovery matched it (seen: 1.4-2.4 s with LOCALHOST discovery).
* ``/clock``: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 100, as OUTPUT_QOS: rclpy's time source
  subscribes best effort, volatile, depth 1 (matches, takes the newest); a recorder subscribes
  reliable transient local and gets every tick (with depth 1 a recorder lost 17 of 801 ticks).
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from fourwia_ros import cdr

SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSIS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)

COUNTS_MARKER = 'FOURWIA_PUBLISHED'
"""Prefix of the stdout line in which each node reports its per-topic publish counts at exit."""


class ParameterError(ValueError):
    """A parameter value that the node refuses, with the reason."""


EXECUTORS = ('single', 'events')
DEFAULT_EXECUTOR = 'single'
"""What the nodes spin on without `FOURWIA_EXECUTOR` (scripts/bench.py measures both)."""


def make_executor(kind: str | None = None, context: Any = None) -> Any:
    """The executor the nodes spin on: `FOURWIA_EXECUTOR` = 'single' (default) or 'events'.

    'single' is rclpy's SingleThreadedExecutor, which rebuilds a wait set in Python for every
    callback. 'events' is rclpy's EventsExecutor (rclpy.experimental): rmw's listeners queue
    events and the executor dispatches them from C++, one callback per event, timers from a C++
    timer thread (spin_once serves it as it serves 'single'). Measured side by side by
    scripts/bench.py (lockstep 200 Hz, same run): 'events' costs ~40 % less CPU per step over
    the three nodes and the graph runs correspondingly faster, with identical results (the
    nodes pair by stamp, never by arrival order). It is not the default yet because the
    graph's consumers in fourwia_bringup (the bringup monitor, the recorder) spin on
    SingleThreadedExecutor with KEEP_LAST readers: against the faster graph they fell more
    than their depth behind on a loaded machine and lost messages (graph tests failed that
    pass with 'single'); they need the same executor (and decoded raw subscriptions) first.

    Callback groups: each node keeps rclpy's default (one mutually exclusive group) and a
    single thread. Every callback touches the node's state (the stamp pairing, the estimator,
    the controller), so parallel callbacks would need locks and, under the GIL, would not run
    faster; the three processes are the parallelism.
    """
    kind = kind or os.environ.get('FOURWIA_EXECUTOR', DEFAULT_EXECUTOR)
    if kind not in EXECUTORS:
        raise ParameterError(f'FOURWIA_EXECUTOR={kind!r}: use one of {EXECUTORS}')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def _start_profiler() -> Any:
    """cProfile of the spinning node when `FOURWIA_PROFILE` names a folder (for scripts/bench.py
    and by hand); None otherwise. Set-up (imports, parameters) is not profiled. The profile
    counts the CPU time of the spinning thread (`FOURWIA_PROFILE_CLOCK=wall` for wall time)."""
    if not os.environ.get('FOURWIA_PROFILE'):
        return None
    import cProfile
    import time

    wall = os.environ.get('FOURWIA_PROFILE_CLOCK', 'cpu') == 'wall'
    profiler = cProfile.Profile(time.perf_counter if wall else time.thread_time)
    profiler.enable()
    return profiler


def _stop_profiler(profiler: Any, name: str) -> None:
    """Write the profile to $FOURWIA_PROFILE/<node name>.prof (pstats format)."""
    profiler.disable()
    folder = os.environ['FOURWIA_PROFILE']
    os.makedirs(folder, exist_ok=True)
    profiler.dump_stats(os.path.join(folder, f'{name}.prof'))


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create a node, spin it until SIGINT/SIGTERM, and shut down cleanly.

    :param make_node: builds the node (after rclpy.init).
    :param args: command-line arguments (default: sys.argv).
    :return: process exit code: 0 on a clean shutdown, 2 on refused parameters.
    """
    # SIGINT/SIGTERM only set a flag, checked between callbacks: a signal never lands in the
    # middle of a callback (a command published but not counted, a half-updated estimator).
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001  (rcl's RCLError: unreadable params file, bad -p)
        text = ' '.join(str(err).split())
        print(f'[fatal] invalid arguments: {text}', file=sys.stderr, flush=True)
        return 2
    stop = threading.Event()

    def on_signal(signum, frame) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    node = None
    profiler = None
    code = 0
    executor = make_executor()
    try:
        node = make_node()
        executor.add_node(node)
        profiler = _start_profiler()
        # spin_once in a loop, not spin(): the EventsExecutor's spin() was seen here to never
        # fire timers; spin_once serves both executors the same way.
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as err:
        print(f'[fatal] invalid parameter: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if profiler is not None and node is not None:
            _stop_profiler(profiler, node.get_name())
        if node is not None:
            if isinstance(node, FourwiaNode):
                node.report_counts()
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return code


class FourwiaNode(Node):
    """Node base: typed parameters with descriptors and checks, counted publishing, diagnostics.

    Subclasses declare parameters with :meth:`param`, which records a check; values refused by a
    check stop the node at start (ParameterError) and are refused at run time through the
    parameter callback with the reason returned to the caller.
    """

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self._checks: dict[str, Callable[[Any], str | None]] = {}
        self._read_only: set[str] = set()
        self.published: dict[str, int] = {}
        self._topic_names: dict[Any, str] = {}
        self._wire_cdr = os.environ.get('FOURWIA_WIRE', 'cdr') != 'rclpy'
        self._episodes: dict[str, bool] = {}
        self.input_errors: dict[str, int] = {}
        self._refused: str | None = None      # reason of the last refused parameter value
        self._last_error_s: dict[str, float] = {}
        self._event_log: dict[str, tuple[float, int]] = {}
        self.add_on_set_parameters_callback(self._on_set_parameters)

    # ------------------------------------------------------------ parameters
    def param(self, name: str, default: Any, description: str, *,
              lo: float | None = None, hi: float | None = None,
              choices: Sequence[str] | None = None,
              check: Callable[[Any], str | None] | None = None,
              read_only: bool = False) -> Any:
        """Declare a parameter with a descriptor (unit in `description`) and return its value.

        :param lo: inclusive lower bound (numbers).
        :param hi: inclusive upper bound (numbers).
        :param choices: allowed strings.
        :param check: extra rule: returns a reason string to refuse, None to accept.
        :param read_only: may not change after start (structure-defining parameters).
        :raises ParameterError: the start value is refused.
        """
        desc = ParameterDescriptor(description=description, read_only=read_only)
        if isinstance(default, bool):
            pass
        elif isinstance(default, int) and (lo is not None or hi is not None):
            desc.integer_range = [IntegerRange(
                from_value=int(lo if lo is not None else -2**63),
                to_value=int(hi if hi is not None else 2**63 - 1), step=0)]
        elif isinstance(default, float) and (lo is not None and hi is not None):
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                            to_value=float(hi), step=0.0)]
        if choices:
            desc.additional_constraints = 'one of: ' + ', '.join(choices)

        def rule(value: Any) -> str | None:
            if isinstance(default, float) and (isinstance(value, bool)
                                               or not isinstance(value, (int, float))):
                return f'{name} must be a number, got {value!r}'
            if isinstance(value, float) and not math.isfinite(value):
                return f'{name} must be finite, got {value}'
            if lo is not None and value < lo:
                return f'{name} = {value} is below {lo}'
            if hi is not None and value > hi:
                return f'{name} = {value} is above {hi}'
            if choices and value not in choices:
                return f'{name} = {value!r} is not one of {list(choices)}'
            return check(value) if check else None

        self._checks[name] = rule
        if read_only:
            self._read_only.add(name)
        if isinstance(default, float):
            # Accept `-p rate_hz:=200` as well as 200.0: integers are taken as floats.
            desc.dynamic_typing = True
            desc.floating_point_range = []
        try:
            self._refused = None
            value = self.declare_parameter(name, default, desc).value
        except InvalidParameterValueException as err:
            reason = self._refused or str(err)
            raise ParameterError(reason if reason.startswith(name) else f'{name}: {reason}') \
                from None
        except InvalidParameterTypeException as err:
            raise ParameterError(f'{name}: {err}') from None
        if isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f'{name} must be a number, got {value!r}')
            value = float(value)
        reason = rule(value)
        if reason:
            raise ParameterError(reason)
        return value

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            rule = self._checks.get(p.name)
            if rule is None:
                continue
            reason = rule(p.value)
            if reason:
                self._refused = reason
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def vehicle_params(self, k0: float = 0.0) -> Any:
        """Declare ``vehicle.<field>`` (read-only; defaults from config/vehicle.yaml) and
        return the validated VehicleParams (the nominal model of this node).

        :param k0: > 0 replaces vehicle.k0 (the node's own ``k0`` parameter).
        :raises ParameterError: a value VehicleParams refuses (e.g. a negative mass), with why.
        """
        from dataclasses import fields, replace

        from fourwia_model.params import load_vehicle_params

        base = load_vehicle_params()
        values = {}
        for f in fields(base):
            default = getattr(base, f.name)
            values[f.name] = self.param(f'vehicle.{f.name}', default,
                                        f'vehicle parameter {f.name} (SI, see '
                                        'fourwia_model config/vehicle.yaml)', read_only=True)
        try:
            params = replace(base, **values)
            if k0 > 0:
                params = replace(params, k0=k0)
        except (TypeError, ValueError) as err:
            raise ParameterError(str(err)) from None
        return params

    # ------------------------------------------------------------ publishing
    def refuse_fixed_config(self, params: list, keys: Any, validate: Callable[[dict], Any],
                            why: str) -> SetParametersResult:
        """Parameter callback body for configuration that is fixed while running.

        Changes of parameters not in ``keys`` pass; a change of one in ``keys`` is refused, with
        the validation error of the new configuration (``validate(values)`` raising ValueError or
        TypeError) when it is invalid, else with ``why`` (e.g. 'gains are fixed while running').
        """
        changed = {q.name: q.value for q in params if q.name in keys}
        if not changed:
            return SetParametersResult(successful=True)
        try:
            validate({**self.values, **changed})
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=False, reason=why)

    def publish(self, publisher: Any, msg: Any) -> None:
        """Publish and count per topic (the counts are reported at exit).

        The message is serialized here with fourwia_ros.cdr and published as bytes (the same
        CDR rclpy would send; it costs less than rclpy's conversion) unless
        `FOURWIA_WIRE=rclpy`.

        :param msg: the message, a view from :meth:`new_message`, or serialized bytes
        """
        if self._wire_cdr and not isinstance(msg, bytes):
            msg = cdr.try_encode(msg) or msg
        publisher.publish(msg)
        topic = self._topic_names.get(publisher)
        if topic is None:
            topic = self._topic_names[publisher] = publisher.topic_name
        self.published[topic] = self.published.get(topic, 0) + 1

    def new_message(self, msg_type: Any) -> Any:
        """An empty message to fill in and :meth:`publish`: a fourwia_ros.cdr view (plain
        attributes, the message's field names; no per-field checks, cheap to build), or the
        generated message with `FOURWIA_WIRE=rclpy`. Fixed arrays and sequences are set whole
        (``msg.k = [...]``), not item by item."""
        if self._wire_cdr:
            return cdr.codec_for(msg_type).new()
        return msg_type()

    # ------------------------------------------------------------ decoded raw subscriptions
    def create_decoded_subscription(self, msg_type: Any, topic: str,
                                    callback: Callable[[Any], None], qos: Any) -> Any:
        """Subscribe to `topic` and hand `callback` each message as a fourwia_ros.cdr view.

        The view has the message's attribute names (``msg.header.stamp``, ``msg.velocity``), so
        a callback written for the typed message reads it unchanged; it costs a fraction of
        rclpy's conversion to message objects (see fourwia_ros.cdr, scripts/bench.py).
        Bytes that do not decode are refused input of kind 'malformed' (counted, logged once
        per episode); the callback is not called. `FOURWIA_WIRE=rclpy` subscribes typed
        instead (same callback), for comparison.
        """
        if not self._wire_cdr:
            return self.create_subscription(msg_type, topic, callback, qos)
        decode = cdr.codec_for(msg_type).decode

        def on_bytes(data: bytes) -> None:
            try:
                msg = decode(data)
            except cdr.CdrError as err:
                self.input_error('malformed', f'{topic}: {err}')
                return
            callback(msg)
        return self.create_subscription(msg_type, topic, on_bytes, qos, raw=True)

    def report_counts(self) -> None:
        """Print the per-topic publish counts as one JSON line on stdout."""
        print(f'{COUNTS_MARKER} {json.dumps({"node": self.get_name(), **self.published})}',
              flush=True)

    # ------------------------------------------------------------ bad input, once per episode
    EPISODE_QUIET_S = 1.0
    """A bad-input episode of one kind ends once inputs are good and that kind has not been seen
    for this long (wall, s): bad messages interleaved with good ones are one episode, not one
    log line each."""

    def input_error(self, kind: str, detail: str) -> None:
        """Count a refused input; log it once per episode (see :attr:`EPISODE_QUIET_S`)."""
        self.input_errors[kind] = self.input_errors.get(kind, 0) + 1
        self._last_error_s[kind] = time.monotonic()
        if not self._episodes.get(kind):
            self._episodes[kind] = True
            self.get_logger().warning(f'refused input ({kind}): {detail}; further ones counted '
                                      'silently until inputs are good again')

    def log_event(self, key: str, text: str, level: str = 'warning',
                  period_s: float = 5.0) -> None:
        """Log a recurring event (safe command entered, data stale) at most once per period_s
        (wall); the times it happened in between are counted and named in the next line."""
        now = time.monotonic()
        last, skipped = self._event_log.get(key, (-math.inf, 0))
        if now - last < period_s:
            self._event_log[key] = (last, skipped + 1)
            return
        self._event_log[key] = (now, 0)
        if skipped:
            text += f' ({skipped} more times in the last {now - last:.0f} s)'
        # One call site per severity: rclpy refuses a severity change at the same call site.
        if level == 'info':
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def input_ok(self) -> None:
        """A good input: end the open bad-input episodes that have been quiet (logged once)."""
        if not self._episodes:
            return
        now = time.monotonic()
        ended = [k for k, v in self._episodes.items()
                 if v and now - self._last_error_s.get(k, 0.0) >= self.EPISODE_QUIET_S]
        if ended:
            self.get_logger().info(f'inputs good again after: {", ".join(ended)} '
                                   f'(refused so far: {self.input_errors})')
            for k in ended:
                del self._episodes[k]


def diagnostic_status(name: str, level: int, message: str, hardware_id: str = '',
                      values: dict[str, Any] | None = None) -> DiagnosticStatus:
    """A DiagnosticStatus with key-values formatted as text."""
    status = DiagnosticStatus(level=bytes([level]) if isinstance(level, int) else level,
                              name=name, message=message, hardware_id=hardware_id)
    for key, value in (values or {}).items():
        if isinstance(value, float):
            text = f'{value:.6g}'
        else:
            text = str(value)
        status.values.append(KeyValue(key=key, value=text))
    return status


def diagnostic_array(stamp: Any, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = statuses
    return msg
