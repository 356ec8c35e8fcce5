"""fourwia_ros.cdr against rclpy's own serialization, on each message type the nodes exchange."""

import math
import random

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from fourwia_msgs.msg import ControllerStatus, DriverReference, FaultDiagnosis, PlantTruth
from fourwia_ros.cdr import CdrError, codec_for

TYPES = (JointState, Odometry, Imu, Clock, DriverReference, PlantTruth, FaultDiagnosis,
         ControllerStatus)
WORDS = ('', 'a', 'base_link', 'odom', 'wheel_fl', 'front_steer', 'é✓', 'x' * 13)


def _randomise(msg, rng: random.Random):
    """Fill every field of a message with random values (strings and sequence lengths too)."""
    for name, ftype in msg.get_fields_and_field_types().items():
        cur = getattr(msg, name)
        if '/' in ftype and not ftype.startswith('sequence'):
            _randomise(cur, rng)
        elif ftype == 'string':
            setattr(msg, name, rng.choice(WORDS))
        elif ftype == 'sequence<string>':
            setattr(msg, name, [rng.choice(WORDS[1:]) for _ in range(rng.randrange(7))])
        elif ftype == 'sequence<double>':
            setattr(msg, name, [rng.uniform(-1e3, 1e3) for _ in range(rng.randrange(7))])
        elif ftype.startswith('double['):
            setattr(msg, name, [rng.uniform(-1e3, 1e3) for _ in range(len(cur))])
        elif ftype.startswith('uint8['):
            setattr(msg, name, [rng.randrange(256) for _ in range(len(cur))])
        elif ftype.startswith('boolean['):
            setattr(msg, name, [rng.random() < 0.5 for _ in range(len(cur))])
        elif ftype == 'double':
            setattr(msg, name, rng.choice([rng.uniform(-1e6, 1e6), 0.0, math.inf, 1e-300]))
        elif ftype == 'boolean':
            setattr(msg, name, rng.random() < 0.5)
        elif ftype == 'int8':
            setattr(msg, name, rng.randrange(-128, 128))
        elif ftype == 'int32':
            setattr(msg, name, rng.randrange(-2**31, 2**31))
        elif ftype == 'uint32':
            setattr(msg, name, rng.randrange(2**32))
        else:
            raise AssertionError(f'test does not fill {ftype}')
    return msg


@pytest.mark.parametrize('cls', TYPES, ids=lambda c: c.__name__)
def test_encode_and_decode_agree_with_rclpy(cls):
    codec = codec_for(cls)
    rng = random.Random(cls.__name__)
    for _ in range(200):
        msg = _randomise(cls(), rng)
        wire = serialize_message(msg)
        # our bytes deserialise (rclpy, C) to the same message
        assert deserialize_message(codec.encode(msg), cls) == msg
        view = codec.decode(wire)
        # the view holds the same values: encoding it gives bytes rclpy reads as the message
        assert deserialize_message(codec.encode(view), cls) == msg
        # byte for byte equal to rclpy's up to our length (rclpy leaves padding bytes
        # uninitialised and may append a few): compare with padding zeroed on both sides
        ours = codec.encode(view)
        assert len(wire) >= len(ours)
        assert codec.encode(codec.decode(wire[:len(ours)])) == ours
        # big-endian input decodes to the same view
        assert codec.decode(codec.encode(msg, big_endian=True)) == view


def test_view_fields_read_like_the_message():
    js = JointState(name=['wheel_fl', 'front_steer'], position=[0.5, -0.1],
                    velocity=[20.0, 0.0], effort=[])
    js.header.stamp = Time(sec=12, nanosec=345)
    js.header.frame_id = 'base_link'
    view = codec_for(JointState).decode(serialize_message(js))
    assert (view.header.stamp.sec, view.header.stamp.nanosec) == (12, 345)
    assert view.header.frame_id == 'base_link'
    assert view.name == ['wheel_fl', 'front_steer'] and view.position == [0.5, -0.1]
    assert view.velocity == [20.0, 0.0] and view.effort == []
    odom = Odometry()
    odom.pose.pose.position.x = 3.25
    odom.pose.pose.orientation.w = 1.0
    odom.twist.twist.angular.z = -0.5
    ov = codec_for(Odometry).decode(serialize_message(odom))
    assert ov.pose.pose.position.x == 3.25 and ov.pose.pose.orientation.w == 1.0
    assert ov.twist.twist.angular.z == -0.5 and len(ov.pose.covariance) == 36
    fd = FaultDiagnosis(faulty=[False, False, False, True], isolated_wheel=3)
    fv = codec_for(FaultDiagnosis).decode(serialize_message(fd))
    assert fv.faulty == (False, False, False, True) and fv.isolated_wheel == 3


def test_new_gives_the_default_message():
    for cls in TYPES:
        codec = codec_for(cls)
        assert deserialize_message(codec.encode(codec.new()), cls) == cls()


@pytest.mark.parametrize('cls', TYPES, ids=lambda c: c.__name__)
def test_truncated_or_foreign_bytes_are_refused(cls):
    codec = codec_for(cls)
    wire = codec.encode(_randomise(cls(), random.Random(1)))
    for cut in range(0, len(wire) - 1, max(1, len(wire) // 25)):
        with pytest.raises(CdrError):
            codec.decode(wire[:cut])
    with pytest.raises(CdrError):
        codec.decode(b'\x00\x02\x00\x00' + wire[4:])      # an XCDR2 encapsulation: refused


def test_bad_strings_and_values_are_refused():
    codec = codec_for(JointState)
    wire = bytearray(codec.encode(JointState(name=['abc'])))
    # header.frame_id '' is at offset 12: length 1, then its NUL at 16; break the NUL
    assert wire[12:17] == b'\x01\x00\x00\x00\x00'
    wire[16] = 0x41
    with pytest.raises(CdrError, match='bad string'):
        codec.decode(bytes(wire))
    wire = bytearray(codec.encode(JointState(name=['abc'])))
    wire[12:16] = (10**6).to_bytes(4, 'little')            # a length past the end
    with pytest.raises(CdrError):
        codec.decode(bytes(wire))
    view = codec_for(FaultDiagnosis).new()
    view.k_hat = (1.0, 2.0)                                 # double[4] with two values
    with pytest.raises(CdrError, match='cannot encode'):
        codec_for(FaultDiagnosis).encode(view)
    view = codec_for(DriverReference).new()
    view.desired_speed = 'fast'
    with pytest.raises(CdrError, match='cannot encode'):
        codec_for(DriverReference).encode(view)
