"""Recorder and player as real processes over DDS: exact counts, SIGKILL recovery, replay."""

import json
import os
import signal
import subprocess
import sys
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
import pytest
import rclpy
import rclpy.executors
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fourwia_bringup import bag
from fourwia_bringup.playback import Lockstep, PlayOptions
from fourwia_bringup.recorder import Recorder
from fourwia_bringup.replay import Player, _parse_remap

pytestmark = pytest.mark.graph

PKG_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HELPERS = os.path.join(PKG_DIR, 'test', 'graph_helpers.py')
RELIABLE_VOLATILE = {'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
                     'durability': 'volatile'}


def _domain(offset: int) -> int:
    """A ROS domain per test and pytest process, within Fast DDS's 0..101."""
    return (os.getpid() + 17 * offset) % 100 + 1


def _env(offset: int) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED='1', ROS_DOMAIN_ID=str(_domain(offset)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env['PYTHONPATH'] = PKG_DIR + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _start(args: list, env: dict) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *args], env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _read_line(proc: subprocess.Popen, want: str, timeout_s: float = 30.0,
               stream: str = 'stdout', contains: str = '') -> str:
    """Read lines of a stream until one starts with want and holds contains (a readiness
    signal of a helper or a log line of a node)."""
    deadline = time.monotonic() + timeout_s
    pipe = getattr(proc, stream)
    while time.monotonic() < deadline:
        line = pipe.readline()
        if not line:
            break
        if line.startswith(want) and contains in line:
            return line
    proc.kill()
    raise AssertionError(f'no {want + contains!r} from {proc.args}: {proc.stderr.read()}')


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)


def _decode(mcap_path: str) -> dict:
    """Decode a bag with mcap + mcap_ros2 only: topic -> list of (message, ros message)."""
    out = {}
    with open(mcap_path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, ros_msg in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message, ros_msg))
    return out


def test_recorder_records_exactly_what_was_published(tmp_path):
    n = 400
    env = _env(1)
    bag_dir = str(tmp_path / 'rec')
    summary_json = str(tmp_path / 'summary.json')
    recorder = _start(['-m', 'fourwia_bringup.recorder', '--topics', '/wheel_speeds',
                       '/config', '-o', bag_dir, '--summary-json', summary_json], env)
    publisher = _start([HELPERS, 'pub', str(n), '200', 'config'], env)
    try:
        _read_line(publisher, 'matched')
        result = json.loads(_read_line(publisher, '{'))
        assert result == {'published': n, 'acked': True}
        assert publisher.wait(timeout=20) == 0
        recorder.send_signal(signal.SIGINT)
        out, err = recorder.communicate(timeout=30)
    finally:
        _stop(publisher)
        _stop(recorder)
    assert recorder.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['counts'] == {'/wheel_speeds': n, '/config': 1}

    decoded = _decode(os.path.join(bag_dir, 'rec_0.mcap'))
    samples = decoded['/wheel_speeds']
    assert [m.velocity[0] for _, m in samples] == [float(i) for i in range(n)]
    assert [msg.publish_time for msg, _ in samples] == \
        [(i + 1) * 5_000_000 for i in range(n)]  # header stamps
    log_times = [msg.log_time for msg, _ in samples]
    assert log_times == sorted(log_times)
    assert 1.0 < (log_times[-1] - log_times[0]) / 1e9 < 4.0  # received at ~200 Hz
    assert [m.data for _, m in decoded['/config']] == ['mu=0.8']  # latched, received

    info = bag.read_metadata_yaml(bag_dir)
    assert info['message_count'] == n + 1
    topics = {e['topic_metadata']['name']: e for e in info['topics_with_message_count']}
    assert topics['/wheel_speeds']['message_count'] == n
    (offer,) = topics['/config']['topic_metadata']['offered_qos_profiles']
    assert (offer['reliability'], offer['durability']) == ('reliable', 'transient_local')
    assert topics['/config']['topic_metadata']['type_description_hash'].startswith('RIHS01_')


def test_recorder_killed_is_recovered_up_to_last_chunk(tmp_path):
    env = _env(2)
    bag_dir = str(tmp_path / 'killed')
    recorder = _start(['-m', 'fourwia_bringup.recorder', '--all', '-o', bag_dir,
                       '--flush-interval', '0.2'], env)
    publisher = _start([HELPERS, 'pub', '2000', '200'], env)
    try:
        _read_line(publisher, 'publishing')
        time.sleep(2.0)
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10)
    finally:
        _stop(publisher)
        _stop(recorder)
    assert recorder.returncode == -signal.SIGKILL
    assert not os.path.exists(os.path.join(bag_dir, 'metadata.yaml'))
    result = bag.recover(bag_dir)
    assert not result.was_complete
    decoded = _decode(result.mcap_path)
    assert {'/wheel_speeds', '/rosout'} <= set(decoded)  # --all found the graph's topics
    values = [m.velocity[0] for _, m in decoded['/wheel_speeds']]
    # A gap-free prefix of what was published, ending at most ~a flush interval before the kill.
    assert values == [float(i) for i in range(len(values))]
    assert 200 <= len(values) <= 460
    total = sum(len(v) for v in decoded.values())
    assert bag.read_metadata_yaml(bag_dir)['message_count'] == total == result.messages


def _write_replay_bag(bag_dir: str, n: int, period_ns: int) -> None:
    t0 = 1_765_000_000_000_000_000
    with bag.BagWriter(bag_dir) as w:
        w.add_topic('/wheel_speeds', 'sensor_msgs/msg/JointState', [RELIABLE_VOLATILE])
        w.add_topic('/vehicle_state', 'nav_msgs/msg/Odometry', [RELIABLE_VOLATILE])
        w.add_topic('/torque_cmd', 'std_msgs/msg/Float64MultiArray', [RELIABLE_VOLATILE])
        for i in range(n):
            log_ns = t0 + i * period_ns
            js = JointState(velocity=[float(i)] * 4)
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(log_ns, 10**9)
            odom = Odometry()
            odom.header.stamp = js.header.stamp
            odom.pose.pose.position.x = float(i)
            w.write('/wheel_speeds', serialize_message(js), log_ns)
            w.write('/vehicle_state', serialize_message(odom), log_ns + 1)
            w.write('/torque_cmd', serialize_message(Float64MultiArray(data=[float(i)])),
                    log_ns + 2)


def test_replay_into_subscriber_all_in_order_with_timing(tmp_path):
    n = 300
    env = _env(3)
    bag_dir = str(tmp_path / 'play')
    _write_replay_bag(bag_dir, n, 10_000_000)  # 100 Hz for 3 s
    # The player starts first: it must wait for the subscriber before its first message.
    player = _start(['-m', 'fourwia_bringup.replay', bag_dir, '--rate', '2', '--clock', '50',
                     '--topics', '/wheel_speeds', '/vehicle_state'], env)
    time.sleep(1.0)
    subscriber = _start([HELPERS, 'sub', str(n)], env)
    try:
        out, _ = subscriber.communicate(timeout=40)
        _, perr = player.communicate(timeout=20)
    finally:
        _stop(subscriber)
        _stop(player)
    assert player.returncode == 0, perr
    result = json.loads(out.strip().splitlines()[-1])
    got = result['got']
    assert got['/wheel_speeds'] == [float(i) for i in range(n)]
    assert got['/vehicle_state'] == [float(i) for i in range(n)]
    # 2.99 s of bag at rate 2 -> 1.495 s of wall time.
    assert 1.2 < result['span_s'] < 2.2
    clock = got['/clock']
    t0 = 1_765_000_000_000_000_000
    assert len(clock) >= 20 and clock == sorted(clock)
    assert t0 <= clock[0] and clock[-1] <= t0 + 3_100_000_000


def test_lockstep_feeds_each_sample_after_the_answer(tmp_path):
    n = 60
    env = _env(4)
    bag_dir = str(tmp_path / 'lock')
    _write_replay_bag(bag_dir, n, 1_000_000_000)  # 1 s apart: timing must not matter
    echo = _start([HELPERS, 'echo'], env)
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=_domain(4))
    try:
        _read_line(echo, 'ready')
        # A node of the test's own, for the condition variant below (created early so that
        # it is matched with the echo node's publisher before any answer is sent).
        watcher = Node('watcher', context=context)
        answered = []
        watcher.create_subscription(
            JointState, '/answer',
            lambda m: answered.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        options = PlayOptions(topics=['/wheel_speeds', '/torque_cmd'],
                              remap={'/wheel_speeds': '/sample'}, wait_topics=['/wheel_speeds'])
        lockstep = Lockstep(trigger_topics=['/wheel_speeds'], ack_topic='/answer',
                            ack_type='sensor_msgs/msg/JointState', timeout_s=5.0)
        player = Player(bag_dir, options, lockstep, context=context)
        start = time.monotonic()
        result = player.play()
        elapsed = time.monotonic() - start
        player.destroy_node()

        # Same pattern with a caller's condition: the test's node must have seen the answer
        # with the trigger's stamp. First take the answers of the first pass.
        drain = rclpy.executors.SingleThreadedExecutor(context=context)
        drain.add_node(watcher)
        deadline = time.monotonic() + 10.0
        while len(answered) < n and time.monotonic() < deadline:
            drain.spin_once(timeout_sec=0.05)
        drain.remove_node(watcher)
        assert len(answered) == n
        answered.clear()
        player2 = Player(bag_dir, PlayOptions(topics=['/wheel_speeds'],
                                              remap={'/wheel_speeds': '/sample'}),
                         Lockstep(condition=lambda m: m.publish_time_ns in answered,
                                  timeout_s=5.0),
                         node_name='player2', context=context)
        player2.executor.add_node(watcher)
        result2 = player2.play()
        player2.destroy_node()
        watcher.destroy_node()
        out, _ = echo.communicate(timeout=30)
    finally:
        _stop(echo)
        rclpy.try_shutdown(context=context)
    assert result.published == {'/wheel_speeds': n, '/torque_cmd': n}
    assert result.lockstep_timeouts == 0 and result.unmatched_topics == []
    assert elapsed < 20.0  # the bag spans 59 s
    assert result2.published == {'/wheel_speeds': n} and result2.lockstep_timeouts == 0
    assert answered == [msg.publish_time_ns for msg in bag.BagReader(bag_dir).messages(
        topics=['/wheel_speeds'])]
    seen = json.loads(out.strip().splitlines()[-1])['seen']
    assert seen == [float(i) for i in range(n)] * 2


def test_cli_refuses_existing_output(tmp_path):
    bag_dir = tmp_path / 'exists'
    bag_dir.mkdir()
    proc = subprocess.run([sys.executable, '-m', 'fourwia_bringup.recorder', '--all', '-o',
                           str(bag_dir)], env=_env(5), capture_output=True, text=True,
                          timeout=30)
    assert proc.returncode == 2
    assert 'already exists' in proc.stderr
    assert list(bag_dir.iterdir()) == []


def test_recorder_node_in_process_with_declared_type(tmp_path):
    """The Recorder API: a topic declared up front is recorded from its first message."""
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=_domain(6))
    try:
        recorder = Recorder(str(tmp_path / 'inproc'),
                            topic_types={'/wheel_speeds': 'sensor_msgs/msg/JointState'},
                            context=context)
        assert recorder.subscribed_topics == ['/wheel_speeds']
        talker = Node('talker', context=context)
        pub = talker.create_publisher(JointState, '/wheel_speeds', 10)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(recorder)
        executor.add_node(talker)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        for i in range(50):
            msg = JointState(velocity=[float(i)] * 4)
            msg.header.stamp.sec = i + 1
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.0)
        deadline = time.monotonic() + 10.0
        while recorder.received_count < 50 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        info = recorder.close()
        assert recorder.message_counts == {'/wheel_speeds': 50}
        executor.shutdown()
        talker.destroy_node()
        recorder.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    (entry,) = info['topics_with_message_count']
    assert entry['message_count'] == 50
    # The channel was added at the first message, with the publisher's offered QoS.
    (offer,) = entry['topic_metadata']['offered_qos_profiles']
    assert offer['reliability'] == 'reliable' and offer['durability'] == 'volatile'
    decoded = _decode(os.path.join(recorder.bag_path, 'inproc_0.mcap'))
    assert [m.velocity[0] for _, m in decoded['/wheel_speeds']] == [float(i) for i in range(50)]
    assert [msg.publish_time for msg, _ in decoded['/wheel_speeds']] == \
        [(i + 1) * 10**9 for i in range(50)]


def test_player_start_offset_loops_rate_and_bad_options(tmp_path):
    bag_dir = str(tmp_path / 'opts')
    _write_replay_bag(bag_dir, 100, 10_000_000)  # 0.99 s of bag
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=_domain(7))
    try:
        options = PlayOptions(rate=4.0, start_offset_s=0.5, loops=2,
                              wait_for_subscribers=False, topics=['/wheel_speeds'])
        player = Player(bag_dir, options, context=context)
        start = time.monotonic()
        result = player.play()
        elapsed = time.monotonic() - start
        player.destroy_node()
        with pytest.raises(ValueError, match='rate'):
            Player(bag_dir, PlayOptions(rate=0.0), context=context)
        with pytest.raises(ValueError, match='not in the bag'):
            Player(bag_dir, PlayOptions(topics=['/nope']), context=context)
        with pytest.raises(ValueError, match='also played'):
            Player(bag_dir, PlayOptions(topics=['/wheel_speeds']),
                   Lockstep(ack_topic='/wheel_speeds'), context=context)
        with pytest.raises(ValueError, match='ack_topic or a condition'):
            Player(bag_dir, PlayOptions(), Lockstep(), context=context)
    finally:
        rclpy.try_shutdown(context=context)
    assert result.published == {'/wheel_speeds': 2 * 50} and result.loops == 2
    # Two passes of 0.49 s of bag at rate 4: ~0.25 s of wall time.
    assert 0.2 < elapsed < 2.0


def test_recorder_cli_declared_type_and_custom_data(tmp_path):
    """--type TOPIC=TYPE subscribes before any publisher; --custom-data lands in metadata.yaml.

    (TOPIC:=TYPE cannot work on a command line: rcl takes a bare 'a:=b' as a remap rule.)
    """
    env = _env(8)
    bag_dir = str(tmp_path / 'declared')
    recorder = _start(['-m', 'fourwia_bringup.recorder', '--type',
                       '/wheel_speeds=sensor_msgs/msg/JointState', '-o', bag_dir,
                       '--custom-data', 'run={"scenario": "j-turn"}', 'note=a=b'], env)
    publisher = _start([HELPERS, 'pub', '50', '200', 'gate'], env)
    try:
        _read_line(publisher, 'matched')
        # the recorder's reader has matched the publisher too: nothing sent is lost
        _read_line(recorder, '', timeout_s=30.0, stream='stderr',
                   contains='/wheel_speeds: matched 1 publisher(s)')
        publisher.stdin.write('go\n')
        publisher.stdin.flush()
        assert json.loads(_read_line(publisher, '{')) == {'published': 50, 'acked': True}
        assert publisher.wait(timeout=20) == 0
        recorder.send_signal(signal.SIGINT)
        out, err = recorder.communicate(timeout=30)
    finally:
        _stop(publisher)
        _stop(recorder)
    assert recorder.returncode == 0, err
    assert json.loads(out.strip().splitlines()[-1])['counts'] == {'/wheel_speeds': 50}
    info = bag.read_metadata_yaml(bag_dir)
    assert info['custom_data'] == {'run': '{"scenario": "j-turn"}', 'note': 'a=b'}
    bad = subprocess.run([sys.executable, '-m', 'fourwia_bringup.recorder', '--type',
                          'no_type_here', '-o', str(tmp_path / 'bad')], env=env,
                         capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and 'TOPIC=TYPE' in bad.stderr


def test_player_duration_given_order_and_remap_syntax(tmp_path):
    bag_dir = str(tmp_path / 'order')
    _write_replay_bag(bag_dir, 100, 10_000_000)
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=_domain(9))
    try:
        player = Player(bag_dir, PlayOptions(rate=4.0, duration_s=0.25, wait_for_subscribers=False,
                                             topics=['/wheel_speeds']), context=context)
        result = player.play()            # log times 0, 10, ..., 240 ms: 25 messages
        player.destroy_node()
        reader = bag.BagReader(bag_dir)
        chosen = list(reader.messages(topics=['/wheel_speeds']))[:5][::-1]
        sink = Node('sink', context=context)
        got = []
        sink.create_subscription(JointState, '/wheel_speeds',
                                 lambda m: got.append(m.velocity[0]),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        player = Player(bag_dir, PlayOptions(topics=['/wheel_speeds']),
                        Lockstep(condition=lambda m: deserialize_message(
                            m.data, JointState).velocity[0] in got),
                        context=context)
        player.executor.add_node(sink)
        result2 = player.play(chosen)      # in the given (reversed) order, each answered
        with pytest.raises(ValueError, match='not played'):
            player.play(list(reader.messages(topics=['/torque_cmd']))[:1])
        player.destroy_node()
        sink.destroy_node()
        with pytest.raises(ValueError, match='duration'):
            PlayOptions(duration_s=0.0).validate()
    finally:
        rclpy.try_shutdown(context=context)
    assert result.published == {'/wheel_speeds': 25}
    assert result2.published == {'/wheel_speeds': 5} and result2.lockstep_timeouts == 0
    assert got == [4.0, 3.0, 2.0, 1.0, 0.0]
    assert _parse_remap(['/a=/b', '/c:=/d']) == {'/a': '/b', '/c': '/d'}
    with pytest.raises(ValueError, match='FROM=TO'):
        _parse_remap(['/a'])


def test_recorder_regex_records_one_namespace_of_two(tmp_path):
    """--regex (as ros2 bag record --regex): a namespaced run's recorder takes only its own
    topics and /diagnostics, though another graph publishes the same names beside them."""
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=_domain(10))
    try:
        recorder = Recorder(str(tmp_path / 'ns'), record_all=True,
                            regex=r'^(/car1/.*|/diagnostics)$', context=context,
                            discovery_period_s=0.05)
        talker = Node('talker', context=context)
        pubs = {t: talker.create_publisher(JointState, t, 10)
                for t in ('/car1/wheel_states', '/car2/wheel_states', '/wheel_states',
                          '/diagnostics', '/car10/wheel_states')}
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(recorder)
        executor.add_node(talker)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and (
                pubs['/car1/wheel_states'].get_subscription_count() < 1
                or pubs['/diagnostics'].get_subscription_count() < 1):
            executor.spin_once(timeout_sec=0.02)
        for _ in range(20):   # time for a wrong subscription to appear too
            executor.spin_once(timeout_sec=0.02)
        for pub in pubs.values():
            pub.publish(JointState(velocity=[1.0]))
        deadline = time.monotonic() + 10.0
        while recorder.received_count < 2 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        assert recorder.subscribed_topics == ['/car1/wheel_states', '/diagnostics']
        recorder.close()
        assert recorder.message_counts == {'/car1/wheel_states': 1, '/diagnostics': 1}
        executor.shutdown()
        talker.destroy_node()
        recorder.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    with pytest.raises(ValueError, match='regex'):
        Recorder(str(tmp_path / 'bad'), regex='(', context=rclpy.context.Context())
