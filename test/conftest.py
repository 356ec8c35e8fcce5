"""launch_testing-style fixtures with plain pytest (launch_testing is not installable here).

* `domain_id`: a ROS_DOMAIN_ID for this test alone, so parallel runs and tests never meet.
* `probe`: an rclpy node in the test process, in that domain, on its own context and executor
  (spin it with `fourwia_bringup.ready.spin_once`).
* `graph`: a ProcessGraph in that domain; after the test (post-shutdown) every process it
  started must have exited 0, unless the test said it would not with
  `graph.expect_exit(name, code)` (a node it killed, a node refusing bad parameters), and none
  may have left a traceback on stderr.
"""

from __future__ import annotations

import os

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from fourwia_bringup.graph import ProcessGraph, pick_domain_id

_run_base = int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid()))


@pytest.fixture
def domain_id() -> int:
    return pick_domain_id(_run_base)


@pytest.fixture
def probe(domain_id: int):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = Node('test_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        yield node
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


class CheckedGraph(ProcessGraph):
    """ProcessGraph that remembers which non-zero exits a test asked for."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.expected_exit: dict[str, set[int]] = {}

    def expect_exit(self, name: str, *codes: int) -> None:
        self.expected_exit.setdefault(name, set()).update(codes)


@pytest.fixture
def graph(tmp_path, domain_id: int):
    g = CheckedGraph(tmp_path / 'logs', domain_id=domain_id)
    try:
        yield g
    finally:
        codes = g.stop()
    # Post-shutdown checks.
    bad = {n: c for n, c in codes.items() if c != 0 and c not in g.expected_exit.get(n, set())}
    assert not bad, 'processes exited non-zero: ' + ', '.join(
        f'{n}={c}\n{g.processes[n].tail()}' for n, c in bad.items())
    tracebacks = g.tracebacks()   # a process killed or refused on purpose leaves none either
    assert not tracebacks, f'traceback on stderr: {tracebacks}'
