"""layouts/fourwia.foxglove-layout.json: every panel placed, every message path resolves."""

from __future__ import annotations

import importlib
import json
from pathlib import Path
import re

import pytest

from fourwia_ros.messages import SENSOR_JOINTS, WHEEL_JOINTS

LAYOUT = Path(__file__).resolve().parents[1] / 'layouts' / 'fourwia.foxglove-layout.json'

# What the graph publishes (README, "The graph").
TOPIC_TYPES = {
    '/odom': 'nav_msgs/Odometry', '/imu': 'sensor_msgs/Imu',
    '/wheel_states': 'sensor_msgs/JointState', '/wheel_torque_cmd': 'sensor_msgs/JointState',
    '/driver/reference': 'fourwia_msgs/DriverReference',
    '/fault_diagnosis': 'fourwia_msgs/FaultDiagnosis',
    '/controller/status': 'fourwia_msgs/ControllerStatus',
    '/diagnostics': 'diagnostic_msgs/DiagnosticArray', '/tf': 'tf2_msgs/TFMessage',
    '/tf_static': 'tf2_msgs/TFMessage', '/robot_description': 'std_msgs/String',
}
_ARRAY = re.compile(r'^(.*)\[(\d+)\]$')
_SEQ = re.compile(r'^sequence<([^,>]+)(?:, *\d+)?>$')


def _cls(type_name: str):
    pkg, name = type_name.replace('/msg/', '/').split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def resolve(path: str) -> str:
    """Resolve a Foxglove message path '/topic.field.sub[i]' to the leaf's field type.

    :raises AssertionError: an unknown topic, field, or an index outside a fixed array.
    """
    topic, _, rest = path.partition('.')
    assert topic in TOPIC_TYPES, f'{path}: unknown topic'
    cls = _cls(TOPIC_TYPES[topic])
    field_type = ''
    for part in rest.split('.'):
        m = re.match(r'^(\w+)(?:\[(\d+)\])?$', part)
        assert m, f'{path}: bad path element {part!r}'
        fields = cls.get_fields_and_field_types()
        assert m.group(1) in fields, f'{path}: {cls.__name__} has no field {m.group(1)}'
        field_type = fields[m.group(1)]
        if m.group(2) is not None:
            arr, seq = _ARRAY.match(field_type), _SEQ.match(field_type)
            assert arr or seq, f'{path}: {m.group(1)} is not an array'
            if arr:
                assert int(m.group(2)) < int(arr.group(2)), f'{path}: index beyond the array'
            field_type = (arr or seq).group(1)
        if '/' in field_type:
            cls = _cls(field_type)
    return field_type


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])


def test_layout_panels_and_paths():
    doc = json.loads(LAYOUT.read_text())
    panels = doc['configById']
    assert sorted(_leaves(doc['layout'])) == sorted(panels)
    kinds = {pid.split('!')[0] for pid in panels}
    assert {'3D', 'Plot', 'StateTransitions', 'DiagnosticSummary'} <= kinds
    paths = [p['value'] for cfg in panels.values() for p in cfg.get('paths', [])]
    assert len(paths) > 20
    for path in paths:
        assert resolve(path) in ('double', 'boolean', 'int8'), path
    # what the issue asks to see: speeds, yaw rate, torques, k_hat with thresholds, faults
    text = ' '.join(paths)
    for want in ('/odom.twist.twist.linear.x', '/odom.twist.twist.angular.z',
                 '/wheel_torque_cmd.effort[3]', '/fault_diagnosis.k_hat[3]',
                 '/fault_diagnosis.threshold[3]', '/fault_diagnosis.e_k[3]',
                 '/fault_diagnosis.faulty[3]', '/fault_diagnosis.sensor_fault[3]'):
        assert want in text
    # JointState arrays are indexed in the order the nodes publish the names in
    for cfg in panels.values():
        for p in cfg.get('paths', []):
            m = re.match(r'^/(wheel_states\.velocity|wheel_torque_cmd\.effort)\[(\d)\]$',
                         p['value'])
            if m:
                joints = SENSOR_JOINTS if m.group(1).startswith('wheel_states') else WHEEL_JOINTS
                assert p['label'].endswith(joints[int(m.group(2))][len('wheel_'):])
    three_d = panels['3D!vehicle']
    assert three_d['followTf'] == 'base_link'
    assert three_d['topics']['/robot_description']['visible']
    assert panels['DiagnosticSummary!health']['topicToRender'] == '/diagnostics'


def test_resolver_refuses_bad_paths():
    with pytest.raises(AssertionError, match='no field'):
        resolve('/odom.twist.twist.linear.w')
    with pytest.raises(AssertionError, match='beyond'):
        resolve('/fault_diagnosis.k_hat[4]')
    with pytest.raises(AssertionError, match='unknown topic'):
        resolve('/odometry.pose')
