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
  CPU time, default) or 'wall';
* ``autostart``: true (default): the node configures and activates itself as it is created,
  for ``ros2 run`` without a lifecycle manager (a refused parameter then stops the process with
  one ``[fatal]`` line, exit code 2); false: it waits, unconfigured, for a manager
  (fourwia_bringup.lifecycle_manager, or ``ros2 lifecycle set``).

Managed nodes (rclpy lifecycle, the standard ``~/change_state``, ``~/get_state`` services).
The base runs the state machine; a node fills in its hooks:

* :meth:`FourwiaNode.configure` (configure): declare, read and check the parameters, create
  publishers, subscriptions, timers and services. A refused value raises ParameterError: the
  transition returns FAILURE, the node stays unconfigured, everything it had created is
  released, and the reason is logged and kept in :attr:`FourwiaNode.last_error`;
* :meth:`FourwiaNode.activate` / :meth:`FourwiaNode.deactivate`: start / stop publishing and
  commanding (:attr:`FourwiaNode.lifecycle_active` is what callbacks test); a node that
  commands torque ramps it to zero on deactivation before it falls silent;
* :meth:`FourwiaNode.release` (cleanup, shutdown, error, destroy): non-ROS resources (a CAN
  bus). The base destroys every publisher, subscription, timer, service and client that
  configure created and removes its parameter callbacks; parameters stay declared, with their
  values, for the next configure.

In every state the node publishes its lifecycle status on ``/diagnostics`` (name
``fourwia/lifecycle/<node>``, at 1 Hz and at once after each transition: ``state``,
``last_transition``, ``last_result``, ``last_error``, ``transitions``), so a manager sees it
is alive and can read why a transition failed. A transition the state machine does not allow
from the current state is answered ``success = false`` (the node stays up). A node that
reaches ``finalized`` ends its process (fourwia_ros.run.run_node).
"""

from __future__ import annotations

from dataclasses import fields, replace
import json
import math
import time
import traceback
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from fourwia_model.params import load_vehicle_params
from fourwia_ros import cdr
from fourwia_ros.diagnostics import diagnostic_array, diagnostic_status
from fourwia_ros.gate import InvalidInputError, check_stamp
from fourwia_ros.messages import Decoded
from fourwia_ros.params import (
    ParameterError,
    Rule,
    make_descriptor,
    make_rule,
    refuse_fixed,
    start_value,
)
from fourwia_ros.qos import DIAGNOSTICS_QOS
from fourwia_ros.take import subscribe_take_all

COUNTS_MARKER = 'FOURWIA_PUBLISHED'
"""Prefix of the stdout line in which each node reports its per-topic publish counts at exit."""

EXECUTORS = ('single', 'events')
DEFAULT_EXECUTOR = 'events'
"""What the nodes spin on unless their ``executor`` parameter says otherwise (scripts/bench.py
measures both; see :func:`fourwia_ros.run.make_executor` for why 'events')."""
WIRES = ('cdr', 'rclpy')
PROFILE_CLOCKS = ('cpu', 'wall')
LIFECYCLE_STATUS_PERIOD_S = 1.0
"""How often (wall) every node publishes its lifecycle status on /diagnostics, in every state."""

# goal state of each transition (label as in lifecycle_msgs/Transition) by its result
_GOAL = {'configure': ('inactive', 'unconfigured'), 'activate': ('active', 'inactive'),
         'deactivate': ('inactive', 'active'), 'cleanup': ('unconfigured', 'inactive'),
         'shutdown': ('finalized', 'finalized')}


class FourwiaNode(LifecycleNode):
    """Node base: a managed (lifecycle) node with typed parameters with descriptors and checks,
    counted publishing, diagnostics.

    Subclasses create nothing in ``__init__`` (it only names the node): they declare their
    parameters with :meth:`param` (which records a check) and create their ROS interfaces in
    :meth:`configure`; values refused by a check fail the configure transition
    (ParameterError; with ``autostart`` the process stops at start) and are refused at run time
    through the parameter callback with the reason returned to the caller.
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
        # the rcl clock behind get_clock() (its ROS-time override follows use_sim_time): now_ns
        self._clock_handle = self.get_clock().handle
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
        self.autostart = self.param('autostart', True, 'configure and activate at once (ros2 '
                                    'run without a lifecycle manager); false: wait unconfigured '
                                    'for a manager', read_only=True)
        self._init_lifecycle()
        if self.autostart:
            self.start_unmanaged()

    # ------------------------------------------------------------ lifecycle
    lifecycle_active = False
    """True while the node is active: what its callbacks test before publishing or commanding."""
    last_error = ''
    """Why the last transition failed ('' after a successful one); also on /diagnostics."""
    _configuring = False
    _configured = False
    _may_finalize = False          # a shutdown or error transition has begun (see finalized)

    def configure(self) -> None:
        """Hook of the configure transition: declare, read and check parameters, create the
        node's publishers, subscriptions, timers and services.

        :raises ParameterError: a refused value (the node stays unconfigured, with the reason).
        """

    def activate(self) -> None:
        """Hook of the activate transition: start publishing / commanding."""

    def deactivate(self) -> None:
        """Hook of the deactivate transition (and of shutdown from active): stop commanding;
        a node that commands torque ramps it to zero first (the ramp may run on after the
        transition, on the samples that follow), then falls silent."""

    def release(self) -> None:
        """Hook of cleanup, shutdown and error: free what configure took besides ROS entities
        (the base destroys those)."""

    def _init_lifecycle(self) -> None:
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.lifecycle_label = 'unconfigured'
        self._last = ('', '')              # (transition, result)
        self._transitions = 0
        self._configure_callbacks: list = []
        self._transition_exc: BaseException | None = None
        self.create_timer(LIFECYCLE_STATUS_PERIOD_S, self.publish_lifecycle_status,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._base_entities = self._entities()
        change_state = self._service_change_state.callback

        def on_change_state(request, response):
            # rclpy raises out of the service callback (and so out of the executor) on a
            # transition the state machine has not registered for the current state
            try:
                return change_state(request, response)
            except Exception as err:  # noqa: BLE001  (rclpy's RCLError)
                label = request.transition.label or str(request.transition.id)
                self._finish(label, 'refused', f'transition {label} is not possible from '
                             f'{self.lifecycle_label}: {" ".join(str(err).split()[:8])}')
                response.success = False
                return response
        self._service_change_state.callback = on_change_state

    def _entities(self) -> dict[str, set]:
        return {'publisher': set(self.publishers), 'subscription': set(self.subscriptions),
                'timer': set(self.timers), 'service': set(self.services),
                'client': set(self.clients)}

    def start_unmanaged(self) -> None:
        """Configure and activate now (``autostart``).

        :raises ParameterError: configure refused a parameter (the reason).
        """
        for trigger in (self.trigger_configure, self.trigger_activate):
            result = trigger()
            exc, self._transition_exc = self._transition_exc, None
            if exc is not None:
                raise exc
            if result != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(self.last_error or f'{trigger.__name__} failed')

    def add_on_set_parameters_callback(self, callback: Callable) -> None:
        """As rclpy's; a callback added by :meth:`configure` is removed again on cleanup."""
        if self._configuring:
            self._configure_callbacks.append(callback)
        super().add_on_set_parameters_callback(callback)

    def _run_hook(self, transition: str, hook: Callable[[], None]) -> TransitionCallbackReturn:
        try:
            hook()
        except ParameterError as err:
            self._finish(transition, 'failure', str(err))
            return TransitionCallbackReturn.FAILURE
        except Exception as err:  # noqa: BLE001  (kept, logged, re-raised by autostart)
            self._transition_exc = err
            if not self.autostart:
                self.get_logger().error(traceback.format_exc())
            self._finish(transition, 'error', f'{type(err).__name__}: {err}')
            return TransitionCallbackReturn.ERROR
        self._finish(transition, 'success', '')
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._configuring = True
        try:
            result = self._run_hook('configure', self.configure)
        finally:
            self._configuring = False
        self._configured = True
        if result != TransitionCallbackReturn.SUCCESS:
            self._release()
        return result

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.lifecycle_active = True
        result = self._run_hook('activate', self.activate)
        if result != TransitionCallbackReturn.SUCCESS:
            self.lifecycle_active = False
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.lifecycle_active = False
        return self._run_hook('deactivate', self.deactivate)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run_hook('cleanup', self._release)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._may_finalize = True
        def shutdown() -> None:
            if self.lifecycle_active:
                self.lifecycle_active = False
                self.deactivate()
            self._release()
        return self._run_hook('shutdown', shutdown)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._may_finalize = True
        self.lifecycle_active = False
        try:
            self._release()
        except Exception as err:  # noqa: BLE001
            self.get_logger().error(f'release after an error failed: {err}')
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        """Release what configure made: the node's own resources, then its ROS entities and
        parameter callbacks (those of the base stay)."""
        if not self._configured:
            return
        self._configured = False
        try:
            self.release()
        finally:
            destroy = {'publisher': self.destroy_publisher,
                       'subscription': self.destroy_subscription,
                       'timer': self.destroy_timer, 'service': self.destroy_service,
                       'client': self.destroy_client}
            for kind, now in self._entities().items():
                for entity in now - self._base_entities[kind]:
                    destroy[kind](entity)
            for callback in self._configure_callbacks:
                self.remove_on_set_parameters_callback(callback)
            self._configure_callbacks = []
            self._topic_names.clear()

    def _finish(self, transition: str, result: str, reason: str) -> None:
        """Record a transition's result, log a failure with its reason, publish the status."""
        self._transitions += 1
        self._last = (transition, result)
        self.last_error = reason
        if transition in _GOAL and result in ('success', 'failure'):
            self.lifecycle_label = _GOAL[transition][result != 'success']
        elif result == 'error':
            self.lifecycle_label = 'unconfigured'
        if reason:
            self.get_logger().error(f'{transition} {result}: {reason}')
        else:
            self.get_logger().info(f'{transition}: {self.lifecycle_label}')
        self.publish_lifecycle_status()

    @property
    def finalized(self) -> bool:
        """The node reached the finalized state (its process should end). The process loop
        asks after every callback: the state machine is read only once a shutdown or error
        transition has begun (only those lead there)."""
        return self._may_finalize and self._state_machine.current_state[1] == 'finalized'

    def publish_lifecycle_status(self) -> None:
        """The node's lifecycle status on /diagnostics (every state; see the module doc)."""
        transition, result = self._last
        level = DiagnosticStatus.ERROR if self.last_error else DiagnosticStatus.OK
        message = (f'{self.lifecycle_label}: {transition} {result}: {self.last_error}'
                   if self.last_error else self.lifecycle_label)
        status = diagnostic_status(
            f'fourwia/lifecycle{self.get_fully_qualified_name()}', level, message,
            self.get_name(),
            {'state': self.lifecycle_label, 'last_transition': transition,
             'last_result': result, 'last_error': self.last_error,
             'transitions': self._transitions})
        self.publish(self.pub_diag, diagnostic_array(self.get_clock().now().to_msg(), [status]))

    def destroy_node(self) -> None:
        self.lifecycle_active = False
        self._release()
        super().destroy_node()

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
        if self.has_parameter(name):       # declared by an earlier configure: its value now
            return start_value(name, default, self.get_parameter(name).value, rule)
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

    # ------------------------------------------------------------ clock
    def now_ns(self) -> int:
        """The node's clock now in integer nanoseconds: ``get_clock().now().nanoseconds`` (the
        newest /clock with use_sim_time, else the system clock), read from the same rcl clock
        without building rclpy Time objects (0.5 us a call against 2-4 us here; the nodes read
        the clock several times per message)."""
        return self._clock_handle.get_now().nanoseconds

    @property
    def wire_cdr(self) -> bool:
        """The ``wire`` parameter is 'cdr': publish bytes (fourwia_ros.messages.WireEncoder)."""
        return self._wire_cdr

    # ------------------------------------------------------------ publishing
    def publish(self, publisher: Any, msg: Any) -> None:
        """Publish and count per topic (the counts are reported at exit).

        The message is serialized here with fourwia_ros.cdr and published as bytes (the same
        CDR rclpy would send; it costs less than rclpy's conversion) unless the ``wire``
        parameter is 'rclpy'. Bytes go straight to rclpy's raw publish (not through
        ``Publisher.publish``'s type checks: this process has one executor thread, which is
        the one that would destroy the publisher).

        :param msg: the message, a view from :meth:`new_message`, or serialized bytes
        """
        if self._wire_cdr and not isinstance(msg, bytes):
            msg = cdr.try_encode(msg) or msg
        if type(msg) is bytes:
            publisher.handle.publish_raw(msg)
        else:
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
                                    callback: Callable[[Any], None], qos: Any,
                                    reader: Any = None) -> Any:
        """Subscribe to `topic` and hand `callback` each message as a fourwia_ros.cdr view.

        The view has the message's attribute names (``msg.header.stamp``, ``msg.velocity``), so
        a callback written for the typed message reads it unchanged; it costs a fraction of
        rclpy's conversion to message objects (see fourwia_ros.cdr, scripts/bench.py).
        Bytes that do not decode are refused input of kind 'malformed' (counted, logged once
        per episode); the callback is not called. Each callback also takes every further
        message the reader holds (:mod:`fourwia_ros.take`): a node never falls behind its
        input when the events executor under-counts. With ``wire`` 'rclpy' the subscription is
        typed instead (same callback), for comparison.

        :param reader: a fourwia_ros.messages.FastReader: a message it reads and checks
            reaches `callback` as its ``Decoded`` (stamp and value, already checked); every
            other message as the view, which the reader then learns the layout of
        """
        if not self._wire_cdr:
            return subscribe_take_all(self, msg_type, topic, callback, qos)
        decode = cdr.codec_for(msg_type).decode
        fast = reader.read if reader is not None else None
        learn = reader.learn if reader is not None else None

        def on_bytes(data: bytes) -> None:
            if fast is not None:
                done = fast(data)
                if done is not None:
                    callback(done)
                    return
            try:
                msg = decode(data)
            except cdr.CdrError as err:
                self.input_error('malformed', f'{topic}: {err}')
                return
            if learn is not None:
                learn(msg)
            callback(msg)
        return subscribe_take_all(self, msg_type, topic, on_bytes, qos, raw=True)

    def admit_part(self, part: str, t_ns: int, msg: Any, decode: Callable[[Any], Any],
                   gate: Any, lockstep: bool) -> tuple[Any, bool] | None:
        """One part of a sample (its stamp already checked, :meth:`input_stamp`) through the
        rest of the gate in the one verdict order: its content first, then its stamp's order
        (``gate.check_stamp``), so a message both malformed and late is counted once, as
        malformed, however the timing falls.

        :param msg: a fast-path :class:`fourwia_ros.messages.Decoded` (content already
            checked) or a message view
        :param decode: the view's decoder (raises InvalidInputError)
        :param gate: the node's fourwia_ros.gate.SampleGate
        :param lockstep: in lockstep a malformed part at the node's current stamp still
            completes its sample, as invalid
        :return: (value, True); (msg, False) for that lockstep case; None when refused
            (counted and logged per episode, :meth:`input_error`)
        """
        try:
            value, valid = (msg.value if type(msg) is Decoded else decode(msg)), True
        except InvalidInputError as err:
            self.input_error(err.kind, f'{part} at {t_ns * 1e-9:.3f} s: {err.detail}')
            if not (lockstep and t_ns == self.now_ns()):
                return None
            value, valid = msg, False
        try:
            gate.check_stamp(t_ns, self.now_ns())
        except InvalidInputError as err:
            if valid:
                self.input_error(err.kind, f'{part} at {t_ns * 1e-9:.3f} s: {err.detail}')
            return None
        return value, valid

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
