"""fourwia_bringup.bag: rosbag2-layout MCAP written, read back independently, recovered."""

import os
import re
import signal
import subprocess
import sys
import textwrap
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
import yaml

from fourwia_bringup import bag
from fourwia_bringup.bag import cli as bag_cli

T0_NS = 1_765_000_000_000_000_000
PERIOD_NS = 5_000_000  # 200 Hz control rate
PKG_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

RELIABLE_VOLATILE = {'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
                     'durability': 'volatile'}
BEST_EFFORT = {'history': 3, 'depth': 0, 'reliability': 2, 'durability': 2,
               'deadline': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 1}


def _joint_state(i: int) -> JointState:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod((i + 1) * PERIOD_NS, 1_000_000_000)
    m.header.frame_id = 'base_link'
    m.name = ['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr']
    m.velocity = [float(i), i + 0.25, i + 0.5, i + 0.75]
    return m


def _odometry(i: int) -> Odometry:
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod((i + 1) * PERIOD_NS, 1_000_000_000)
    m.header.frame_id = 'odom'
    m.child_frame_id = 'base_link'
    m.pose.pose.position.x = 0.1 * i
    m.twist.twist.linear.x = 11.1
    m.twist.twist.angular.z = -0.01 * i
    m.pose.covariance[0] = 1e-4
    return m


def _diagnostics(i: int) -> DiagnosticArray:
    m = DiagnosticArray()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod((i + 1) * PERIOD_NS, 1_000_000_000)
    level = DiagnosticStatus.WARN if (i // 10) % 2 else DiagnosticStatus.OK
    status = DiagnosticStatus(level=level, name='wheel_rl', message=f'k_hat {i}', hardware_id='rl')
    status.values = [KeyValue(key='k_hat', value=str(0.6 + i * 1e-3))]
    m.status = [status]
    return m


def _write_sample_bag(bag_dir: str, n: int = 400, **kwargs) -> dict:
    """Write four topics (JointState, Odometry, DiagnosticArray, String, Float64MultiArray)."""
    originals = {'/wheel_speeds': [], '/vehicle_state': [], '/diagnostics': [],
                 '/fault_cmd': [], '/torque_cmd': []}
    with bag.BagWriter(bag_dir, **kwargs) as w:
        w.add_topic('/wheel_speeds', 'sensor_msgs/msg/JointState', [RELIABLE_VOLATILE])
        w.add_topic('/vehicle_state', 'nav_msgs/msg/Odometry', [BEST_EFFORT])
        w.add_topic('/diagnostics', 'diagnostic_msgs/DiagnosticArray', [RELIABLE_VOLATILE])
        w.add_topic('/fault_cmd', 'std_msgs/msg/String', [])
        w.add_topic('/torque_cmd', 'std_msgs/msg/Float64MultiArray',
                    [RELIABLE_VOLATILE, RELIABLE_VOLATILE])
        for i in range(n):
            log_ns = T0_NS + i * PERIOD_NS + 1000  # received 1 us after the step
            for topic, msg in (('/wheel_speeds', _joint_state(i)),
                               ('/vehicle_state', _odometry(i)),
                               ('/torque_cmd', Float64MultiArray(data=[90.0, 90.0, 90.0, i]))):
                w.write(topic, serialize_message(msg), log_ns)
                originals[topic].append((log_ns, msg))
            if i % 10 == 0:
                msg = _diagnostics(i)
                w.write('/diagnostics', serialize_message(msg), log_ns + 10)
                originals['/diagnostics'].append((log_ns + 10, msg))
        msg = String(data='rl:0.6@3.0')
        w.write('/fault_cmd', serialize_message(msg), T0_NS + 7, publish_time_ns=T0_NS + 3)
        originals['/fault_cmd'].append((T0_NS + 7, msg))
    return originals


def _independent_read(mcap_path: str):
    """Read with mcap + mcap_ros2 only: (header, summary, metadata records, decoded list)."""
    with open(mcap_path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
        decoded = [(schema, channel, message, ros_msg) for schema, channel, message, ros_msg
                   in reader.iter_decoded_messages(log_time_order=True)]
    return header, summary, metadata, decoded


def test_bag_module_imports_no_rclpy():
    code = 'import sys, fourwia_bringup.bag; sys.exit(1 if "rclpy" in sys.modules else 0)'
    env = dict(os.environ, PYTHONPATH=PKG_DIR)
    assert subprocess.run([sys.executable, '-c', code], env=env).returncode == 0


def test_round_trip_independent_reader(tmp_path):
    bag_dir = str(tmp_path / 'run1')
    originals = _write_sample_bag(bag_dir)
    mcap_path = os.path.join(bag_dir, 'run1_0.mcap')
    assert sorted(os.listdir(bag_dir)) == ['metadata.yaml', 'run1_0.mcap']
    header, summary, metadata, decoded = _independent_read(mcap_path)

    assert header.profile == 'ros2'
    assert summary.statistics.chunk_count >= 1
    assert summary.chunk_indexes and all(c.compression == 'zstd' for c in summary.chunk_indexes)
    assert all(c.message_index_offsets for c in summary.chunk_indexes)
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {'sensor_msgs/msg/JointState', 'nav_msgs/msg/Odometry',
                            'diagnostic_msgs/msg/DiagnosticArray', 'std_msgs/msg/String',
                            'std_msgs/msg/Float64MultiArray'}
    assert {s.encoding for s in schemas.values()} == {'ros2msg'}
    for channel in summary.channels.values():
        assert channel.message_encoding == 'cdr'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', channel.metadata['topic_type_hash'])
    by_topic = {c.topic: c for c in summary.channels.values()}
    qos_text = by_topic['/vehicle_state'].metadata['offered_qos_profiles']
    assert qos_text.startswith('- history: unknown\n  depth: 0\n  reliability: best_effort\n')
    assert by_topic['/fault_cmd'].metadata['offered_qos_profiles'] == '[]'

    # rosbag2's metadata record: serialized bag metadata + ROS_DISTRO.
    (record,) = [m for m in metadata if m.name == 'rosbag2']
    assert record.metadata['ROS_DISTRO'] == 'jazzy'
    serialized = yaml.safe_load(record.metadata['serialized_metadata'])
    assert serialized == bag.read_metadata_yaml(bag_dir)

    # Every message decodes into its type; values, counts, order and stamps match.
    got = {}
    for schema, channel, message, ros_msg in decoded:
        got.setdefault(channel.topic, []).append((schema, message, ros_msg))
    assert {t: len(v) for t, v in got.items()} == {t: len(v) for t, v in originals.items()}
    for topic, items in got.items():
        for (schema, message, ros_msg), (log_ns, original) in zip(items, originals[topic]):
            assert schema.name == f'{type(original).__module__.split(".")[0]}/msg/' \
                                  f'{type(original).__name__}'
            assert message.log_time == log_ns
            if hasattr(original, 'header'):
                stamp = original.header.stamp
                assert message.publish_time == stamp.sec * 1_000_000_000 + stamp.nanosec
                assert ros_msg.header.stamp.sec == stamp.sec
                assert ros_msg.header.stamp.nanosec == stamp.nanosec
                assert ros_msg.header.frame_id == original.header.frame_id
    js = got['/wheel_speeds'][123][2]
    assert list(js.name) == ['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr']
    assert list(js.velocity) == [123.0, 123.25, 123.5, 123.75]
    odom = got['/vehicle_state'][50][2]
    assert odom.child_frame_id == 'base_link'
    assert odom.pose.pose.position.x == pytest.approx(5.0)
    assert odom.twist.twist.angular.z == pytest.approx(-0.5)
    assert odom.pose.covariance[0] == pytest.approx(1e-4) and len(odom.pose.covariance) == 36
    diag = got['/diagnostics'][3][2]
    assert diag.status[0].name == 'wheel_rl' and diag.status[0].level == 1  # WARN
    assert diag.status[0].values[0].key == 'k_hat'
    assert list(got['/torque_cmd'][7][2].data) == [90.0, 90.0, 90.0, 7.0]
    (schema, message, ros_msg), = got['/fault_cmd']
    assert ros_msg.data == 'rl:0.6@3.0' and message.publish_time == T0_NS + 3


def test_metadata_yaml_matches_file(tmp_path):
    bag_dir = str(tmp_path / 'run2')
    originals = _write_sample_bag(bag_dir, n=100)
    with open(os.path.join(bag_dir, 'metadata.yaml')) as f:
        text = f.read()
    assert text.startswith('rosbag2_bagfile_information:\n  version: 9\n'
                           '  storage_identifier: mcap\n')
    assert 'custom_data: ~\n' in text and text.endswith('ros_distro: jazzy\n')
    info = bag.read_metadata_yaml(bag_dir)
    _, summary, _, decoded = _independent_read(os.path.join(bag_dir, 'run2_0.mcap'))
    stats = summary.statistics
    assert info['message_count'] == stats.message_count == len(decoded)
    assert info['message_count'] == sum(len(v) for v in originals.values())
    assert info['starting_time']['nanoseconds_since_epoch'] == stats.message_start_time
    assert info['duration']['nanoseconds'] == stats.message_end_time - stats.message_start_time
    assert info['relative_file_paths'] == ['run2_0.mcap']
    (file_info,) = info['files']
    assert file_info['path'] == 'run2_0.mcap'
    assert file_info['message_count'] == stats.message_count
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    channels = {c.topic: (cid, c) for cid, c in summary.channels.items()}
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        cid, channel = channels[meta['name']]
        assert entry['message_count'] == stats.channel_message_counts.get(cid, 0)
        assert entry['message_count'] == len(originals[meta['name']])
        assert meta['type'] == summary.schemas[channel.schema_id].name
        assert meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'] == channel.metadata['topic_type_hash']
        assert meta['offered_qos_profiles'] == bag.parse_qos_profiles(
            channel.metadata['offered_qos_profiles'])
    # The type hash is the one rosidl generated for the type.
    ws = [e for e in info['topics_with_message_count']
          if e['topic_metadata']['name'] == '/wheel_speeds'][0]['topic_metadata']
    assert ws['type_description_hash'] == \
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'
    # Our reader agrees with the independent one.
    reader = bag.BagReader(bag_dir)
    assert {t: i.message_count for t, i in reader.topics.items()} == \
        {t: len(v) for t, v in originals.items()}
    assert [m.log_time_ns for m in reader.messages()] == [m.log_time for _, _, m, _ in decoded]


def test_schema_text_is_definition_plus_dependencies():
    cache = bag.MessageDefinitionCache()
    text = cache.full_text('nav_msgs/msg/Odometry')
    sep = '\n' + '=' * 80 + '\n'
    parts = text.split(sep)
    assert parts[0] == cache.msg_text('nav_msgs/msg/Odometry')
    names = [p.split('\n', 1)[0] for p in parts[1:]]
    # Sorted dependencies, depth first, each type once (as rosbag2_storage_mcap does).
    assert names == [
        'MSG: geometry_msgs/PoseWithCovariance', 'MSG: geometry_msgs/Pose',
        'MSG: geometry_msgs/Point', 'MSG: geometry_msgs/Quaternion',
        'MSG: geometry_msgs/TwistWithCovariance', 'MSG: geometry_msgs/Twist',
        'MSG: geometry_msgs/Vector3', 'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    for part in parts[1:]:
        name, body = part.split('\n', 1)
        assert body == cache.msg_text(name[len('MSG: '):])
    assert cache.full_text('std_msgs/String') == cache.msg_text('std_msgs/msg/String')


def test_dependencies_parse_like_rosbag2():
    text = textwrap.dedent("""\
        # comment with a Type word
        Header header
        uint8 OK=0
        Wheel[4] wheels  # same package
        geometry_msgs/Vector3[] forces
        string<=8 short_name
        float64[4] torque_nm
        """)
    assert bag.msg_dependencies(text, 'fourwia_msgs') == [
        'fourwia_msgs/Wheel', 'geometry_msgs/Vector3', 'std_msgs/Header']


def test_stamp_extraction():
    cache = bag.MessageDefinitionCache()
    assert cache.starts_with_stamp('sensor_msgs/msg/JointState')
    assert cache.starts_with_stamp('rosgraph_msgs/msg/Clock')
    assert not cache.starts_with_stamp('std_msgs/msg/String')
    data = serialize_message(_joint_state(1234))
    assert bag.stamp_from_cdr(data) == 1235 * PERIOD_NS
    assert bag.stamp_from_cdr(serialize_message(JointState())) is None  # unset stamp
    assert bag.stamp_from_cdr(b'\x00\x01') is None


def test_refuses_to_overwrite_and_default_name(tmp_path):
    bag_dir = str(tmp_path / 'run3')
    _write_sample_bag(bag_dir, n=3)
    before = open(os.path.join(bag_dir, 'run3_0.mcap'), 'rb').read()
    with pytest.raises(FileExistsError, match='already exists'):
        bag.BagWriter(bag_dir)
    assert open(os.path.join(bag_dir, 'run3_0.mcap'), 'rb').read() == before
    w = bag.BagWriter(parent_dir=str(tmp_path))
    name = os.path.basename(w.path)
    assert re.fullmatch(r'rosbag2_\d{4}_\d{2}_\d{2}-\d{2}_\d{2}_\d{2}', name)
    assert os.path.basename(w.mcap_path) == name + '_0.mcap'
    info = w.close()
    assert info['message_count'] == 0 and info['topics_with_message_count'] == []


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(ValueError, match='compression'):
        bag.BagWriter(str(tmp_path / 'a'), compression='gzip')
    with pytest.raises(ValueError, match='chunk_size'):
        bag.BagWriter(str(tmp_path / 'b'), chunk_size=0)
    with bag.BagWriter(str(tmp_path / 'c')) as w:
        with pytest.raises(KeyError):
            w.write('/nope', b'\x00\x01\x00\x00', 1)
        w.add_topic('/s', 'std_msgs/msg/String')
        with pytest.raises(ValueError, match='already added'):
            w.add_topic('/s', 'std_msgs/msg/Bool')
        with pytest.raises(ValueError, match='negative'):
            w.write('/s', serialize_message(String()), -1)
        with pytest.raises(LookupError, match='no .msg definition'):
            w.add_topic('/x', 'no_such_msgs/msg/Thing')
        with pytest.raises(ValueError, match='not a ROS 2 message type'):
            w.add_topic('/y', 'String')
    with pytest.raises(ValueError, match='unknown policy'):
        bag.normalize_qos_profile({'reliability': 'sometimes'})


def test_qos_yaml_versions_and_play_offer():
    v8 = '- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n' \
         '    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n' \
         '    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n' \
         '    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false'
    (p,) = bag.parse_qos_profiles(v8)
    assert (p['history'], p['reliability'], p['durability'], p['liveliness']) == \
        ('unknown', 'reliable', 'transient_local', 'automatic')
    assert bag.parse_qos_profiles(bag.serialize_qos_profiles([p])) == [p]
    offer = bag.adapt_offer_to_recorded_offers([p, dict(p, history='keep_all', depth=3)])
    assert (offer['reliability'], offer['durability'], offer['history'], offer['depth']) == \
        ('reliable', 'transient_local', 'keep_last', 10)
    mixed = bag.adapt_offer_to_recorded_offers([p, dict(p, reliability='best_effort')])
    assert mixed == bag.default_qos_profile()
    assert bag.adapt_offer_to_recorded_offers([]) == bag.default_qos_profile()


def test_lz4_and_uncompressed(tmp_path):
    for compression in ('lz4', 'none'):
        bag_dir = str(tmp_path / compression)
        originals = _write_sample_bag(bag_dir, n=50, compression=compression)
        _, summary, _, decoded = _independent_read(os.path.join(bag_dir, f'{compression}_0.mcap'))
        assert {c.compression for c in summary.chunk_indexes} == \
            {'lz4' if compression == 'lz4' else ''}
        assert len(decoded) == sum(len(v) for v in originals.values())


def test_recover_file_cut_mid_chunk(tmp_path):
    bag_dir = str(tmp_path / 'cut')
    _write_sample_bag(bag_dir, n=600, chunk_size=16 * 1024, flush_interval_s=None)
    mcap_path = os.path.join(bag_dir, 'cut_0.mcap')
    _, summary, _, decoded = _independent_read(mcap_path)
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 4
    # Keep 3 whole chunks (and their message indexes), cut the 4th in its middle.
    cut_at = chunks[3].chunk_start_offset + chunks[3].chunk_length // 2
    expected = []  # messages of the first 3 chunks, read with mcap's own stream reader
    with open(mcap_path, 'rb') as f:
        chunk_records = [r for r in StreamReader(f, emit_chunks=True).records
                         if isinstance(r, Chunk)]
    for chunk in chunk_records[:3]:
        expected += [r for r in breakup_chunk(chunk) if isinstance(r, Message)]
    expected.sort(key=lambda m: m.log_time)
    n_expected = len(expected)
    assert n_expected < len(decoded)
    data = open(mcap_path, 'rb').read()
    with open(mcap_path, 'wb') as f:
        f.write(data[:cut_at])
    os.remove(os.path.join(bag_dir, 'metadata.yaml'))
    with pytest.raises(ValueError, match='no summary'):
        bag.BagReader(bag_dir)

    result = bag.recover(bag_dir)
    assert not result.was_complete and result.chunks == 3
    assert result.messages == n_expected
    assert result.bytes_discarded == cut_at - chunks[3].chunk_start_offset
    assert os.path.getsize(result.original_path) == cut_at
    _, summary2, metadata2, decoded2 = _independent_read(mcap_path)
    assert [(d[2].log_time, d[2].data) for d in decoded2] == \
        [(m.log_time, m.data) for m in expected]
    assert any(m.name == 'rosbag2' for m in metadata2)
    info = bag.read_metadata_yaml(bag_dir)
    assert info['message_count'] == summary2.statistics.message_count == n_expected
    assert len(info['topics_with_message_count']) == 5
    # A second recovery finds a complete file and only rewrites the metadata.
    again = bag.recover(bag_dir, keep_original=False)
    assert again.was_complete and again.messages == n_expected


WRITER_SCRIPT = textwrap.dedent("""\
    import sys, time
    from fourwia_bringup import bag
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    w = bag.BagWriter(sys.argv[1], flush_interval_s=0.2)
    w.add_topic('/wheel_speeds', 'sensor_msgs/msg/JointState')
    m = JointState()
    m.name = ['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr']
    i = 0
    t_next = time.monotonic()
    while True:
        m.header.stamp.sec, m.header.stamp.nanosec = divmod((i + 1) * 5_000_000, 10**9)
        m.velocity = [float(i)] * 4
        w.write('/wheel_speeds', serialize_message(m), time.time_ns())
        i += 1
        if i == 100:
            print('running', flush=True)
        t_next += 0.002
        time.sleep(max(0.0, t_next - time.monotonic()))
    """)


def test_recover_after_sigkill(tmp_path):
    bag_dir = str(tmp_path / 'killed')
    env = dict(os.environ, PYTHONPATH=PKG_DIR, PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([sys.executable, '-c', WRITER_SCRIPT, bag_dir], env=env,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'running'
        time.sleep(1.5)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert not os.path.exists(os.path.join(bag_dir, 'metadata.yaml'))
    result = bag.recover(bag_dir)
    assert not result.was_complete and result.chunks >= 3
    _, summary, _, decoded = _independent_read(result.mcap_path)
    values = [d[3].velocity[0] for d in decoded]
    # Every message up to the last complete chunk, none missing or doubled.
    assert values == [float(i) for i in range(len(values))]
    assert len(values) == result.messages >= 300
    stamps = [d[2].publish_time for d in decoded]
    assert stamps == [(i + 1) * 5_000_000 for i in range(len(values))]
    info = bag.read_metadata_yaml(bag_dir)
    assert info['message_count'] == len(values) == summary.statistics.message_count
    assert info['topics_with_message_count'][0]['message_count'] == len(values)


def test_bag_cli_info_and_recover(tmp_path):
    bag_dir = str(tmp_path / 'cli')
    _write_sample_bag(bag_dir, n=20)
    assert bag_cli.main(['info', bag_dir]) == 0
    assert bag_cli.main(['recover', bag_dir]) == 0
    assert bag_cli.main(['info', str(tmp_path / 'missing')]) == 1
    # As the README runs it.
    env = dict(os.environ, PYTHONPATH=PKG_DIR)
    proc = subprocess.run([sys.executable, '-m', 'fourwia_bringup.bag', 'info', bag_dir],
                          env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert 'Messages: 63' in proc.stdout
    assert '/wheel_speeds | sensor_msgs/msg/JointState | 20 msgs' in proc.stdout
