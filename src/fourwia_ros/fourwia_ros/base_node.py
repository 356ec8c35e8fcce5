"""The node base of every fourwia node: typed parameters, counted publishing on the chosen wire,
decoded subscriptions, the stamp check of each message, refused-input counting and logging.

Only node modules import this file; the algorithm cores never import rclpy. The QoS profiles are
in :mod:`fourwia_ros.qos`, the process main loop in :mod:`fourwia_ros.run`, the input rules in
:mod:`fourwia_ros.gate`.

Parameters every node has (read-only, set at start like any other, e.g.
``--ros-args -p executor:=events``):

* ``executor``: what :func:`fourwia_ros.run.run_node` spins the node on, one of
  :data:`EXECUTORS` (default :data:`DEFAULT_EXECUTOR`);
* ``wire``: 'cdr' (default) publishes and subscribes serialized bytes encoded and decoded by
  :mod:`fourwia_ros.cdr` (the same CDR rclpy sends, at a fraction of rclpy's conversion cost);
  'rclpy' uses rclpy's message objects (for comparison, scripts/bench.py);
* ``profile_dir``: non-empty: cProfile of the spinning node written to
  ``<profile_dir>/<node name>.prof`` at exit; ``profile_clock``: 'cpu' (the spinning thread's
  CPU time, default) or 'wall'.
"""

from __future__ import annotations

from dataclasses import fields, replace
import json
import math
import time
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

from fourwia_model.params import load_vehicle_params
from fourwia_ros import cdr
from fourwia_ros.gate import InvalidInputError, check_stamp
from fourwia_ros.params import (
    ParameterError,
    Rule,
    make_descriptor,
    make_rule,
    refuse_fixed,
    start_value,
)

COUNTS_MARKER = 'FOURWIA_PUBLISHED'
"""Prefix of the stdout line in which each node reports its per-topic publish counts at exit."""

EXECUTORS = ('single', 'events')
DEFAULT_EXECUTOR = 'events'
"""What the nodes spin on unless their ``executor`` parameter says otherwise (scripts/bench.py
measures both; see :func:`fourwia_ros.run.make_executor` for why 'events')."""
WIRES = ('cdr', 'rclpy')
PROFILE_CLOCKS = ('cpu', 'wall')


class FourwiaNode(Node):
    """Node base: typed parameters with descriptors and checks, counted publishing, diagnostics.

    Subclasses declare parameters with :meth:`param`, which records a check; values refused by a
    check stop the node at start (ParameterError) and are refused at run time through the
    parameter callback with the reason returned to the caller.
    """

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self._checks: dict[str, Rule] = {}
        self._read_only: set[str] = set()
        self.published: dict[str, int] = {}
        self._topic_names: dict[Any, str] = {}
        self._episodes: dict[str, bool] = {}
        self.input_errors: dict[str, int] = {}
        self._refused: str | None = None      # reason of the last refused parameter value
        self._last_error_s: dict[str, float] = {}
        self._event_log: dict[str, tuple[float, int]] = {}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.param('executor', DEFAULT_EXECUTOR, 'executor the node spins on: single '
                   '(SingleThreadedExecutor) or events (EventsExecutor)', choices=EXECUTORS,
                   read_only=True)
        self._wire_cdr = self.param('wire', 'cdr', 'wire format: cdr (bytes by fourwia_ros.cdr) '
                                    "or rclpy (rclpy's message objects)", choices=WIRES,
                                    read_only=True) == 'cdr'
        self.param('profile_dir', '', 'folder for a cProfile of the spinning node '
                   '(<node name>.prof at exit); empty: not profiled', read_only=True)
        self.param('profile_clock', 'cpu', "profile_dir's clock: cpu (the spinning thread's CPU "
                   'time) or wall', choices=PROFILE_CLOCKS, read_only=True)

    # ------------------------------------------------------------ parameters
    def param(self, name: str, default: Any, description: str, *,
              lo: float | None = None, hi: float | None = None,
              choices: Sequence[str] | None = None,
              check: Rule | None = None,
              read_only: bool = False) -> Any:
        """Declare a parameter with a descriptor (unit in `description`) and return its value.

        :param lo: inclusive lower bound (numbers).
        :param hi: inclusive upper bound (numbers).
        :param choices: allowed strings.
        :param check: extra rule: returns a reason string to refuse, None to accept.
        :param read_only: may not change after start (structure-defining parameters).
        :raises ParameterError: the start value is refused.
        """
        desc = make_descriptor(default, description, lo=lo, hi=hi, choices=choices,
                               read_only=read_only)
        rule = make_rule(name, default, lo=lo, hi=hi, choices=choices, check=check)
        self._checks[name] = rule
        if read_only:
            self._read_only.add(name)
        try:
            self._refused = None
            value = self.declare_parameter(name, default, desc).value
        except InvalidParameterValueException as err:
            reason = self._refused or str(err)
            raise ParameterError(reason if reason.startswith(name) else f'{name}: {reason}') \
                from None
        except InvalidParameterTypeException as err:
            raise ParameterError(f'{name}: {err}') from None
        return start_value(name, default, value, rule)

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

    def vehicle_params(self) -> Any:
        """Declare ``vehicle.<field>`` (read-only; defaults from config/vehicle.yaml) and
        return the validated VehicleParams (the nominal model of this node). The nominal motor
        gain is ``vehicle.k0``, the same parameter in every node.

        :raises ParameterError: a value VehicleParams refuses (e.g. a negative mass), with why.
        """
        base = load_vehicle_params()
        values = {}
        for f in fields(base):
            default = getattr(base, f.name)
            values[f.name] = self.param(f'vehicle.{f.name}', default,
                                        f'vehicle parameter {f.name} (SI, see '
                                        'fourwia_model config/vehicle.yaml)', read_only=True)
        try:
            params = replace(base, **values)
        except (TypeError, ValueError) as err:
            raise ParameterError(str(err)) from None
        return params

    def refuse_fixed_config(self, params: list, keys: Any, validate: Callable[[dict], Any],
                            why: str) -> SetParametersResult:
        """Parameter callback body for configuration that is fixed while running
        (:func:`fourwia_ros.params.refuse_fixed` against ``self.values``, the start values)."""
        return refuse_fixed(params, self.values, keys, validate, why)

    # ------------------------------------------------------------ publishing
    def publish(self, publisher: Any, msg: Any) -> None:
        """Publish and count per topic (the counts are reported at exit).

        The message is serialized here with fourwia_ros.cdr and published as bytes (the same
        CDR rclpy would send; it costs less than rclpy's conversion) unless the ``wire``
        parameter is 'rclpy'.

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
        generated message with ``wire`` 'rclpy'. Fixed arrays and sequences are set whole
        (``msg.k = [...]``), not item by item."""
        if self._wire_cdr:
            return cdr.codec_for(msg_type).new()
        return msg_type()

    def report_counts(self) -> None:
        """Print the per-topic publish counts as one JSON line on stdout."""
        print(f'{COUNTS_MARKER} {json.dumps({"node": self.get_name(), **self.published})}',
              flush=True)

    # ------------------------------------------------------------ inputs
    def create_decoded_subscription(self, msg_type: Any, topic: str,
                                    callback: Callable[[Any], None], qos: Any) -> Any:
        """Subscribe to `topic` and hand `callback` each message as a fourwia_ros.cdr view.

        The view has the message's attribute names (``msg.header.stamp``, ``msg.velocity``), so
        a callback written for the typed message reads it unchanged; it costs a fraction of
        rclpy's conversion to message objects (see fourwia_ros.cdr, scripts/bench.py).
        Bytes that do not decode are refused input of kind 'malformed' (counted, logged once
        per episode); the callback is not called. With ``wire`` 'rclpy' the subscription is
        typed instead (same callback), for comparison.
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

    def input_stamp(self, where: str, msg: Any) -> int | None:
        """The header stamp of an arriving message in integer nanoseconds, or None when it is
        malformed (refused input of kind 'bad_stamp', see :func:`fourwia_ros.gate.check_stamp`).

        The one stamp check of a message: a callback calls it first, before reading anything
        else; the decoders of fourwia_ros.messages do not check stamps again.

        :param where: what the message is (topic or part name), for the log line.
        """
        try:
            return check_stamp(msg.header.stamp)
        except InvalidInputError as err:
            self.input_error(err.kind, f'{where}: {err.detail}')
            return None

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
