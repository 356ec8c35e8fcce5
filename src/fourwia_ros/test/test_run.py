"""run_node: the executor and the profiler chosen by node parameters; bad values refused with
one line and exit code 2. Each case is a process of its own (run_node owns rclpy.init and the
signal handlers)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

SCRIPT = """
import sys
from fourwia_ros.base_node import FourwiaNode
from fourwia_ros.run import run_node
print('spinning', flush=True)
sys.exit(run_node(lambda: FourwiaNode('run_test'), ['run_test', '--ros-args', *sys.argv[1:]]))
"""


def start(*params: str) -> subprocess.Popen:
    args = [a for p in params for a in ('-p', p)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(1 + (os.getpid() + 113) % 200))
    return subprocess.Popen([sys.executable, '-c', SCRIPT, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


@pytest.mark.parametrize('param,line', [
    ('executor:=multi',
     "[fatal] invalid parameter: executor = 'multi' is not one of ['single', 'events']"),
    ('wire:=json', "[fatal] invalid parameter: wire = 'json' is not one of ['cdr', 'rclpy']"),
])
def test_a_bad_process_parameter_is_refused_with_one_line(param, line):
    proc = start(param)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert err.strip() == line


@pytest.mark.parametrize('executor,clock', [('single', 'cpu'), ('events', 'wall')])
def test_executor_and_profile_from_parameters(tmp_path, executor, clock):
    import pstats

    proc = start(f'executor:={executor}', f'profile_dir:={tmp_path}', f'profile_clock:={clock}')
    assert proc.stdout.readline().strip() == 'spinning'
    time.sleep(1.5)                    # node created, spinning (0.1 s spin_once rounds)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert 'FOURWIA_PUBLISHED {"node": "run_test", "/diagnostics": ' in out  # lifecycle status
    stats = pstats.Stats(str(tmp_path / 'run_test.prof'))
    spun = {f[0] if f[0] != '~' else f[2] for f in stats.stats if 'spin_once' in f[2]}
    # the executor the parameter chose spun the node: EventsExecutor's spin_once is C++
    if executor == 'events':
        assert spun == {'<built-in method rclpy._rclpy_pybind11.spin_once>'}, spun
    else:
        assert spun and all(f.endswith('rclpy/executors.py') for f in spun), spun
