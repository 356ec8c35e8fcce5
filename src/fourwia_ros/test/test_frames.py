"""fourwia_ros.frames and fourwia_model.urdf: /tf bytes, wheel frames, the robot description."""

import json
import math
import os
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import TransformStamped
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from tf2_msgs.msg import TFMessage

from fourwia_model.params import VehicleParams, load_vehicle_params
from fourwia_model.urdf import moving_joints, packaged_urdf_path, vehicle_urdf
from fourwia_ros.base_node import FourwiaNode
from fourwia_ros.frames import (
    FrameBroadcaster,
    TfEncoder,
    Transform,
    encode_tf_message,
    wheel_transforms,
)
from fourwia_ros.messages import SENSOR_JOINTS, STEER_JOINT, WHEEL_JOINTS
from fourwia_ros.params import ParameterError

# RIHS01 hash of tf2_msgs/msg/TFMessage in ROS 2 Jazzy, as the rosbags library (an
# implementation independent of rosidl) computes it from its Jazzy type store
# (Typestore.hash_rihs01, rosbags 0.11.9, checked 2026-12-16).
UPSTREAM_TFMESSAGE_HASH = \
    'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'


def _plain(tf: TransformStamped) -> tuple:
    t, r = tf.transform.translation, tf.transform.rotation
    return (tf.header.stamp.sec, tf.header.stamp.nanosec, tf.header.frame_id,
            tf.child_frame_id, (t.x, t.y, t.z), (r.x, r.y, r.z, r.w))


def test_tf2_msgs_has_the_upstream_type_hash():
    path = os.path.join(get_package_share_directory('tf2_msgs'), 'msg', 'TFMessage.json')
    with open(path, encoding='utf-8') as f:
        hashes = {h['type_name']: h['hash_string'] for h in json.load(f)['type_hashes']}
    assert hashes['tf2_msgs/msg/TFMessage'] == UPSTREAM_TFMESSAGE_HASH


def _planar(x, y, yaw):
    return (x, y, 0.0, 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def test_fixed_layout_bytes_decode_as_tfmessage():
    enc = TfEncoder([('odom', 'base_link')])
    msg = deserialize_message(enc.encode(12_345_000_001, [_planar(1.5, -2.0, 0.3)]), TFMessage)
    (tf,) = msg.transforms
    assert _plain(tf)[:4] == (12, 345_000_001, 'odom', 'base_link')
    t, r = tf.transform.translation, tf.transform.rotation
    assert (t.x, t.y, t.z) == (1.5, -2.0, 0.0)
    assert math.atan2(2 * r.w * r.z, 1 - 2 * r.z * r.z) == pytest.approx(0.3, abs=1e-12)
    assert r.x == r.y == 0.0 and r.z * r.z + r.w * r.w == pytest.approx(1.0)
    # several transforms with names of every length mod 4 (padding to the 8-aligned doubles)
    pairs = [('o' * n, f'c{n}' * n) for n in range(1, 9)]
    poses = [(n, -n, 0.5, 0.0, 0.0, 0.0, 1.0) for n in range(1, 9)]
    msg = deserialize_message(TfEncoder(pairs).encode(7_000_000_005, poses), TFMessage)
    assert [_plain(t) for t in msg.transforms] == [
        (7, 5, p, c, (float(n), float(-n), 0.5), (0.0, 0.0, 0.0, 1.0))
        for (p, c), n in zip(pairs, range(1, 9))]
    with pytest.raises(ValueError):
        TfEncoder(pairs).encode(0, poses[:-1])          # one pose per transform


def test_encode_many_transforms_and_refusals():
    tfs = [Transform(7_000_000_000 + i, 'b' * (i + 1), f'child_{i}', (i, -i, 0.5),
                     (0.0, 0.0, 0.0, 1.0)) for i in range(5)]
    msg = deserialize_message(encode_tf_message(tfs), TFMessage)
    assert [_plain(t) for t in msg.transforms] == [
        (7, i, 'b' * (i + 1), f'child_{i}', (float(i), float(-i), 0.5), (0.0, 0.0, 0.0, 1.0))
        for i in range(5)]
    assert deserialize_message(encode_tf_message([]), TFMessage).transforms == []
    with pytest.raises(ValueError, match='non-finite'):
        encode_tf_message([Transform(0, 'a', 'b', (math.nan, 0, 0), (0, 0, 0, 1))])
    with pytest.raises(ValueError, match='non-finite'):
        TfEncoder([('odom', 'base_link')]).encode(0, [_planar(0.0, math.inf, 0.0)])


def test_wheel_frames_from_the_vehicle_geometry():
    p = VehicleParams(l_f_m=1.1, l_r_m=1.4, l_s_m=0.75, r_eff_m=0.3)
    tfs = wheel_transforms(p, 'car1/base_link', 'car1/')
    assert [t.child for t in tfs] == [f'car1/wheel_{w}_hub' for w in ('fl', 'fr', 'rl', 'rr')]
    assert {t.parent for t in tfs} == {'car1/base_link'}
    assert [t.translation for t in tfs] == [(1.1, 0.75, 0.3), (1.1, -0.75, 0.3),
                                            (-1.4, 0.75, 0.3), (-1.4, -0.75, 0.3)]


def _joints(root):
    return {j.get('name'): j for j in root.iter('joint')}


def test_urdf_joints_match_the_joint_states_and_dimensions_the_params():
    with open(packaged_urdf_path(), encoding='utf-8') as f:
        text = f.read()
    p = load_vehicle_params()
    assert text == vehicle_urdf(p), 'urdf/fourwia.urdf is stale: regenerate it from ' \
        'fourwia_model.urdf.vehicle_urdf()'
    root = ET.fromstring(text)
    joints = _joints(root)
    links = {link.get('name') for link in root.iter('link')}
    # every JointState name of wheel_states / wheel_torque_cmd is a joint of the description
    assert set(SENSOR_JOINTS) <= set(joints)
    for name in WHEEL_JOINTS:
        assert joints[name].get('type') == 'continuous'
        assert joints[name].find('axis').get('xyz') == '0 1 0'
    assert joints[STEER_JOINT].get('type') == 'revolute'
    assert joints[STEER_JOINT].find('axis').get('xyz') == '0 0 1'
    mimic = joints['front_steer_right'].find('mimic')
    assert mimic is not None and mimic.get('joint') == STEER_JOINT
    # a tree: every joint's parent and child are links, each link has at most one parent
    children = [j.find('child').get('link') for j in joints.values()]
    assert len(children) == len(set(children))
    assert all(j.find('parent').get('link') in links for j in joints.values())
    assert set(children) | {'base_link'} == links
    # wheel centres where the model has them; wheels of the rolling radius
    want = dict(zip(('fl', 'fr', 'rl', 'rr'), zip(p.wheel_x_m, p.wheel_y_m)))
    for w, (x, y) in want.items():
        mount = joints[f'wheel_{w}_mount']
        assert mount.get('type') == 'fixed'
        assert mount.find('parent').get('link') == 'base_link'
        xyz = [float(v) for v in mount.find('origin').get('xyz').split()]
        assert xyz == pytest.approx([x, y, p.r_eff_m])
    radii = {float(c.get('radius')) for c in root.iter('cylinder')}
    assert radii == {p.r_eff_m}
    # the moving joints broadcast on /tf are the description's, with its parents and children
    for name, parent, child, axis in moving_joints():
        assert joints[name].find('parent').get('link') == parent
        assert joints[name].find('child').get('link') == child
        assert joints[name].find('axis').get('xyz') == ('0 1 0' if axis == 'y' else '0 0 1')
    assert {m[0] for m in moving_joints()} == {
        n for n, j in joints.items() if j.get('type') != 'fixed'}
    # the static frames published are the description's fixed joints
    assert {t.child for t in wheel_transforms(p, 'base_link')} == {
        j.find('child').get('link') for j in joints.values() if j.get('type') == 'fixed'}


def test_urdf_follows_other_parameters():
    root = ET.fromstring(vehicle_urdf(VehicleParams(l_f_m=1.2, l_s_m=0.8, r_eff_m=0.31)))
    xyz = _joints(root)['wheel_fr_mount'].find('origin').get('xyz')
    assert [float(v) for v in xyz.split()] == pytest.approx([1.2, -0.8, 0.31])


class _Node(FourwiaNode):
    def __init__(self, name: str, context, **kwargs) -> None:
        super().__init__(name, context=context, **kwargs)
        self.frames = FrameBroadcaster(self, VehicleParams())


def test_broadcaster_frames_follow_the_namespace_and_parameters():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=1 + (int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE',
                                                               os.getpid())) + 41) % 100)
    try:
        root = _Node('a', ctx)
        assert (root.frames.odom_frame, root.frames.base_frame) == ('odom', 'base_link')
        car = _Node('b', ctx, namespace='/car1')
        assert (car.frames.odom_frame, car.frames.base_frame) == ('car1/odom', 'car1/base_link')
        assert car.frames.pub_description.topic_name == '/car1/robot_description'
        assert car.frames.pub_tf.topic_name == '/tf'      # /tf is absolute, as ROS defines it
        named = _Node('c', ctx, namespace='/car2', parameter_overrides=[
            Parameter('frame_prefix', value=''), Parameter('odom_frame', value='world'),
            Parameter('tf_every', value=4)])
        assert (named.frames.odom_frame, named.frames.base_frame) == ('world', 'base_link')
        with pytest.raises(ParameterError, match='frame name'):
            _Node('d', ctx, parameter_overrides=[Parameter('base_frame', value='/base')])
        with pytest.raises(ParameterError, match='both'):
            _Node('e', ctx, parameter_overrides=[Parameter('base_frame', value='odom')])
        # tf_every = 4: one broadcast in four calls; a non-finite pose is never broadcast
        sent = []
        named.publish = lambda pub, data: sent.append(data)
        for i in range(8):
            named.frames.publish_odom(i, 1.0, 2.0, 0.0)
        assert len(sent) == 2
        named.frames.every = 1
        named.frames.publish_odom(9, math.nan, 0.0, 0.0)
        assert len(sent) == 2 and named.frames.refused == 1
        # the moving joints ride along at the sample's angles, as robot_state_publisher does
        car.publish = lambda pub, data: sent.append(data)
        car.frames.publish_odom(10, 3.0, 4.0, 0.5, (0.1, 0.2, 0.3, 0.4), 0.25)
        tfs = deserialize_message(sent[-1], TFMessage).transforms
        assert [(t.header.frame_id, t.child_frame_id) for t in tfs] == [
            ('car1/odom', 'car1/base_link')] + [
            ('car1/' + parent, 'car1/' + child) for _, parent, child, _ in moving_joints()]
        assert {t.header.stamp.nanosec for t in tfs} == {10}
        yaw = [2 * math.atan2(t.transform.rotation.z, t.transform.rotation.w) for t in tfs]
        spin = [2 * math.atan2(t.transform.rotation.y, t.transform.rotation.w) for t in tfs]
        assert yaw[:3] == pytest.approx([0.5, 0.25, 0.25]) and yaw[3:] == [0.0] * 4
        assert spin[3:] == pytest.approx([0.1, 0.2, 0.3, 0.4]) and spin[:3] == [0.0] * 3
        car.frames.publish_odom(11, 3.0, 4.0, 0.5, (0.1, 0.2, 0.3, 0.4), math.nan)
        (only,) = deserialize_message(sent[-1], TFMessage).transforms
        assert only.child_frame_id == 'car1/base_link' and car.frames.joints_refused == 1
        for node in (root, car, named):
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
