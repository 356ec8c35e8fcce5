"""bringup --record end to end: the bag read back independently, replayed, re-diagnosed, reported.

One j-turn run (4 s of sim time, lockstep at 200 Hz) is recorded once for the module; every test
reads that bag. The independent reader is `mcap` + `mcap_ros2`'s decoder (not our BagReader).
"""

from __future__ import annotations

import array
import json
import math
import os
from pathlib import Path
import re
import subprocess
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from fourwia_bringup import bag as baglib
from fourwia_bringup.bag import header_stamp_ns
from fourwia_bringup.bringup import run
from fourwia_bringup.graph import pick_domain_id, ros_environment
from fourwia_bringup.options import build_parser, validate
from fourwia_bringup.ready import spin_once
from fourwia_bringup.rediagnose import rediagnose
from fourwia_bringup.report import report
from fourwia_bringup.rosutil import message_class
from fourwia_ros.base_node import COUNTS_MARKER

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[1]
DT_NS = 5_000_000   # 200 Hz


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    base = tmp_path_factory.mktemp('record')
    bag_dir = base / 'jturn'
    opts = build_parser().parse_args([
        '--scenario', 'j-turn', '--duration', '4', '--record', str(bag_dir),
        '--process', 'split',   # per-node logs and counts below
        '--log-dir', str(base / 'logs'), '--domain-id', str(pick_domain_id()), '--quiet'])
    validate(opts)
    summary = run(opts)
    per_node = {}
    for out in (base / 'logs').glob('*.out'):
        for line in out.read_text().splitlines():
            if line.startswith(COUNTS_MARKER):
                data = json.loads(line[len(COUNTS_MARKER):])
                per_node[data.pop('node')] = data
    return {'bag': str(bag_dir), 'summary': summary, 'per_node': per_node, 'base': base}


def _as_plain(value):
    """A decoded message (rclpy or mcap_ros2) as nested dicts/lists of plain values."""
    if isinstance(value, bytes):   # rclpy gives a 'byte' field as bytes, mcap_ros2 as int
        return value[0] if len(value) == 1 else list(value)
    if isinstance(value, float) and value != value:
        return 'nan'       # NaN (the steering joint's effort in wheel_states) equals itself
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):    # numpy scalars of a uint8[N] field (rclpy: ndarray)
        return value.item()
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        return [_as_plain(v) for v in value]
    slots = getattr(value, '__slots__', None)
    if slots is None:
        raise TypeError(f'cannot flatten {type(value)}')
    return {s.lstrip('_'): _as_plain(getattr(value, s)) for s in slots
            if s not in ('_check_fields',)}


def _first_log_time(err_path: Path) -> float:
    """Wall time of a node's first rcl log line (its start), s."""
    for line in err_path.read_text().splitlines():
        match = re.match(r'\[\w+\] \[(\d+\.\d+)\]', line)
        if match:
            return float(match.group(1))
    raise AssertionError(f'no log line in {err_path}')


def _decode_independently(bag_dir: str) -> dict[str, list]:
    (path,) = [os.path.join(bag_dir, f) for f in os.listdir(bag_dir) if f.endswith('.mcap')]
    out: dict[str, list] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=True):
            out.setdefault(channel.topic, []).append((schema, channel, message, decoded))
    return out


def test_bag_is_decoded_whole_by_the_independent_reader(recorded):
    summary = recorded['summary']
    published = summary['messages']
    decoded = _decode_independently(recorded['bag'])
    info = baglib.read_metadata_yaml(recorded['bag'])
    meta = {e['topic_metadata']['name']: e for e in info['topics_with_message_count']}
    counts = {t: len(v) for t, v in decoded.items()}
    # metadata.yaml matches the file.
    assert info['message_count'] == sum(counts.values())
    assert {t: e['message_count'] for t, e in meta.items() if e['message_count']} == counts
    first = min(m.log_time for v in decoded.values() for _, _, m, _ in v)
    last = max(m.log_time for v in decoded.values() for _, _, m, _ in v)
    assert info['starting_time']['nanoseconds_since_epoch'] == first
    assert info['duration']['nanoseconds'] == last - first

    # Every message decodes into its type, with the same values rclpy's deserializer gives.
    for topic, items in decoded.items():
        type_name = meta[topic]['topic_metadata']['type']
        cls = message_class(type_name)
        pkg, _, name = type_name.split('/')
        for schema, channel, message, msg in items:
            assert schema.name == type_name and channel.message_encoding == 'cdr'
            assert msg._type == f'{pkg}/{name}'
            assert _as_plain(msg) == _as_plain(deserialize_message(message.data, cls)), topic

    # Nothing lost: every topic the nodes publish has in the bag what they published, with two
    # exceptions that are the nodes' (see the report): plant_node publishes the initial
    # /plant/done False without counting it, and each node's /diagnostics health tick (a 1 s
    # wall timer from the node's start, volatile) published before DDS discovery has matched
    # the recorder's reader cannot be recorded; matching takes 1-3 s here.
    for topic, n in published.items():
        if topic in ('/plant/done', '/diagnostics'):
            continue
        assert counts.get(topic) == n, topic
    assert [m.data for *_, m in decoded['/plant/done']] == [False, True]
    assert published['/plant/done'] in (1, 2)
    truth_log = [m.log_time * 1e-9 for _, _, m, _ in decoded['/truth/plant']]
    run_start, run_end = truth_log[0], truth_log[-1]
    by_node = {'plant_node': 'fourwia/plant', 'controller_node': 'fourwia/controller',
               'diagnosis_node': 'fourwia/diagnosis'}
    assert sum(recorded['per_node'][n].get('/diagnostics', 0) for n in by_node) == \
        published['/diagnostics']
    for node, prefix in by_node.items():
        times = [msg.log_time * 1e-9 for _, _, msg, m in decoded['/diagnostics']
                 if m.status[0].name.startswith(prefix)]
        # the node's lifecycle status (1 s ticks in every state, and one per transition)
        lifecycle = [msg.log_time * 1e-9 for _, _, msg, m in decoded['/diagnostics']
                     if m.status[0].name == f'fourwia/lifecycle/{node}']
        sent = recorded['per_node'][node].get('/diagnostics', 0)
        lost = sent - len(times) - len(lifecycle)
        # Only ticks from before the run can be missing: at most one per second and stream
        # (health, lifecycle) between the node's start (its first log line) and the run's
        # start, and the statuses of its configure and activate ...
        started = _first_log_time(recorded['base'] / 'logs' / f'{node}.err')
        assert 0 <= lost <= 2 * (int(run_start - started) + 1) + 2, (node, lost)
        # ... and during the run the 1 s ticks of both are all there.
        for stream in (times, lifecycle):
            during = [run_start] + [t for t in stream if run_start < t < run_end] + [run_end]
            assert np.max(np.diff(during)) < 1.5, node

    # Stamps: publish time is the header stamp; the samples are consecutive control periods.
    for topic in ('/truth/plant', '/wheel_states', '/odom', '/imu', '/wheel_torque_cmd',
                  '/fault_diagnosis', '/controller/status', '/driver/reference'):
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                  for *_, m in decoded[topic]]
        pub_times = [msg.publish_time for _, _, msg, _ in decoded[topic]]
        assert stamps == [i * DT_NS for i in range(len(stamps))], topic
        # The bag writer stores a stamp of 0 (the first sample of a sim-time run) as "no stamp" and
        # writes the source time instead; every other publish time is the stamp.
        assert pub_times[1:] == stamps[1:], topic
        assert pub_times[0] > 0
    assert summary['graph']['recorded']['/wheel_states'] == counts['/wheel_states']


def test_frames_and_description_are_recorded(recorded):
    """/tf (one odom -> base_link per odom sample, same stamp and pose, with the moving joints),
    /tf_static (the four wheel-centre frames, latched) and robot_description (the URDF) are in
    the bag and decode."""
    decoded = _decode_independently(recorded['bag'])
    info = baglib.read_metadata_yaml(recorded['bag'])
    meta = {e['topic_metadata']['name']: e['topic_metadata']
            for e in info['topics_with_message_count']}
    assert meta['/tf']['type'] == meta['/tf_static']['type'] == 'tf2_msgs/msg/TFMessage'
    assert meta['/tf']['type_description_hash'].startswith('RIHS01_')
    assert [q['durability'] for q in meta['/tf']['offered_qos_profiles']] == ['volatile']
    assert [q['durability'] for q in meta['/tf_static']['offered_qos_profiles']] == \
        ['transient_local']
    odom = [m for *_, m in decoded['/odom']]
    tf = [m for *_, m in decoded['/tf']]
    assert len(tf) == len(odom) == recorded['summary']['messages']['/odom']
    wheels = [m for *_, m in decoded['/wheel_states']]
    for o, w, t in zip(odom, wheels, tf):
        tr, *moving = t.transforms
        assert (tr.header.frame_id, tr.child_frame_id) == ('odom', 'base_link')
        # the moving joints at the sample's steering and wheel angles (wheel_states positions)
        assert [m.child_frame_id for m in moving] == ['wheel_fl_knuckle', 'wheel_fr_knuckle'] + [
            f'wheel_{x}_link' for x in ('fl', 'fr', 'rl', 'rr')]
        steer = 2 * math.atan2(moving[0].transform.rotation.z, moving[0].transform.rotation.w)
        assert steer == pytest.approx(w.position[4], abs=1e-9)
        assert (tr.header.stamp.sec, tr.header.stamp.nanosec) == \
            (o.header.stamp.sec, o.header.stamp.nanosec)
        assert (tr.transform.translation.x, tr.transform.translation.y) == \
            (o.pose.pose.position.x, o.pose.pose.position.y)
        q, r = o.pose.pose.orientation, tr.transform.rotation
        assert (r.z, r.w) == pytest.approx((q.z, q.w), abs=1e-12)
    (static,) = [m for *_, m in decoded['/tf_static']]
    assert sorted(t.child_frame_id for t in static.transforms) == [
        f'wheel_{w}_hub' for w in ('fl', 'fr', 'rl', 'rr')]
    (description,) = [m for *_, m in decoded['/robot_description']]
    assert description.data.startswith('<?xml') and '<robot name="fourwia">' in description.data


def test_rediagnosis_reproduces_the_recorded_diagnosis(recorded, tmp_path):
    result = rediagnose(recorded['bag'], log_dir=str(tmp_path / 'logs'),
                        domain_id=pick_domain_id())
    n = recorded['summary']['messages']['/fault_diagnosis']
    assert result.agree, result.first_mismatch
    assert result.compared == result.recorded == result.replayed == n
    assert result.identical_bytes == n       # same code, same input: bit-identical
    assert all(v == 0.0 for v in result.max_abs_diff.values())
    assert result.published['/wheel_states'] == recorded['summary']['messages']['/wheel_states']

    # The comparison sees a change: a different observer gain over the first 1.5 s of the run.
    changed = rediagnose(recorded['bag'], params={'observer.gamma_nm_per_rad': 680.0},
                         duration_s=1.5, log_dir=str(tmp_path / 'logs2'),
                         domain_id=pick_domain_id())
    assert changed.compared > 100 and not changed.agree
    assert len(changed.mismatches) == changed.compared
    assert changed.max_abs_diff['phi'] > 1e-3 and changed.max_abs_diff['k_nominal'] == 0.0


def test_report_writes_plots_and_scores_like_bringup(recorded, tmp_path):
    out = tmp_path / 'report'
    proc = subprocess.run([sys.executable, str(REPO / 'scripts' / 'report.py'),
                           recorded['bag'], '--out', str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = json.loads((out / 'summary.json').read_text())
    want = json.loads(json.dumps(recorded['summary'], default=float))
    for key in ('scenario', 'controller', 'mu', 'duration_s', 'driver_lag_s', 'faults',
                'diagnosis', 'tracking'):
        assert got[key] == want[key], key
    assert got['diagnosis']['detected'][0]['wheel'] == 'rr'
    for key in ('allocation_iterations_mean', 'allocation_iterations_max', 'fallbacks'):
        assert got['performance'][key] == want['performance'][key], key
    assert got['messages_in_bag']['/truth/plant'] == want['messages']['/truth/plant']
    stems = ('motion', 'path', 'torques', 'diagnosis', 'gains', 'gain_error')
    assert sorted(got['files']) == sorted(f'j-turn_ftc_{s}.png' for s in stems)
    for name in got['files']:
        data = (out / name).read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 20_000, name
    md = (out / 'summary.md').read_text()
    t_det = want['diagnosis']['detected'][0]['time_s']
    assert f'rr at {t_det:.3f} s' in md and 'j-turn_ftc_gains.png' in md

    # The same function in-process, on the same bag, with an option override: scored anew.
    other = report(recorded['bag'], str(tmp_path / 'r2'), {'controller': 'no-reconfig'},
                   plots=False)
    assert other['controller'] == 'no-reconfig' and other['files'] == []


def test_replay_script_delivers_every_message(recorded, probe, domain_id):
    from sensor_msgs.msg import JointState

    from fourwia_msgs.msg import FaultDiagnosis

    got = {'/wheel_states': [], '/fault_diagnosis': []}
    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    probe.create_subscription(JointState, '/wheel_states',
                              lambda m: got['/wheel_states'].append(m), qos)
    probe.create_subscription(FaultDiagnosis, '/fault_diagnosis',
                              lambda m: got['/fault_diagnosis'].append(m), qos)
    proc = subprocess.Popen(
        [sys.executable, str(REPO / 'scripts' / 'replay.py'), recorded['bag'], '--rate', '4',
         '--topics', '/wheel_states', '/fault_diagnosis', '--wait-timeout', '60'],
        env=ros_environment(domain_id), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    try:
        while proc.poll() is None:
            spin_once(probe, 0.05)
        for _ in range(40):             # the last ones in flight
            spin_once(probe, 0.05)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    reader = baglib.BagReader(recorded['bag'])
    for topic, msgs in got.items():
        want = [header_stamp_ns(m.data) for m in reader.messages(topics=[topic])]
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs]
        assert stamps == want, topic      # all of them, in the recorded order
    assert len(got['/wheel_states']) == recorded['summary']['messages']['/wheel_states']
