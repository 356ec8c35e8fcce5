"""How a fourwia node process runs: rclpy.init, the node, its executor, the profiler, spin, a
clean shutdown (the Jazzy ``main()`` shape every node's entry point calls).

The executor and the profiler are chosen by the node's own parameters (``executor``,
``profile_dir``, ``profile_clock``, declared for every node by
:class:`fourwia_ros.base_node.FourwiaNode`), so ``ros2 run ... --ros-args -p executor:=events``
and a launch file set them like any other parameter.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from fourwia_ros.base_node import EXECUTORS, FourwiaNode
from fourwia_ros.params import ParameterError


def make_executor(kind: str, context: Any = None) -> Any:
    """The executor a node spins on: 'single' or 'events' (see :data:`EXECUTORS`).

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

    :raises ParameterError: an unknown kind.
    """
    if kind not in EXECUTORS:
        raise ParameterError(f'executor = {kind!r} is not one of {list(EXECUTORS)}')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def start_profiler(clock: str) -> Any:
    """cProfile of the spinning thread (started after set-up: imports and parameters are not
    profiled). ``clock`` 'cpu' counts the thread's CPU time, 'wall' wall time."""
    import cProfile

    profiler = cProfile.Profile(time.perf_counter if clock == 'wall' else time.thread_time)
    profiler.enable()
    return profiler


def stop_profiler(profiler: Any, folder: str, name: str) -> None:
    """Write the profile to <folder>/<node name>.prof (pstats format)."""
    profiler.disable()
    os.makedirs(folder, exist_ok=True)
    profiler.dump_stats(os.path.join(folder, f'{name}.prof'))


def flush_publishers(node: Any, timeout_s: float = 1.0) -> None:
    """Before a node goes away, let its reliable publishers get their last messages
    acknowledged (bounded by timeout_s in all): a sample still in the writer's queue when the
    process exits is lost to every reader (seen: the last two /clock messages of a run missing
    from its bag).

    :param node: the node whose publishers to flush
    :param timeout_s: longest total wait, s
    """
    deadline = time.monotonic() + timeout_s
    for pub in list(node.publishers):
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        try:
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        except Exception:  # noqa: BLE001  (a best-effort publisher or one already destroyed)
            continue


def run_node(make_node: Callable[[], FourwiaNode], args: Sequence[str] | None = None) -> int:
    """Create a node, spin it until SIGINT/SIGTERM or until it is finalized (lifecycle
    ``shutdown``), and shut down cleanly.

    The node is created first (with ``autostart`` it configures and activates itself then);
    its ``executor`` parameter then picks the executor, and a non-empty ``profile_dir``
    profiles the spinning (see :func:`start_profiler`).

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
    executor = None
    profiler = None
    profile_dir = ''
    code = 0
    try:
        node = make_node()
        executor = make_executor(node.get_parameter('executor').value)
        executor.add_node(node)
        profile_dir = node.get_parameter('profile_dir').value
        if profile_dir:
            profiler = start_profiler(node.get_parameter('profile_clock').value)
        # spin_once in a loop, not spin(): the EventsExecutor's spin() was seen here to never
        # fire timers; spin_once serves both executors the same way.
        while rclpy.ok() and not stop.is_set() and not node.finalized:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as err:
        print(f'[fatal] invalid parameter: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if profiler is not None:
            stop_profiler(profiler, profile_dir, node.get_name())
        if node is not None:
            node.report_counts()
            flush_publishers(node)
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
    return code
