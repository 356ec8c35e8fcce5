"""How a fourwia node process runs: rclpy.init, the node, its executor, the profiler, spin, a
clean shutdown (the Jazzy ``main()`` shape every node's entry point calls).

The executor and the profiler are chosen by the node's own parameters (``executor``,
``profile_dir``, ``profile_clock``, declared for every node by
:class:`fourwia_ros.base_node.FourwiaNode`), so ``ros2 run ... --ros-args -p executor:=events``
and a launch file set them like any other parameter.
"""

from __future__ import annotations

import json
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
from fourwia_ros.dds import use_fourwia_profiles
from fourwia_ros.params import ParameterError
from fourwia_ros.timing import TIMING_MARKER, gc_watch, nan_to_none, settle_gc


def make_executor(kind: str, context: Any = None) -> Any:
    """The executor a node spins on: 'single' or 'events' (see :data:`EXECUTORS`).

    'single' is rclpy's SingleThreadedExecutor, which rebuilds a wait set in Python for every
    callback. 'events' (the default) is rclpy's EventsExecutor (rclpy.experimental): rmw's
    listeners queue events and the executor dispatches them from C++, one callback per event,
    timers from a C++ timer thread (spin_once serves it as it serves 'single'). Measured side
    by side by scripts/bench.py (lockstep 200 Hz, same run): 'events' costs ~40 % less CPU per
    step over the three nodes and the graph runs correspondingly faster, with identical results
    (the nodes pair by stamp, never by arrival order). The graph's consumers (bringup's monitor,
    the recorder) spin on it too, with raw subscriptions and deep reliable queues. Under load
    they had lost the tail of streams on either executor: a sample lost in transport held back
    every newer one until Fast DDS's 3 s repair (fixed by :mod:`fourwia_ros.dds`), and on
    multi-writer topics this executor was told of fewer messages than arrived (fixed by
    :func:`subscribe_take_all`); ``test/test_delivery.py`` counts every message under load.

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


FLUSH_TIMEOUT_S = 5.0
"""Longest wait at exit for the readers to acknowledge a node's last messages (all publishers
together). It ends as soon as everything is acknowledged, so only a stuck or dead reader makes
a shutdown this much longer."""


def flush_publishers(node: Any, timeout_s: float = FLUSH_TIMEOUT_S) -> list[str]:
    """Before a node goes away, let its reliable publishers get their last messages
    acknowledged (bounded by timeout_s in all): a sample still in the writer's queue when the
    process exits is lost to every reader (seen: the last two /clock messages of a run missing
    from its bag; and, under load in CI with a 1 s wait, a recorder that ended 436 ``imu``
    messages short with nothing left in its readers: a sample lost on the way is resent after
    the writer's next heartbeat, and a reader delivers nothing newer from that writer until
    then). Topics still unacknowledged at the deadline are printed on stderr as one line.

    :param node: the node whose publishers to flush
    :param timeout_s: longest total wait, s
    :return: the topics not acknowledged in time
    """
    deadline = time.monotonic() + timeout_s
    late: list[str] = []
    for pub in list(node.publishers):
        left = max(deadline - time.monotonic(), 0.0)
        try:
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                late.append(pub.topic_name)
        except Exception:  # noqa: BLE001  (a best-effort publisher or one already destroyed)
            continue
    if late:
        print(f'[flush] {node.get_name()}: not acknowledged within {timeout_s:g} s: '
              f'{sorted(late)}', file=sys.stderr, flush=True)
    return late


def run_node(make_node: Callable[[], FourwiaNode], args: Sequence[str] | None = None) -> int:
    """Create a node, spin it until SIGINT/SIGTERM or until it is finalized (lifecycle
    ``shutdown``), and shut down cleanly (one node per process: :func:`run_nodes` with one
    factory).

    The node is created first (with ``autostart`` it configures and activates itself then);
    its ``executor`` parameter then picks the executor, and a non-empty ``profile_dir``
    profiles the spinning (see :func:`start_profiler`).

    :param make_node: builds the node (after rclpy.init).
    :param args: command-line arguments (default: sys.argv).
    :return: process exit code: 0 on a clean shutdown, 2 on refused parameters.
    """
    return run_nodes([make_node], args)


def run_nodes(factories: Sequence[Callable[[], Any]], args: Sequence[str] | None = None,
              name: str | None = None) -> int:
    """Create several nodes in this process, spin them on one executor until SIGINT/SIGTERM,
    and shut down cleanly: the rclpy analogue of an rclcpp component container.

    The nodes are created in order (after rclpy.init); the first node's ``executor`` parameter
    picks the executor (every node must name the same one) and a non-empty ``profile_dir``
    profiles the spinning thread (:func:`start_profiler`; the file is named after ``name``, or
    the node when there is one). After set-up the garbage collector is settled
    (:func:`fourwia_ros.timing.settle_gc`). Nothing here knows what the nodes are: whoever
    manages their states (lifecycle transitions) does so through their own services.

    At exit each node prints its publish counts (:data:`fourwia_ros.base_node.COUNTS_MARKER`)
    and, when it keeps them, its deadline figures (:data:`fourwia_ros.timing.TIMING_MARKER`,
    from its ``timing_values()``) with the process's garbage-collector pauses.

    :param factories: each builds one node.
    :param args: command-line arguments (default: sys.argv); ``--ros-args`` apply to every
        node (a ``--params-file`` keyed by node name gives each its own).
    :param name: the process's name for the profile file.
    :return: process exit code: 0 on a clean shutdown, 2 on refused parameters.
    """
    # SIGINT/SIGTERM only set a flag, checked between callbacks: a signal never lands in the
    # middle of a callback (a command published but not counted, a half-updated estimator).
    use_fourwia_profiles()       # before the first participant: fourwia_ros.dds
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
    gcw = gc_watch()
    nodes: list[Any] = []
    executor = None
    profiler = None
    profile_dir = ''
    code = 0
    try:
        for make in factories:
            nodes.append(make())
        kinds = {n.get_parameter('executor').value for n in nodes}
        if len(kinds) > 1:
            raise ParameterError(f'executor: the nodes of one process must share one, got '
                                 f'{sorted(kinds)}')
        executor = make_executor(kinds.pop())
        for node in nodes:
            executor.add_node(node)
        profile_dir = nodes[0].get_parameter('profile_dir').value
        settle_gc()
        if profile_dir:
            profiler = start_profiler(nodes[0].get_parameter('profile_clock').value)
        # spin_once in a loop, not spin(): the EventsExecutor's spin() was seen here to never
        # fire timers; spin_once serves both executors the same way.
        while rclpy.ok() and not stop.is_set() and not all(n.finalized for n in nodes):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as err:
        print(f'[fatal] invalid parameter: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if profiler is not None:
            stop_profiler(profiler, profile_dir,
                          name or (nodes[0].get_name() if len(nodes) == 1 else 'composed'))
        for node in nodes:
            report_timing(node, gcw)
            node.report_counts()
            flush_publishers(node)
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
    return code


def report_timing(node: Any, gcw: Any) -> None:
    """Print the node's deadline figures and the process's GC pauses as one JSON line."""
    values = getattr(node, 'timing_values', None)
    if values is None:
        return
    try:
        data = {'node': node.get_name(), **values(), **gcw.values()}
    except Exception as err:  # noqa: BLE001  (a report must never hide the shutdown)
        data = {'node': node.get_name(), 'error': repr(err)}
    print(f'{TIMING_MARKER} {json.dumps(nan_to_none(data))}', flush=True)
