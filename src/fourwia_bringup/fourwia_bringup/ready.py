"""Readiness of a ROS graph: wait until expected publishers and subscribers have matched;
bring the fourwia graph's managed nodes up in order."""

from __future__ import annotations

import time
from typing import Callable, Mapping

import rclpy
from rclpy.node import Node

from fourwia_bringup.lifecycle_manager import LifecycleManager


def spin_once(node: Node, timeout_s: float) -> None:
    """Spin `node` once on its own executor when it has one, else on the global executor."""
    executor = node.executor
    if executor is None:
        rclpy.spin_once(node, timeout_sec=timeout_s)
    else:
        executor.spin_once(timeout_sec=timeout_s)


def endpoint_counts(node: Node, topic: str) -> tuple[int, int]:
    """Return (publishers, subscribers) the graph shows on a topic."""
    return node.count_publishers(topic), node.count_subscribers(topic)


def wait_for_endpoints(node: Node, expected: Mapping[str, tuple[int, int]], timeout_s: float,
                       check: Callable[[], None] | None = None,
                       poll_s: float = 0.05) -> dict[str, tuple[int, int]]:
    """Spin `node` until every topic shows at least the expected (publishers, subscribers).

    :param node: a node whose graph cache is used (spun while waiting).
    :param expected: topic -> (minimum publishers, minimum subscribers).
    :param timeout_s: give up after this many seconds.
    :param check: called each poll; raise from it to abort (e.g. a node process died).
    :return: the counts seen last.
    :raises TimeoutError: naming each topic still short of its endpoints.
    """
    deadline = time.monotonic() + timeout_s
    counts: dict[str, tuple[int, int]] = {}
    while True:
        counts = {t: endpoint_counts(node, t) for t in expected}
        missing = {t: (counts[t], want) for t, want in expected.items()
                   if counts[t][0] < want[0] or counts[t][1] < want[1]}
        if not missing:
            return counts
        if check is not None:
            check()
        if time.monotonic() > deadline:
            text = ', '.join(f'{t}: have {have[0]} pub/{have[1]} sub, want {want[0]}/{want[1]}'
                             for t, (have, want) in missing.items())
            raise TimeoutError(f'graph not ready after {timeout_s:.0f} s: {text}')
        spin_once(node, poll_s)


def wait_for_matched(node: Node, subscriptions: Mapping[str, object], timeout_s: float,
                     check: Callable[[], None] | None = None, poll_s: float = 0.05) -> None:
    """Spin `node` until each of its own subscriptions has matched at least one publisher.

    The graph counts of wait_for_endpoints show endpoints this process has *discovered*; a
    reliable volatile reader only gets what is published after its writer has *matched* it,
    which this checks (rcl's matched-publisher count of each subscription).

    :param subscriptions: topic -> rclpy Subscription of `node`
    :raises TimeoutError: naming each subscription with no matched publisher
    """
    deadline = time.monotonic() + timeout_s
    while True:
        missing = [t for t, sub in subscriptions.items() if sub.get_publisher_count() < 1]
        if not missing:
            return
        if check is not None:
            check()
        if time.monotonic() > deadline:
            raise TimeoutError(f'no matched publisher after {timeout_s:.0f} s on: '
                               + ', '.join(missing))
        spin_once(node, poll_s)


MANAGED_ORDER = {
    'sim': ('diagnosis_node', 'controller_node', 'plant_node'),
    'can': ('can_bridge_node', 'diagnosis_node', 'controller_node', 'can_vehicle'),
}
"""The graph's managed nodes in bring-up order, per ``--vehicle``: the vehicle side (the CAN
bridge), diagnosis, controller, and last the simulated vehicle, whose activation starts the
run (fourwia_bringup.lifecycle_manager)."""


MATCH_SETTLE_S = 0.5
"""Realtime runs wait this long after the graph shows every endpoint before the plant starts.

DDS matches the two ends of a writer/reader pair separately: a writer that has matched a reader
sends it data that the reader drops while it has not matched the writer yet, and the reliable
protocol repairs it only once the reader side matches. Measured with the transport floor
(scripts/benchmarks/floor.py, split, started as soon as the plant's writers saw their readers):
the first 37 commands arrived 168-187 ms late, all at once, which the controller of the graph
refuses as stale (the 346 ms old sample of issue 15). No endpoint count shows the other half of
a match, so the start waits; the same runs settled 0.5 s showed no such burst."""


def let_matches_settle(spin: Callable[[float], None], check: Callable[[], None],
                       seconds: float = MATCH_SETTLE_S) -> None:
    """Spin for ``seconds`` (see :data:`MATCH_SETTLE_S`), checking the graph is alive."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        spin(0.02)
        check()


def bring_up(node: Node, spin: Callable[[float], None], check: Callable[[], None],
             vehicle: str = 'sim', between: Callable[[], None] | None = None,
             say: Callable[[str], None] | None = None) -> LifecycleManager:
    """Configure, then activate the graph's managed nodes in order (the run starts with the
    simulated vehicle's activation); ``between`` runs after every node is configured (their
    publishers and subscriptions exist from then on: wait for the endpoints there).

    :param node: the node the manager's clients live on (spun by ``spin``)
    :param check: called while waiting; raises when the graph died
    :return: the manager (watch the graph with it, take it down with it)
    :raises LifecycleError: a node refused a transition, with its reason
    """
    manager = LifecycleManager(node, MANAGED_ORDER[vehicle], spin, check, say)
    manager.bring_up(between)
    return manager
