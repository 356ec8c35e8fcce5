"""Helpers shared by the benchmark parts: statistics, progress, machine, /proc readings."""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path
import platform
import statistics
import sys
from typing import Any

SCENARIO = 'j-turn'
"""The scenario of every closed-loop and graph figure (its rr fault exercises reconfiguration)."""


def say(text: str) -> None:
    """Progress line on stderr (the table goes to stdout)."""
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
    """p50 / p99 / max / mean (us) and count of durations given in seconds."""
    us = [s * 1e6 for s in seconds]
    return {'p50': pct(us, 50), 'p99': pct(us, 99), 'max': max(us) if us else math.nan,
            'mean': statistics.fmean(us) if us else math.nan, 'n': len(us)}


def stats_ms(values_ms) -> dict[str, float]:
    """p50 / p99 / max / mean of values already in ms."""
    vals = list(values_ms)
    return {'p50': pct(vals, 50), 'p99': pct(vals, 99), 'max': max(vals) if vals else math.nan,
            'mean': statistics.fmean(vals) if vals else math.nan}


def dig(tree: Any, *path: Any, default: Any = math.nan) -> Any:
    """tree[p0][p1]... or default when any level is missing."""
    cur = tree
    for p in path:
        if not isinstance(cur, dict) or p not in cur:
            return default
        cur = cur[p]
    return cur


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


def machine() -> dict[str, Any]:
    """The machine block: CPU, cores, versions, RMW, load at start."""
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


_domain_counter = [0]


def bench_domain_id() -> int:
    """A ROS_DOMAIN_ID in 201..232: outside the 1..200 that fourwia_bringup.graph.pick_domain_id
    hands to other runs and tests on this machine, so their graphs never mix with ours."""
    _domain_counter[0] += 1
    return 201 + (os.getpid() + 7 * _domain_counter[0]) % 32


def vmrss_kb(pid: int) -> int:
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
            total += sum(vmrss_kb(int(k)) for k in kids)
    except OSError:
        pass
    return total


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of pid (from /proc/pid/stat); nan if gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def finite_json(obj: Any) -> Any:
    """NaN / inf -> None, numpy scalars -> float, tuples -> lists (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    try:
        val = float(obj)
    except (TypeError, ValueError):
        return str(obj)
    return val if math.isfinite(val) else None


def spin_until_sigint(ctx: Any, executor: Any) -> None:
    """A bench child's loop: spin ``executor`` until SIGINT (or the context shuts down)."""
    import signal

    import rclpy
    from rclpy.executors import ExternalShutdownException

    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    try:
        while not stop and rclpy.ok(context=ctx):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
