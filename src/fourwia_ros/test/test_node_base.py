"""FourwiaNode: the parameters every node has, and the one stamp check of each message."""

from __future__ import annotations

import os

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from fourwia_model.contracts import SensorSample
from fourwia_ros import messages as m
from fourwia_ros.base_node import DEFAULT_EXECUTOR, FourwiaNode
from fourwia_ros.params import ParameterError


@pytest.fixture
def ctx():
    context = Context()
    rclpy.init(context=context, domain_id=1 + (os.getpid() + 37) % 200)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def test_process_parameters_have_defaults_and_are_read_only(ctx):
    node = FourwiaNode('base_defaults', context=ctx)
    try:
        values = {name: node.get_parameter(name).value
                  for name in ('executor', 'wire', 'profile_dir', 'profile_clock')}
        assert values == {'executor': DEFAULT_EXECUTOR, 'wire': 'cdr', 'profile_dir': '',
                          'profile_clock': 'cpu'}
        result = node.set_parameters([Parameter('executor', value='events')])[0]
        assert not result.successful
        assert node.get_parameter('executor').value == DEFAULT_EXECUTOR
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name,value,reason', [
    ('executor', 'multi', "executor = 'multi' is not one of ['single', 'events']"),
    ('wire', 'json', "wire = 'json' is not one of ['cdr', 'rclpy']"),
    ('profile_clock', 'gpu', "profile_clock = 'gpu' is not one of ['cpu', 'wall']"),
])
def test_bad_process_parameters_are_refused_with_the_reason(ctx, name, value, reason):
    with pytest.raises(ParameterError) as err:
        FourwiaNode('base_bad', context=ctx, parameter_overrides=[Parameter(name, value=value)])
    assert str(err.value) == reason


def _imu(sec: int, nanosec: int):
    s = SensorSample(t_s=0.0, omega_radps=[1.0] * 4, vx_mps=1.0, vy_mps=0.0, yaw_rate_radps=0.0,
                     ax_mps2=0.5, ay_mps2=0.0, delta_rad=0.0)
    imu = m.encode_sensors(s, 0, [0.0] * 4)[2]
    imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nanosec
    return imu


def test_a_stamp_is_checked_once_by_the_node_base(ctx):
    node = FourwiaNode('base_stamp', context=ctx)
    try:
        assert node.input_stamp('imu', _imu(2, 5)) == 2_000_000_005
        assert node.input_errors == {}
        for sec, nsec in ((-1, 0), (0, 1_000_000_000)):
            assert node.input_stamp('imu', _imu(sec, nsec)) is None
        assert node.input_errors == {'bad_stamp': 2}
    finally:
        node.destroy_node()
    # The decoders read the content only: a malformed stamp is the node base's to refuse.
    assert m.decode_part('imu', _imu(-1, 0)) == (0.5, 0.0)
    cmd = m.encode_command([1.0, 2.0, 3.0, 4.0], 0)
    cmd.header.stamp.nanosec = 2_000_000_000
    assert list(m.decode_command(cmd)) == [1.0, 2.0, 3.0, 4.0]
