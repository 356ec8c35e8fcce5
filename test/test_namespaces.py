"""Two complete graphs under /car1 and /car2 in one ROS domain (scripts/bringup.py --namespace).

Both run lockstep at once, each with its own plant, diagnosis, controller and monitor, each
sim clock on NS/clock; car1 loses the rear-right motor at 2 s, car2 the front-left. A probe in
the same domain lists the topics while they run and reads /diagnostics. Neither sees the
other's data: every graph topic is under one of the namespaces and the two sets are the same
names; nothing is on /clock; each diagnosis flags only its own fault; each summary is scored
on its own truth (its own topics, its own detection) and counted only its own messages;
/diagnostics carries both vehicles' statuses, apart by their namespaced names.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from fourwia_bringup.graph import pick_domain_id
from fourwia_ros.qos import DIAGNOSTICS_QOS, TF_QOS

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
_BASE = int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())) + 151
GRAPH_TOPICS = ('clock', 'wheel_states', 'odom', 'imu', 'driver/reference', 'wheel_torque_cmd',
                'fault_diagnosis', 'controller/status', 'truth/plant', 'plant/done')
CARS = {'car1': 'rr', 'car2': 'fl'}
OTHER_NODE_TOPICS = {'robot_description'} | {
    f'{node}/transition_event' for node in ('plant_node', 'diagnosis_node', 'controller_node')}
"""Relative topics of a graph besides the streams: the URDF, the managed nodes' lifecycle
events."""


@pytest.fixture(scope='module')
def two_cars(tmp_path_factory) -> tuple[Path, set[str], set[str], set[str]]:
    """Run both graphs at once; (their folder, topics seen, /diagnostics status names, frames
    seen on /tf)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from tf2_msgs.msg import TFMessage

    tmp_path = tmp_path_factory.mktemp('two-cars')
    domain = pick_domain_id(_BASE)
    # The probe first, on the graphs' discovery range (bringup starts them with LOCALHOST),
    # so that both graphs match its subscriptions while starting up: a probe made after the
    # launch, on the default SUBNET range, was seen matching a graph 10 s late, after that
    # graph had run its 1 s, and saw none of its volatile /tf.
    saved_range = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    try:
        rclpy.init(context=ctx, domain_id=domain)
    finally:
        if saved_range is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE')
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved_range
    node = Node('namespace_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    statuses: set[str] = set()
    # (deeper than the writers' 10: about a dozen of them share the topic)
    node.create_subscription(DiagnosticArray, '/diagnostics',
                             lambda m: statuses.update(s.name for s in m.status),
                             QoSProfile(history=DIAGNOSTICS_QOS.history, depth=1000,
                                        reliability=DIAGNOSTICS_QOS.reliability,
                                        durability=DIAGNOSTICS_QOS.durability))
    # /tf as a listener sees it all along (car1's bag has car2's frames only for as long as
    # the two runs overlap, which on a loaded machine can be not at all); kept raw and decoded
    # after the run (two cars send ~2000 a second: a probe decoding them as they come fell
    # behind on /diagnostics)
    tf_raw: list[bytes] = []
    node.create_subscription(TFMessage, '/tf', tf_raw.append, TF_QOS, raw=True)
    procs = {}
    for car, wheel in CARS.items():
        cmd = [sys.executable, str(ROOT / 'scripts' / 'bringup.py'), '--scenario',
               'straight-line', '--duration', '3', '--fault', f'{wheel}:0@2', '--namespace',
               car, '--domain-id', str(domain), '--summary', str(tmp_path / f'{car}.json'),
               '--log-dir', str(tmp_path / f'logs-{car}'), '--quiet']
        if car == 'car1':   # recorded: only its own topics, and the report reads them
            cmd += ['--record', str(tmp_path / 'bag1')]
        procs[car] = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True, env={**os.environ, 'PYTHONUNBUFFERED': '1'})
    topics: set[str] = set()
    try:
        deadline = time.monotonic() + 240.0
        while any(p.poll() is None for p in procs.values()) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            topics |= {name for name, _ in node.get_topic_names_and_types()}
        for car, proc in procs.items():
            if proc.poll() is None:
                proc.kill()
            _, err = proc.communicate(timeout=30)
            assert proc.returncode == 0, f'{car}: {err[-3000:]}'
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    from rclpy.serialization import deserialize_message
    frames = {f for data in tf_raw for t in deserialize_message(data, TFMessage).transforms
              for f in (t.header.frame_id, t.child_frame_id)}
    return tmp_path, topics, statuses, frames


def test_two_vehicles_in_one_domain_never_see_each_other(two_cars):
    tmp_path, seen, statuses, tf_seen = two_cars
    # Topics: each graph's under its namespace, the same names, nothing left at the root but
    # /diagnostics, /tf, /tf_static (global as ROS defines them; the frames carry the
    # namespace, checked below) and the standard ones (and no shared /clock). The topics are
    # those the probe's graph view showed while the graphs ran and those every node counted
    # its messages on: a graph done in 1 s can be over before a probe has discovered all of
    # its processes on a loaded machine (seen), while the nodes' own counts are exact.
    topics = set(seen)
    for car in CARS:
        topics |= set(json.loads((tmp_path / f'{car}.json').read_text())['messages'])
    per_car = {car: {t[len(car) + 2:] for t in topics if t.startswith(f'/{car}/')}
               for car in CARS}
    for car in CARS:
        assert set(GRAPH_TOPICS) <= per_car[car], (car, sorted(per_car[car]))
    # the same names under both (a graph view taken while they run: a latched topic's
    # discovery can come late on a loaded machine, so the streams are compared, and every name
    # is one the graph defines)
    assert per_car['car1'] & set(GRAPH_TOPICS) == per_car['car2'] & set(GRAPH_TOPICS)
    for car in CARS:
        assert per_car[car] <= set(GRAPH_TOPICS) | OTHER_NODE_TOPICS, (car, per_car[car])
    root = {t for t in topics if not t.startswith(('/car1/', '/car2/'))}
    assert root <= {'/diagnostics', '/tf', '/tf_static', '/rosout', '/parameter_events'}, root
    assert '/clock' not in topics
    # /diagnostics: one topic, both vehicles, apart by name (as the probe and car1's recorder
    # got it: either can have discovered a 1 s graph too late on a loaded machine)
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from fourwia_bringup.bag.reader import BagReader
    statuses = set(statuses) | {
        st.name for m in BagReader(str(tmp_path / 'bag1')).messages(['/diagnostics'])
        for st in deserialize_message(m.data, DiagnosticArray).status}
    for car in CARS:
        for name in ('fourwia/plant', 'fourwia/controller', 'fourwia/diagnosis/inputs'):
            assert f'{car}/{name}' in statuses, (car, name, sorted(statuses))
    # nothing unqualified: the lifecycle statuses name the node by its full name
    # (fourwia/lifecycle/car1/plant_node), the others carry the namespace in front
    assert not {s for s in statuses if s.startswith('fourwia/')
                and not s.startswith(('fourwia/lifecycle/car1/', 'fourwia/lifecycle/car2/'))}, \
        statuses
    for car in CARS:
        assert {f'fourwia/lifecycle/{car}/{n}' for n in ('plant_node', 'diagnosis_node',
                                                         'controller_node')} <= statuses

    for car, wheel in CARS.items():
        summary = json.loads((tmp_path / f'{car}.json').read_text())
        assert summary['graph']['namespace'] == f'/{car}'
        det = summary['diagnosis']['detected']
        assert [d['wheel'] for d in det] == [wheel], (car, det)   # its own fault only
        assert 2.0 < det[0]['time_s'] < 2.6, (car, det)
        assert summary['diagnosis']['false_alarms'] == []
        assert summary['tracking']['lateral_error_max_m'] < 0.1, (car, summary['tracking'])
        # its own messages only, every one the monitor scored came from its own graph
        assert all(t.startswith(f'/{car}/') or t in ('/diagnostics', '/tf', '/tf_static')
                   for t in summary['messages']), summary['messages']
        n = int(round(3.0 / summary['performance']['control_dt_s'])) + 1
        assert summary['messages'][f'/{car}/fault_diagnosis'] == n
        # never more than its own graph published (the other car's would add to it)
        for topic, got in summary['graph']['received_by_monitor'].items():
            assert topic.startswith(f'/{car}/') and 0.9 * summary['messages'][topic] <= got \
                <= summary['messages'][topic], (car, topic, got)

    # car1's bag: its own topics and /diagnostics only; scored from the bag as live.
    recorded = json.loads((tmp_path / 'car1.json').read_text())['graph']['recorded']
    assert recorded and all(t.startswith('/car1/') or t in ('/diagnostics', '/tf', '/tf_static')
                            for t in recorded)
    assert {'/car1/truth/plant', '/car1/clock', '/car1/wheel_states'} <= set(recorded)
    # /tf is shared (a listener sees both cars' frames; car1's bag has its own, and the other
    # car's while both ran), and the frames carry the namespace: car1/odom -> car1/base_link
    # beside car2/odom -> car2/base_link, nothing unprefixed
    from tf2_msgs.msg import TFMessage

    frames = set()
    for m in BagReader(str(tmp_path / 'bag1')).messages(['/tf', '/tf_static']):
        for t in deserialize_message(m.data, TFMessage).transforms:
            frames |= {t.header.frame_id, t.child_frame_id}
    assert {'car1/odom', 'car1/base_link', 'car1/wheel_rr_hub'} <= frames, sorted(frames)
    assert {'car1/odom', 'car1/base_link', 'car2/odom', 'car2/base_link'} <= tf_seen | frames, \
        sorted(tf_seen | frames)
    assert all(f.startswith(('car1/', 'car2/')) for f in frames | tf_seen), \
        sorted(frames | tf_seen)
    from fourwia_bringup.report import report
    from_bag = report(str(tmp_path / 'bag1'), str(tmp_path / 'report1'), plots=False)
    assert [d['wheel'] for d in from_bag['diagnosis']['detected']] == ['rr']


def test_a_namespaced_bag_is_rediagnosed_bit_identically(two_cars, tmp_path):
    """car1's bag replayed in lockstep (its /car1/clock) into a fresh diagnosis_node under
    /car1 with the run's parameters: the same answers, field by field (tolerance 0)."""
    from fourwia_bringup.rediagnose import rediagnose

    bag = two_cars[0] / 'bag1'
    result = rediagnose(str(bag), domain_id=pick_domain_id(_BASE + 7),
                        log_dir=str(tmp_path / 'logs'))
    assert result.agree, result.first_mismatch
    assert result.compared == result.recorded >= 590
    assert result.identical_bytes == result.compared       # same code, same input
    assert any('__ns:=/car1' in a for a in result.diagnosis_params)
