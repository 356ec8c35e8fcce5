"""Start the fourwia nodes as real processes, the way `ros2 run` would, and watch them.

This is the process half of bringup and of the launch_testing-style test harness:
executables are found through the ament index (`<prefix>/lib/<pkg>/<exe>`), each runs in its
own process with its own log files, a chosen `ROS_DOMAIN_ID`, and is stopped with SIGINT
(then SIGTERM, then SIGKILL after timeouts). Exit codes and tracebacks are collected for
post-shutdown checks. No rclpy import: the graph-readiness checks live in `ready.py`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import itertools
import os
from pathlib import Path
import signal
import subprocess
import time
from typing import Iterable, Mapping, Sequence

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

from fourwia_ros.dds import dds_environment

_domain_counter = itertools.count()


class GraphError(RuntimeError):
    """A node process could not start or died."""


def executable(package: str, name: str) -> Path:
    """Return the path `ros2 run <package> <name>` would execute.

    :param package: ROS package name.
    :param name: executable name.
    :raises GraphError: when the package or the executable is not installed.
    """
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError as err:
        raise GraphError(
            f'package {package!r} not found on AMENT_PREFIX_PATH: run scripts/setup.sh and '
            f'source scripts/env.sh') from err
    path = Path(prefix) / 'lib' / package / name
    if not os.access(path, os.X_OK):
        raise GraphError(f'executable {name!r} of package {package!r} not found at {path}')
    return path


def pick_domain_id(base: int | None = None) -> int:
    """Pick a ROS_DOMAIN_ID unlikely to be used by a parallel run on this machine.

    Fast DDS with default ports accepts 0..232; ids 1..200 are used, spread by process id
    and a per-process counter so that graphs started by one process get distinct ids.

    :param base: optional fixed base (e.g. from the environment) to start from.
    """
    start = base if base is not None else os.getpid()
    return 1 + (start + 37 * next(_domain_counter)) % 200


def ros_environment(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a node process: this one's, plus domain id, loopback, unbuffered, and
    the graph's Fast DDS profiles (:func:`fourwia_ros.dds.dds_environment`)."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    if extra:
        env.update(extra)
    env.update(dds_environment(env))       # the Fast DDS profiles (fourwia_ros.dds)
    return env


@dataclass
class NodeProcess:
    """One running node process and where its output goes."""

    name: str
    command: list[str]
    popen: subprocess.Popen
    stdout_path: Path
    stderr_path: Path
    started_s: float = field(default_factory=time.monotonic)

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def stderr_text(self) -> str:
        try:
            return self.stderr_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''

    def stdout_text(self) -> str:
        try:
            return self.stdout_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''

    def tail(self, lines: int = 15) -> str:
        """The last lines of stderr (or stdout when stderr is empty), for error messages."""
        text = self.stderr_text().strip() or self.stdout_text().strip()
        return '\n'.join(text.splitlines()[-lines:])


def ros_args(params_files: Iterable[str | Path] = (),
             params: Mapping[str, object] | None = None,
             remaps: Mapping[str, str] | None = None,
             log_level: str | None = None) -> list[str]:
    """Build a `--ros-args ...` list for a node command line."""
    out: list[str] = ['--ros-args']
    for f in params_files:
        out += ['--params-file', str(f)]
    for key, value in (params or {}).items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            text = '[' + ','.join(str(v) for v in value) + ']'
        else:
            text = str(value)
        out += ['-p', f'{key}:={text}']
    for src, dst in (remaps or {}).items():
        out += ['-r', f'{src}:={dst}']
    if log_level:
        out += ['--log-level', log_level]
    return out if len(out) > 1 else []


class ProcessGraph:
    """A set of node processes sharing one ROS domain.

    Use as a context manager: every process is stopped on exit, whatever happened.
    """

    def __init__(self, log_dir: str | Path, domain_id: int | None = None,
                 env: Mapping[str, str] | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.domain_id = pick_domain_id() if domain_id is None else domain_id
        self.env = ros_environment(self.domain_id, env)
        self.processes: dict[str, NodeProcess] = {}
        self.exit_codes: dict[str, int] = {}

    def __enter__(self) -> ProcessGraph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self, name: str, command: Sequence[str | Path]) -> NodeProcess:
        """Start one process; its stdout/stderr go to `<log_dir>/<name>.out|.err`."""
        if name in self.processes and self.processes[name].returncode is None:
            raise GraphError(f'process {name!r} is already running')
        cmd = [str(c) for c in command]
        out_path = self.log_dir / f'{name}.out'
        err_path = self.log_dir / f'{name}.err'
        with open(out_path, 'ab') as out, open(err_path, 'ab') as err:
            try:
                popen = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                         env=self.env, start_new_session=True)
            except OSError as exc:
                raise GraphError(f'could not start {name}: {exc}') from exc
        proc = NodeProcess(name, cmd, popen, out_path, err_path)
        self.processes[name] = proc
        self.exit_codes.pop(name, None)
        return proc

    def start_node(self, name: str, package: str, exe: str,
                   args: Sequence[str] = ()) -> NodeProcess:
        """Start an installed executable as `ros2 run <package> <exe> <args>` would."""
        return self.start(name, [executable(package, exe), *args])

    def dead(self) -> dict[str, int]:
        """Processes that have exited (name -> exit code) while not asked to stop."""
        out = {}
        for name, proc in self.processes.items():
            rc = proc.returncode
            if rc is not None:
                out[name] = rc
                self.exit_codes.setdefault(name, rc)
        return out

    def check_alive(self) -> None:
        """Raise GraphError naming each dead process, its exit code and its last output."""
        dead = self.dead()
        if dead:
            parts = []
            for name, rc in dead.items():
                parts.append(f'{name} exited with code {rc}:\n{self.processes[name].tail()}')
            raise GraphError('node process died: ' + '\n'.join(parts))

    def signal(self, name: str, sig: int) -> None:
        """Send a signal to one process (used by failure tests)."""
        proc = self.processes[name]
        if proc.returncode is None:
            proc.popen.send_signal(sig)

    def stop_one(self, name: str, timeout_s: float = 10.0) -> int:
        """Stop one process: SIGINT, then SIGTERM, then SIGKILL. Return its exit code."""
        proc = self.processes[name]
        for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 3.0),
                            (signal.SIGKILL, 3.0)):
            if proc.returncode is not None:
                break
            try:
                proc.popen.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                proc.popen.wait(wait_s)
            except subprocess.TimeoutExpired:
                continue
        rc = proc.popen.wait()
        self.exit_codes[name] = rc
        return rc

    def stop(self, timeout_s: float = 10.0) -> dict[str, int]:
        """Stop every process (all get SIGINT first, together) and return name -> exit code."""
        running = [p for p in self.processes.values() if p.returncode is None]
        for proc in running:
            try:
                proc.popen.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout_s
        for proc in running:
            try:
                proc.popen.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for name in self.processes:
            self.stop_one(name, timeout_s=1.0)
        return dict(self.exit_codes)

    def tracebacks(self) -> dict[str, str]:
        """Processes whose stderr holds a Python traceback (name -> stderr)."""
        return {name: p.stderr_text() for name, p in self.processes.items()
                if 'Traceback (most recent call last)' in p.stderr_text()}
