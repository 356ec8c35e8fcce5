"""The hot path's fixed-layout encoders (fourwia_ros.cdr.Template, fourwia_ros.messages
.WireEncoder): the same bytes as fourwia_ros.cdr's encoder of the same message (which the
test_cdr tests hold to rclpy's serialization), read back by rclpy as that message, and the
bytes of the node's message objects of fourwia_ros.messages.

(rclpy's serialize_message leaves the padding after a string uninitialised, so its bytes are
compared through rclpy's deserialization, not byte for byte.)"""

import math
import random

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState

from fourwia_model.contracts import SensorSample
from fourwia_msgs.msg import ControllerStatus, FaultDiagnosis, PlantTruth
from fourwia_ros import messages as m
from fourwia_ros.cdr import CdrError, Template, codec_for

NAMES = ['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr', 'front_steer']


def joint_state(sec, nsec, frame, names, position, velocity, effort):
    msg = JointState(name=names, position=position, velocity=velocity, effort=effort)
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
    return msg


@pytest.mark.parametrize('frame', ['', 'a', 'base_link', 'car1/base_link', 'é✓x'])
@pytest.mark.parametrize('n', [0, 1, 4, 5])
def test_joint_state_template_is_rclpy_bytes(frame, n):
    """Every frame-name length (alignment after the string) and sequence length, NaN too."""
    rng = random.Random(n * 31 + len(frame))
    names = NAMES[:n]
    t = Template(JointState, ('header.stamp.sec', 'header.stamp.nanosec', 'position',
                              'velocity', 'effort'),
                 {'header.frame_id': frame, 'name': names},
                 {'position': n, 'velocity': n, 'effort': n})
    for _ in range(20):
        values = [[rng.uniform(-1e3, 1e3) for _ in range(n)] for _ in range(3)]
        if n:
            values[2][-1] = rng.choice([math.nan, math.inf, -0.0, 1e-300])
        sec, nsec = rng.randrange(2**31), rng.randrange(10**9)
        msg = joint_state(sec, nsec, frame, names, *values)
        data = t.pack(sec, nsec, *values)
        assert data == codec_for(JointState).encode(msg)
        back = deserialize_message(data, JointState)
        assert back.header == msg.header and back.name == names
        for key, want in zip(('position', 'velocity', 'effort'), values):
            assert np.array_equal(getattr(back, key), want, equal_nan=True)


def test_fixed_values_and_defaults():
    """Fields not named keep the message default; fixed ones their constant."""
    t = Template(Imu, ('linear_acceleration.x',),
                 {'header.frame_id': 'imu', 'orientation_covariance': [-1.0] + [0.0] * 8})
    msg = Imu()
    msg.header.frame_id = 'imu'
    msg.orientation_covariance[0] = -1.0
    msg.linear_acceleration.x = 2.5
    assert t.pack(2.5) == codec_for(Imu).encode(msg)
    assert deserialize_message(t.pack(2.5), Imu) == msg
    assert t.fields == ('linear_acceleration.x',)


def test_every_node_message_type_against_codec():
    """Templates of the other types the nodes send: random values, compared with rclpy."""
    rng = random.Random(7)
    for cls, fixed in ((FaultDiagnosis, {'header.frame_id': 'base_link'}),
                       (PlantTruth, {'header.frame_id': 'base_link'}),
                       (ControllerStatus, {'header.frame_id': 'base_link', 'mode': 'ftc',
                                           'fallback': 'held'})):
        names = [f for f in cls.get_fields_and_field_types()
                 if f not in ('header', 'mode', 'fallback')]
        t = Template(cls, names, fixed)
        for _ in range(10):
            msg = cls()
            msg.header.frame_id = 'base_link'
            if cls is ControllerStatus:
                msg.mode, msg.fallback = 'ftc', 'held'
            values = []
            for name in names:
                cur = getattr(msg, name)
                ftype = cls.get_fields_and_field_types()[name]
                if ftype.startswith('boolean'):
                    v = ([rng.random() < 0.5 for _ in cur] if '[' in ftype
                         else rng.random() < 0.5)
                elif ftype.startswith(('uint8', 'int8', 'int32')):
                    v = ([rng.randrange(4) for _ in cur] if '[' in ftype
                         else rng.randrange(-1, 4))
                else:
                    v = ([rng.uniform(-9, 9) for _ in cur] if '[' in ftype
                         else rng.uniform(-9, 9))
                setattr(msg, name, v)
                values.append(v)
            data = t.pack(*values)
            assert data == codec_for(cls).encode(msg)
            assert deserialize_message(data, cls) == msg


def test_bad_templates_and_values_are_refused():
    with pytest.raises(ValueError, match='no field'):
        Template(JointState, ('header.stamp.secs',))
    with pytest.raises(ValueError, match='needs its length'):
        Template(JointState, ('effort',))
    with pytest.raises(ValueError, match='string must be fixed'):
        Template(JointState, ('header.frame_id',))
    t = Template(JointState, ('effort',), lengths={'effort': 4})
    with pytest.raises(CdrError):
        t.pack([1.0, 2.0])                     # wrong length: nothing is sent
    with pytest.raises(CdrError):
        t.pack(['a'] * 4)
    with pytest.raises(CdrError):
        t.pack()


def sample(applied=None) -> SensorSample:
    return SensorSample(t_s=1.235, omega_radps=np.array([33.0, 33.1, 33.2, 33.3]),
                        vx_mps=11.0, vy_mps=-0.1, yaw_rate_radps=0.2, ax_mps2=0.5,
                        ay_mps2=2.0, delta_rad=0.05, x_m=10.0, y_m=-1.0, psi_rad=0.3,
                        applied_torque_nm=applied)


def encoded(msg) -> bytes:
    return codec_for(type(msg).msg_class).encode(msg)


@pytest.mark.parametrize('applied', [None, np.array([90.0, 91.5, 0.0, 300.0])])
@pytest.mark.parametrize('frames', [('base_link', 'odom'), ('car1/base_link', 'car1/odom')])
def test_wire_encoder_is_the_message_objects_bytes(applied, frames):
    """What the nodes publish now = what they published as message objects before."""
    enc = m.WireEncoder(*frames)
    s = sample(applied)
    t_ns = 1_235_000_001
    new = lambda cls: codec_for(cls).new()     # noqa: E731
    old = m.encode_sensors(s, t_ns, [0.1, 0.2, 0.3, 0.4], frame_id=frames[0], new=new,
                           odom_frame=frames[1])
    assert enc.sensors(s, t_ns, [0.1, 0.2, 0.3, 0.4]) == tuple(encoded(x) for x in old)
    old_cmd = m.encode_command([1.0, -2.0, 3.5, 300.0], t_ns, new=new)    # base_link
    assert enc.command([1.0, -2.0, 3.5, 300.0], t_ns) == encoded(old_cmd)


def test_clock_and_reference():
    from rosgraph_msgs.msg import Clock

    from fourwia_msgs.msg import DriverReference

    enc = m.WireEncoder('car1/base_link')
    clock = Clock()
    clock.clock = m.ns_to_stamp(3_000_000_007)
    assert enc.clock(3_000_000_007) == codec_for(Clock).encode(clock)
    ref = DriverReference(desired_speed=12.5, road_wheel_angle=-0.01, corrective_angle=0.002)
    ref.header.stamp = m.ns_to_stamp(5)
    ref.header.frame_id = 'car1/base_link'
    assert enc.reference(5, 12.5, -0.01, 0.002) == codec_for(DriverReference).encode(ref)


def test_odometry_orientation_is_the_yaw():
    data = m.WireEncoder().sensors(sample(), 5, [0.0] * 4)[1]
    odom = codec_for(Odometry).decode(data)
    assert m.quaternion_to_yaw(odom.pose.pose.orientation) == pytest.approx(0.3, abs=1e-15)


def test_status_layouts_are_bounded():
    enc = m.WireEncoder()
    values = {'reference': [0.0] * 3, 'sliding_surface': [0.0] * 3, 'virtual_control': [0.0] * 3,
              'achieved': [0.0] * 3, 'allocation_residual': 0.0, 'gains_used': [0.0] * 4,
              'solver_iterations': 3, 'solve_time': 1e-5, 'safe_mode': False,
              'diagnosis_age': 0.005}
    for i in range(enc.STATUS_LAYOUTS + 5):
        data = enc.status(10, 'ftc', f'reason {i}', values)
        assert codec_for(ControllerStatus).decode(data).fallback == f'reason {i}'
    assert len(enc._status) == enc.STATUS_LAYOUTS


# ---------------------------------------------------------------- the fast readers

def _slow(part: str, data: bytes, cls):
    """The general way: view, stamp check, decode_* (None when refused)."""
    from fourwia_ros import gate as g

    view = codec_for(cls).decode(data)
    try:
        t_ns = g.check_stamp(view.header.stamp)
        if part == 'reference':
            return t_ns, m.decode_reference(view)
        if part == 'command':
            return t_ns, m.decode_command(view)
        return t_ns, m.decode_part(part, view)
    except g.InvalidInputError:
        return None


def _same(a, b) -> bool:
    if isinstance(a, (tuple, list)) or isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b, equal_nan=True) and np.asarray(a).dtype == np.asarray(b).dtype
    return a is b or a == b or (a != a and b != b)


def _messages(rng: random.Random, frames):
    """(part, msg type, bytes) of sensor samples and commands: mostly good, some with a bad
    value, another layout, other names, a bad stamp."""
    enc = m.WireEncoder(*frames)
    for k in range(400):
        bad = rng.random() < 0.4
        omega = np.array([rng.uniform(-50, 50) for _ in range(4)])
        s = SensorSample(t_s=k * 0.005, omega_radps=omega, vx_mps=rng.uniform(-30, 30),
                         vy_mps=rng.uniform(-2, 2), yaw_rate_radps=rng.uniform(-1, 1),
                         ax_mps2=rng.uniform(-9, 9), ay_mps2=rng.uniform(-9, 9),
                         delta_rad=rng.uniform(-0.5, 0.5), x_m=rng.uniform(-1e3, 1e3),
                         y_m=rng.uniform(-1e3, 1e3), psi_rad=rng.uniform(-7, 7),
                         applied_torque_nm=(None if rng.random() < 0.3 else
                                            np.array([rng.uniform(-400, 400) for _ in range(4)])))
        if bad:
            field = rng.choice(['omega', 'vx', 'yaw', 'ax', 'delta', 'applied'])
            value = rng.choice([math.nan, math.inf, 1e4, -1e300, 501.0])
            if field == 'omega':
                s.omega_radps[rng.randrange(4)] = value
            elif field == 'applied' and s.applied_torque_nm is not None:
                s.applied_torque_nm[rng.randrange(4)] = rng.choice([math.nan, 1e6, -math.inf])
            elif field != 'applied':
                setattr(s, {'vx': 'vx_mps', 'yaw': 'yaw_rate_radps', 'ax': 'ax_mps2',
                            'delta': 'delta_rad'}[field], value)
        t_ns = int(1e9) * rng.randrange(3) + k * 5_000_000
        js, odom, imu = enc.sensors(s, t_ns, [rng.uniform(0, 6) for _ in range(4)])
        yield 'wheel_states', JointState, js
        yield 'odom', Odometry, odom
        yield 'imu', Imu, imu
        torque = [rng.uniform(-300, 300) for _ in range(4)]
        if bad:
            torque[rng.randrange(4)] = rng.choice([math.nan, 6000.0, -math.inf])
        yield 'command', JointState, enc.command(torque, t_ns)
        from fourwia_msgs.msg import DriverReference

        yield 'reference', DriverReference, enc.reference(
            t_ns, rng.choice([12.0, 150.0, math.nan]) if bad else 12.0, rng.uniform(-0.8, 0.8),
            0.0)
        if rng.random() < 0.05:      # another layout: other joint names, a negative stamp
            view = codec_for(JointState).decode(js)
            view.name = list(reversed(view.name))
            yield 'wheel_states', JointState, codec_for(JointState).encode(view)
            view.name = list(reversed(view.name))
            view.header.stamp.sec = -1
            yield 'wheel_states', JointState, codec_for(JointState).encode(view)


@pytest.mark.parametrize('frames', [('base_link', 'odom'), ('car2/base_link', 'car2/odom')])
def test_fast_readers_agree_with_the_general_way(frames):
    """Every message the fast path takes gives exactly the general way's stamp and value
    (a refused one is never taken); a good message of a layout it has learnt is never left
    to the general way."""
    rng = random.Random(11)
    readers = {p: m.FastReader(p) for p in ('wheel_states', 'odom', 'imu', 'reference',
                                             'command')}
    good_left = taken = 0
    for part, cls, data in _messages(rng, frames):
        reader = readers[part]
        slow = _slow(part, data, cls)
        fast = reader.read(data)
        if fast is not None:
            taken += 1
            assert slow is not None, (part, fast)
            assert fast.t_ns == slow[0] and _same(fast.value, slow[1]), (part, fast, slow)
        else:
            if slow is not None and reader._layouts:
                view = codec_for(cls).decode(data)
                names = list(getattr(view, 'name', []))
                good_left += names in ([], list(m.SENSOR_JOINTS), list(m.WHEEL_JOINTS)) and \
                    any(layout.unpack(data) is not None for layout in reader._layouts)
            reader.learn(codec_for(cls).decode(data))
    assert good_left == 0            # a good message of a learnt layout never goes slow
    assert taken > 1000 and all(r.fast for r in readers.values())
    # reversed joint names or a big-endian copy: never the fast path
    assert len(readers['wheel_states']._layouts) <= 2


def test_fast_reader_layouts_are_bounded():
    reader = m.FastReader('imu')
    for k in range(40):
        msg = Imu()
        msg.header.frame_id = f'frame{k}'
        reader.learn(codec_for(Imu).decode(codec_for(Imu).encode(msg)))
    assert len(reader._layouts) == reader.MAX_LAYOUTS
    with pytest.raises(KeyError):
        m.FastReader('unknown')
