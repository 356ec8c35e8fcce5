"""Lifecycle manager of the fourwia graph: brings managed nodes up in order, down in reverse,
and takes the graph down safely when a node fails.

The nodes are fourwia managed nodes (fourwia_ros.base_node: rclpy lifecycle, started with
``autostart:=false``); the manager talks to them through the standard lifecycle_msgs services
``<node>/change_state`` and ``<node>/get_state`` and reads their lifecycle status on
``/diagnostics`` (``fourwia/lifecycle/<node>``: why a transition failed, and that the node is
alive).

* **Up** (:meth:`LifecycleManager.bring_up`): every node is configured, in the order given,
  before any is activated (a refused parameter anywhere stops the start-up with the node's
  reason and nothing commanding); then activated in the same order. The order of the graph:
  vehicle side (the CAN bridge), diagnosis, controller, and last the simulated vehicle
  (plant_node or can_vehicle), whose activation starts the run.
* **Watch** (:meth:`LifecycleManager.watch`, called periodically): every ``check_period_s``
  each node is asked ``get_state``; a node that does not answer within ``answer_timeout_s``,
  whose lifecycle status on /diagnostics is older than ``diagnostics_timeout_s``, or that is
  no longer in the state the manager brought it to, has failed (bond is not available here).
* **Down** (:meth:`LifecycleManager.take_down`): the nodes in ``stop_first`` (the controller:
  it stops commanding and ramps its torques to zero) are deactivated first, then the others in
  the reverse order of coming up; then all are shut down (finalized: their processes end). A
  node that failed or does not answer is skipped, the rest still go down.

The manager owns no executor: it is given the node it creates its clients on and a
``spin(timeout_s)`` that serves that node (bringup spins its monitor node), so it can live in a
process that does other work. ``main`` is the installed executable::

    ros2 run fourwia_bringup lifecycle_manager --ros-args \\
        -p node_names:=[diagnosis_node,controller_node,plant_node]

(brings the graph up, watches it, takes it down on SIGINT or when a node fails; exit code 0
after a clean take-down, 1 after a failure).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from fourwia_bringup.graph import GraphError
from fourwia_ros.dds import use_fourwia_profiles
from fourwia_ros.qos import DIAGNOSTICS_QOS
from fourwia_ros.take import subscribe_take_all

GET_STATE_RESEND_S = 1.5
"""A get_state without an answer for this long is asked again (until answer_timeout_s)."""

LIFECYCLE_STATUS_PREFIX = 'fourwia/lifecycle'
"""/diagnostics status name of a node's lifecycle status: this + the node's full name."""

# the state each transition leads to when it succeeds
GOAL = {'configure': 'inactive', 'activate': 'active', 'deactivate': 'inactive',
        'cleanup': 'unconfigured', 'shutdown': 'finalized'}


class LifecycleError(GraphError):
    """A transition failed, or a node failed while the graph ran (the reason in the text)."""

    def __init__(self, node: str, text: str) -> None:
        super().__init__(f'{node}: {text}')
        self.node = node


@dataclass
class ManagedNode:
    """What the manager knows of one node."""

    name: str                                  # full name, e.g. /controller_node
    change: Any = None                         # ChangeState client
    get: Any = None                            # GetState client
    expected: str = 'unconfigured'             # the state the manager brought it to
    status: dict[str, str] = field(default_factory=dict)   # its last lifecycle status
    status_wall: float | None = None           # when that came (monotonic s)
    pending: Any = None          # (future, sent at, first sent at) of a get_state poll
    failed: str = ''                           # why it failed ('' while fine)


def full_name(name: str, namespace: str = '/') -> str:
    """A node name resolved like a relative topic: 'plant_node' in /car1 -> /car1/plant_node."""
    if name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


class LifecycleManager:
    """Brings managed nodes up and down through their lifecycle services (module doc).

    :param node: the node the service clients and the /diagnostics reader are created on
    :param node_names: the nodes in bring-up order (relative names resolve in the node's
        namespace)
    :param spin: ``spin(timeout_s)`` serves ``node``'s callbacks once
    :param check: called while waiting; raises to abort (e.g. a node process died)
    :param say: progress lines
    :param stop_first: nodes deactivated first on the way down (those that command torque)
    :param answer_timeout_s: a service call without an answer for this long fails, s
    :param diagnostics_timeout_s: a lifecycle status older than this = the node failed, s
    :param check_period_s: how often :meth:`watch` polls get_state, s
    """

    def __init__(self, node: Node, node_names: Sequence[str], spin: Callable[[float], None],
                 check: Callable[[], None] = lambda: None,
                 say: Callable[[str], None] | None = None,
                 stop_first: Sequence[str] = ('controller_node',),
                 answer_timeout_s: float = 5.0, diagnostics_timeout_s: float = 5.0,
                 check_period_s: float = 1.0) -> None:
        if not node_names:
            raise ValueError('node_names is empty: name the managed nodes in bring-up order')
        ns = node.get_namespace()
        names = [full_name(n, ns) for n in node_names]
        if len(set(names)) != len(names):
            raise ValueError(f'node_names has a node twice: {list(node_names)}')
        self.node = node
        self.spin = spin
        self.check = check
        self.say = say or (lambda text: None)
        self.answer_timeout_s = answer_timeout_s
        self.diagnostics_timeout_s = diagnostics_timeout_s
        self.check_period_s = check_period_s
        self.nodes = {n: ManagedNode(n, node.create_client(ChangeState, f'{n}/change_state'),
                                     node.create_client(GetState, f'{n}/get_state'))
                      for n in names}
        self.order = names
        self.stop_first = [full_name(n, ns) for n in stop_first if full_name(n, ns) in
                           self.nodes]
        self.next_check = 0.0
        self._by_status = {LIFECYCLE_STATUS_PREFIX + n: n for n in names}
        # many writers share /diagnostics: take all per event (fourwia_ros.run.subscribe_take_all)
        self.sub = subscribe_take_all(node, DiagnosticArray, '/diagnostics',
                                      self._on_diagnostics, DIAGNOSTICS_QOS)

    # ------------------------------------------------------------ inputs
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for status in msg.status:
            name = self._by_status.get(status.name)
            if name is not None:
                managed = self.nodes[name]
                managed.status = {kv.key: kv.value for kv in status.values}
                managed.status_wall = now

    def _wait(self, future: Any, what: str, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while not future.done():
            self.spin(0.01)
            self.check()
            if time.monotonic() > deadline:
                raise TimeoutError(f'no answer to {what} within {timeout_s:g} s')
        return future.result()

    # ------------------------------------------------------------ one node
    def wait_for_services(self, timeout_s: float = 30.0) -> None:
        """Until every node's lifecycle services are there.

        :raises LifecycleError: naming the nodes without them after timeout_s
        """
        deadline = time.monotonic() + timeout_s
        while True:
            missing = [n for n, m in self.nodes.items()
                       if not (m.change.service_is_ready() and m.get.service_is_ready())]
            if not missing:
                return
            if time.monotonic() > deadline:
                raise LifecycleError(', '.join(missing), 'no lifecycle services after '
                                     f'{timeout_s:g} s (not started, or not a managed node)')
            self.spin(0.05)
            self.check()

    def get_state(self, name: str) -> str:
        """The node's state label (get_state).

        :raises LifecycleError: no answer within answer_timeout_s
        """
        managed = self.nodes[full_name(name, self.node.get_namespace())]
        # rmw can drop the answer to a client it has just matched (seen once in a loaded test
        # suite): the request is sent again every GET_STATE_RESEND_S within the timeout (a
        # query changes nothing, so asking twice is harmless)
        deadline = time.monotonic() + self.answer_timeout_s
        while True:
            left = deadline - time.monotonic()
            try:
                result = self._wait(managed.get.call_async(GetState.Request()),
                                    f'{managed.name}/get_state',
                                    max(0.05, min(GET_STATE_RESEND_S, left)))
                return result.current_state.label
            except TimeoutError:
                if time.monotonic() >= deadline:
                    raise LifecycleError(managed.name, f'no answer to {managed.name}/get_state '
                                         f'within {self.answer_timeout_s:g} s') from None

    def _state_or_none(self, managed: ManagedNode) -> str | None:
        try:
            return self.get_state(managed.name)
        except LifecycleError:
            return None

    def transition(self, name: str, label: str) -> None:
        """Change the node's state by the transition ``label`` (configure, activate,
        deactivate, cleanup, shutdown).

        :raises LifecycleError: the node refused or failed it (with the reason it gave on
            /diagnostics), or did not answer within answer_timeout_s
        """
        managed = self.nodes[full_name(name, self.node.get_namespace())]
        before = managed.status.get('transitions')
        request = ChangeState.Request(transition=Transition(label=label))
        for attempt in (1, 2):
            try:
                result = self._wait(managed.change.call_async(request),
                                    f'{managed.name}/change_state {label}',
                                    self.answer_timeout_s)
                break
            except TimeoutError as err:
                # rmw can drop the answer to a client it has just matched: ask the state
                state = self._state_or_none(managed)
                if state == GOAL[label]:
                    managed.expected = state
                    self.say(f'{managed.name}: {label} -> {state} (its answer was lost)')
                    return
                if attempt == 2 or state is None:
                    raise LifecycleError(managed.name, str(err)) from None
                self.say(f'{managed.name}: no answer to {label}, state {state}: asking again')
        if result.success:
            managed.expected = GOAL[label]
            self.say(f'{managed.name}: {label} -> {managed.expected}')
            return
        # the reason: the node's lifecycle status sent with the failed transition
        deadline = time.monotonic() + 2.0
        while managed.status.get('transitions') == before and time.monotonic() < deadline:
            self.spin(0.02)
        reason = managed.status.get('last_error') or 'no reason received on /diagnostics'
        state = managed.status.get('state', 'unknown')
        managed.expected = state
        raise LifecycleError(managed.name, f'{label} failed (now {state}): {reason}')

    # ------------------------------------------------------------ the graph
    def bring_up(self, between: Callable[[], None] | None = None) -> None:
        """Configure every node in order, then (after ``between``, e.g. waiting for the
        graph's endpoints to match) activate every node in order.

        :raises LifecycleError: a transition failed (nothing has been activated when a
            configure fails)
        """
        self.wait_for_services()
        for name in self.order:
            self.transition(name, 'configure')
        if between is not None:
            between()
        for name in self.order:
            self.transition(name, 'activate')

    def watch(self) -> None:
        """One look at the graph (cheap; call it often, it polls every check_period_s).

        :raises LifecycleError: a node stopped answering get_state, its lifecycle status on
            /diagnostics went stale, or it left the state the manager put it in
        """
        now = time.monotonic()
        for managed in self.nodes.values():
            if managed.failed:
                continue
            if managed.pending is not None:
                future, sent, first = managed.pending
                if future.done():
                    managed.pending = None
                    label = future.result().current_state.label
                    if label != managed.expected:
                        self._fail(managed, f'is {label}, expected {managed.expected}')
                elif now - first > self.answer_timeout_s:
                    self._fail(managed, f'no answer to get_state for {now - first:.1f} s')
                elif now - sent > GET_STATE_RESEND_S:     # the answer may have been lost
                    managed.pending = (managed.get.call_async(GetState.Request()), now, first)
            if managed.status_wall is not None and \
                    now - managed.status_wall > self.diagnostics_timeout_s:
                age = now - managed.status_wall
                self._fail(managed, f'lifecycle status on /diagnostics {age:.1f} s old')
        if now >= self.next_check:
            self.next_check = now + self.check_period_s
            for managed in self.nodes.values():
                if managed.pending is None and not managed.failed:
                    managed.pending = (managed.get.call_async(GetState.Request()), now, now)

    def mark_failed(self, name: str, why: str) -> None:
        """Say a node has failed (e.g. its process died): take_down leaves it alone."""
        self.nodes[full_name(name, self.node.get_namespace())].failed = why

    def _fail(self, managed: ManagedNode, why: str) -> None:
        managed.failed = why
        raise LifecycleError(managed.name, f'failed: {why}')

    def take_down(self, timeout_s: float | None = None) -> dict[str, str]:
        """Deactivate the ``stop_first`` nodes, then the others in reverse order; then shut
        every node down (finalized). Nodes that failed or do not answer are skipped.

        :param timeout_s: answer timeout per call for this take-down (default:
            answer_timeout_s)
        :return: full name -> what went wrong for the nodes that did not go down cleanly
        """
        saved = self.answer_timeout_s
        if timeout_s is not None:
            self.answer_timeout_s = timeout_s
        problems: dict[str, str] = {}
        rest = [n for n in reversed(self.order) if n not in self.stop_first]
        try:
            for label, names in (('deactivate', self.stop_first + rest),
                                 ('shutdown', self.stop_first + rest)):
                for name in names:
                    managed = self.nodes[name]
                    if managed.failed or name in problems:
                        continue
                    if label == 'deactivate' and managed.expected != 'active':
                        continue
                    if label == 'shutdown' and managed.expected == 'finalized':
                        continue
                    if not managed.change.service_is_ready():
                        problems[name] = 'no change_state service (process gone?)'
                        continue
                    try:
                        self.transition(name, label)
                    except (LifecycleError, GraphError) as err:
                        problems[name] = str(err)
        finally:
            self.answer_timeout_s = saved
        return problems


# ------------------------------------------------------------------ the executable

def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run fourwia_bringup lifecycle_manager --ros-args -p node_names:=[...]``."""
    use_fourwia_profiles()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.set())
    node = Node('lifecycle_manager')
    code = 0
    try:
        names = node.declare_parameter('node_names', ['']).value
        stop_first = node.declare_parameter('stop_first', ['controller_node']).value
        answer = float(node.declare_parameter('answer_timeout_s', 5.0).value)
        stale = float(node.declare_parameter('diagnostics_timeout_s', 5.0).value)
        period = float(node.declare_parameter('check_period_s', 1.0).value)
        names = [n for n in names if n]
        log = node.get_logger()
        try:
            manager = LifecycleManager(
                node, names, lambda t: rclpy.spin_once(node, timeout_sec=t),
                say=log.info, stop_first=[n for n in stop_first if n],
                answer_timeout_s=answer, diagnostics_timeout_s=stale, check_period_s=period)
        except ValueError as err:
            print(f'[fatal] invalid parameter: {err}', file=sys.stderr, flush=True)
            return 2
        try:
            manager.bring_up()
            log.info(f'graph up: {", ".join(manager.order)}')
            while not stop.is_set() and rclpy.ok():
                rclpy.spin_once(node, timeout_sec=0.1)
                manager.watch()
        except (LifecycleError, GraphError) as err:
            log.error(f'{err}: taking the graph down')
            code = 1
        problems = manager.take_down()
        for name, text in problems.items():
            log.warning(f'{name} did not go down cleanly: {text}')
        log.info('graph down' + (f' ({len(problems)} problems)' if problems else ''))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
