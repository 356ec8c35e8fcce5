"""Shared rclpy glue for the fourwia nodes: the Jazzy main() shape, parameters, counters, QoS.

Only node modules import this file; the algorithm cores never import rclpy.

QoS of the graph (one place, so every node agrees):

* ``SENSOR_QOS`` for wheel_states, odom, imu, driver/reference, wheel_torque_cmd, truth/plant,
  controller/status: RELIABLE, VOLATILE, KEEP_LAST 100. The loop is on one host, where
  reliability costs nothing measurable; lockstep must lose nothing, and a recorder must get every
  message published. The publisher's depth is what a slow reliable reader can fall behind before
  it loses samples (0.5 s at 200 Hz); the control nodes never act on a backlog: they pair by
  stamp and drop what is older than the newest complete sample.
* ``RECORD_QOS``: what recorders and monitors subscribe with: as SENSOR_QOS, depth 1000.
* ``DIAGNOSIS_QOS`` for fault_diagnosis: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 100: every
  estimate reaches the controller (which pairs it by stamp: depth 1 would let a newer estimate
  overwrite one not yet delivered), and a late-joining controller gets the newest at once.
* ``LATCHED_QOS`` for plant/done: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 (as nav2 latches poses).
* ``/diagnostics``: RELIABLE, VOLATILE, KEEP_LAST 10 (what the standard aggregators expect).
* ``/clock``: RELIABLE, KEEP_LAST 1 publisher (rclpy's time source subscribes best effort).
"""

from __future__ import annotations

import json
import math
import os
import sys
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

SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
DIAGNOSIS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

COUNTS_MARKER = 'FOURWIA_PUBLISHED'
"""Prefix of the stdout line in which each node reports its per-topic publish counts at exit."""


class ParameterError(ValueError):
    """A parameter value that the node refuses, with the reason."""


EXECUTORS = ('single', 'events')


def make_executor(kind: str | None = None) -> Any:
    """The executor the nodes spin on: `FOURWIA_EXECUTOR` = 'single' (default) or 'events'.

    'single' is rclpy's SingleThreadedExecutor. 'events' is rclpy's EventsExecutor
    (rclpy.experimental), which dispatches in C++ and costs less per callback.
    """
    kind = kind or os.environ.get('FOURWIA_EXECUTOR', 'single')
    if kind not in EXECUTORS:
        raise ParameterError(f'FOURWIA_EXECUTOR={kind!r}: use one of {EXECUTORS}')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create a node, spin it until SIGINT/SIGTERM, and shut down cleanly.

    :param make_node: builds the node (after rclpy.init).
    :param args: command-line arguments (default: sys.argv).
    :return: process exit code: 0 on a clean shutdown, 2 on refused parameters.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    executor = make_executor()
    try:
        node = make_node()
        executor.add_node(node)
        # spin_once in a loop, not spin(): the EventsExecutor's spin() was seen here to never
        # fire timers; spin_once serves both executors the same way.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as err:
        print(f'[fatal] invalid parameter: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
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
        self._episodes: dict[str, bool] = {}
        self.input_errors: dict[str, int] = {}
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
            value = self.declare_parameter(name, default, desc).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as err:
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
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------ publishing
    def publish(self, publisher: Any, msg: Any) -> None:
        """Publish and count per topic (the counts are reported at exit)."""
        publisher.publish(msg)
        topic = publisher.topic_name
        self.published[topic] = self.published.get(topic, 0) + 1

    def report_counts(self) -> None:
        """Print the per-topic publish counts as one JSON line on stdout."""
        print(f'{COUNTS_MARKER} {json.dumps({"node": self.get_name(), **self.published})}',
              flush=True)

    # ------------------------------------------------------------ bad input, once per episode
    def input_error(self, kind: str, detail: str) -> None:
        """Count a refused input; log it once per episode (until :meth:`input_ok`)."""
        self.input_errors[kind] = self.input_errors.get(kind, 0) + 1
        if not self._episodes.get(kind):
            self._episodes[kind] = True
            self.get_logger().warning(f'refused input ({kind}): {detail}; further ones counted '
                                      'silently until inputs are good again')

    def input_ok(self) -> None:
        """Inputs are good again: end every open bad-input episode (and log that once)."""
        if any(self._episodes.values()):
            ended = [k for k, v in self._episodes.items() if v]
            self.get_logger().info(f'inputs good again after: {", ".join(ended)} '
                                   f'(refused so far: {self.input_errors})')
            self._episodes = {}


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
