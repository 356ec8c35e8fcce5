"""The workspace: built interfaces, DDS between processes, executables where `ros2 run` looks."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from fourwia_bringup.graph import executable
from fourwia_bringup.ready import spin_once, wait_for_endpoints

NODES = [('fourwia_plant', 'plant_node'), ('fourwia_diagnosis', 'diagnosis_node'),
         ('fourwia_ftc', 'controller_node')]


def test_interfaces_round_trip():
    from fourwia_msgs.msg import ControllerStatus, DriverReference, FaultDiagnosis, PlantTruth
    from fourwia_msgs.srv import InjectFault

    diag = FaultDiagnosis()
    diag.header.stamp.sec = 3
    diag.header.stamp.nanosec = 5_000_000
    diag.mu_hat = [0.8, 0.79, 0.41, 0.8]
    diag.phi = [0.0, -0.5, -36.0, 0.2]
    diag.faulty = [False, False, True, False]
    diag.excited = [True, True, True, False]
    diag.isolated_wheel = 2
    back = deserialize_message(serialize_message(diag), FaultDiagnosis)
    assert back.header.stamp.sec == 3 and back.header.stamp.nanosec == 5_000_000
    assert list(back.phi) == [0.0, -0.5, -36.0, 0.2]
    assert list(back.faulty) == [False, False, True, False]
    assert back.isolated_wheel == 2

    status = ControllerStatus(mode='ftc', fallback='', solver_iterations=25)
    status.virtual_control = [0.5, 0.0, 0.1]
    assert deserialize_message(serialize_message(status), ControllerStatus) == status
    ref = DriverReference(desired_speed=12.5, road_wheel_angle=0.05)
    assert deserialize_message(serialize_message(ref), DriverReference) == ref
    truth = PlantTruth(mu=0.8)
    truth.k = [30.0, 30.0, 18.0, 30.0]
    assert list(deserialize_message(serialize_message(truth), PlantTruth).k) == list(truth.k)

    req = InjectFault.Request(wheel='rr', gain_factor=0.3, onset_time=2.3, shape='step')
    assert deserialize_message(serialize_message(req), InjectFault.Request) == req
    resp = InjectFault.Response(accepted=False, message='unknown wheel')
    assert deserialize_message(serialize_message(resp), InjectFault.Response) == resp


PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from fourwia_msgs.msg import FaultDiagnosis
    rclpy.init()
    node = rclpy.create_node('test_talker')
    pub = node.create_publisher(FaultDiagnosis, 'fourwia_test', 10)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    for i in range(20):
        msg = FaultDiagnosis()
        msg.header.stamp.sec = i
        msg.phi = [float(i), 0.0, -36.0, 0.0]
        pub.publish(msg)
        time.sleep(0.01)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.shutdown()
""")


def test_message_crosses_processes_over_dds(probe, graph):
    from fourwia_msgs.msg import FaultDiagnosis

    got: list[FaultDiagnosis] = []
    probe.create_subscription(FaultDiagnosis, 'fourwia_test', got.append, 10)
    graph.start('talker', [sys.executable, '-c', PUBLISHER])
    deadline = time.monotonic() + 30
    while len(got) < 20 and time.monotonic() < deadline:
        spin_once(probe, 0.1)
        if graph.dead().get('talker', 0):
            graph.check_alive()
    assert [m.header.stamp.sec for m in got] == list(range(20))
    assert all(list(m.phi)[2] == -36.0 for m in got)
    graph.processes['talker'].popen.wait(30)


@pytest.mark.parametrize('package,exe', NODES)
def test_executable_is_where_ros2_run_looks(package, exe):
    from ament_index_python.packages import get_package_prefix

    path = executable(package, exe)
    assert path == __import__('pathlib').Path(get_package_prefix(package)) / 'lib' / package / exe


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('package,exe', NODES)
def test_node_starts_spins_and_exits_zero(package, exe, sig, probe, graph):
    graph.start_node(exe, package, exe)
    # Ready: the node shows up in the graph (its /rosout publisher and parameter services).
    deadline = time.monotonic() + 30
    while exe not in probe.get_node_names() and time.monotonic() < deadline:
        spin_once(probe, 0.1)
        graph.check_alive()
    assert exe in probe.get_node_names()
    graph.signal(exe, sig)
    rc = graph.processes[exe].popen.wait(20)
    assert rc == 0, graph.processes[exe].tail()
    assert 'Traceback' not in graph.processes[exe].stderr_text()


def test_bad_executable_name_says_so():
    from fourwia_bringup.graph import GraphError

    with pytest.raises(GraphError, match='not found'):
        executable('fourwia_plant', 'no_such_node')
    with pytest.raises(GraphError, match='setup.sh'):
        executable('no_such_package', 'x')


def test_wait_for_endpoints_times_out_with_reason(probe):
    with pytest.raises(TimeoutError, match='/nobody_here'):
        wait_for_endpoints(probe, {'/nobody_here': (1, 0)}, timeout_s=0.3)


def test_setup_is_idempotent_and_fast(tmp_path):
    root = __import__('pathlib').Path(__file__).resolve().parents[1]
    t0 = time.monotonic()
    out = subprocess.run(['bash', str(root / 'scripts' / 'setup.sh')], capture_output=True,
                         text=True, timeout=600)
    elapsed = time.monotonic() - t0
    assert out.returncode == 0, out.stderr
    assert 'up to date' in out.stderr, out.stderr
    assert elapsed < 60, f'second set-up run took {elapsed:.1f} s'
