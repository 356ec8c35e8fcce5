"""Message mapping and input checks shared by the nodes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fourwia_model.contracts import SensorSample
from fourwia_ros import gate as g
from fourwia_ros import messages as m
from fourwia_ros.sync import StampSync


def sample() -> SensorSample:
    return SensorSample(t_s=1.235, omega_radps=np.array([33.0, 33.1, 33.2, 33.3]), vx_mps=11.0,
                        vy_mps=-0.1, yaw_rate_radps=0.2, ax_mps2=0.5, ay_mps2=2.0,
                        delta_rad=0.05, x_m=10.0, y_m=-1.0, psi_rad=0.3)


def test_sensor_round_trip_is_exact():
    s = sample()
    t_ns = m.s_to_ns(s.t_s)
    js, odom, imu = m.encode_sensors(s, t_ns, [0.1, 0.2, 0.3, 0.4])
    back = m.decode_sensors(js, odom, imu)
    assert back.t_s == pytest.approx(1.235, abs=1e-12)
    assert list(back.omega_radps) == list(s.omega_radps)
    for key in ('vx_mps', 'vy_mps', 'yaw_rate_radps', 'ax_mps2', 'ay_mps2', 'delta_rad', 'x_m',
                'y_m'):
        assert getattr(back, key) == getattr(s, key), key
    assert back.psi_rad == pytest.approx(0.3, abs=1e-12)


def test_applied_torque_round_trip_and_its_defined_answers():
    """wheel_states effort carries the applied torque exactly; empty = not reported (None),
    a length unlike the joints' = unusable (empty array), a non-finite or implausible value =
    unknown (NaN); none of these refuses the message (the controller does not use it)."""
    s = sample()
    s.applied_torque_nm = np.array([90.0, 91.5, 0.0, 300.0])
    js, odom, imu = m.encode_sensors(s, m.s_to_ns(s.t_s), [0.0] * 4)
    assert list(js.effort[:4]) == [90.0, 91.5, 0.0, 300.0] and math.isnan(js.effort[4])
    assert list(m.decode_sensors(js, odom, imu).applied_torque_nm) == [90.0, 91.5, 0.0, 300.0]
    js.name = list(reversed(js.name))
    js.velocity, js.position = list(reversed(js.velocity)), list(reversed(js.position))
    js.effort = list(reversed(js.effort))
    assert list(m.decode_applied_torque(js)) == [90.0, 91.5, 0.0, 300.0]   # by joint name
    js.effort = []
    assert m.decode_applied_torque(js) is None
    assert m.decode_sensors(js, odom, imu).applied_torque_nm is None
    js.effort = [1.0, 2.0]
    assert m.decode_applied_torque(js).shape == (0,)
    js.effort = [0.0, 1e6, math.inf, 2.0, 1.0]     # joints reversed: steer, rr, rl, fr, fl
    got = m.decode_applied_torque(js)
    assert list(got[:2]) == [1.0, 2.0] and math.isnan(got[2]) and math.isnan(got[3])
    s.applied_torque_nm = None
    assert list(m.encode_sensors(s, 0, [0.0] * 4)[0].effort) == []


def test_joint_order_is_by_name_not_position():
    js, _, _ = m.encode_sensors(sample(), 0, [0.0] * 4)
    js.name = list(reversed(js.name))
    js.velocity = list(reversed(js.velocity))
    js.position = list(reversed(js.position))
    omega, delta = m.decode_wheel_states(js)
    assert list(omega) == [33.0, 33.1, 33.2, 33.3]
    assert delta == 0.05


def test_wire_encoder_diagnosis_is_encode_diagnosis():
    """The hot path's bytes (WireEncoder) = encode_diagnosis' message, serialized."""
    from rclpy.serialization import deserialize_message

    from fourwia_msgs.msg import FaultDiagnosis
    from fourwia_ros.cdr import codec_for

    enc = m.WireEncoder()
    new = lambda cls: codec_for(cls).new()     # noqa: E731
    for out in (diagnosis_output(), diagnosis_output(2.0)):
        out.mu_bar = math.nan if out.t_s == 2.0 else out.mu_bar
        out.sensor_fault = np.array([False, True, False, False])
        out.sensor_fault_kind = ['', 'frozen', '', 'bogus']
        out.mu_observable = np.array([True, False, True, True])
        assert enc.diagnosis(7, 30.0, out) == codec_for(FaultDiagnosis).encode(
            m.encode_diagnosis(7, 30.0, out, new=new))
        back = deserialize_message(enc.diagnosis(7, 30.0, out), FaultDiagnosis)
        rclpy_msg = m.encode_diagnosis(7, 30.0, out)
        assert back == rclpy_msg


@pytest.mark.parametrize('mutate,kind', [
    (lambda js: setattr(js, 'velocity', list(js.velocity)[:3]), 'bad_length'),
    (lambda js: setattr(js, 'name', ['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_xx',
                                      'front_steer']), 'bad_names'),
    (lambda js: setattr(js, 'name', ['wheel_fl'] * 5), 'bad_names'),
    (lambda js: js.velocity.__setitem__(1, math.nan), 'non_finite'),
    (lambda js: js.velocity.__setitem__(2, 1e4), 'implausible'),
    (lambda js: js.position.__setitem__(4, math.inf), 'non_finite'),
])
def test_bad_wheel_states_are_refused(mutate, kind):
    js, _, _ = m.encode_sensors(sample(), 0, [0.0] * 4)
    js.velocity = list(js.velocity)
    js.position = list(js.position)
    mutate(js)
    with pytest.raises(g.InvalidInputError) as err:
        m.decode_wheel_states(js)
    assert err.value.kind == kind


def test_bad_odometry_imu_and_stamp_mismatch_are_refused():
    js, odom, imu = m.encode_sensors(sample(), 5, [0.0] * 4)
    odom.twist.twist.angular.z = 50.0
    with pytest.raises(g.InvalidInputError, match='implausible'):
        m.decode_odometry(odom)
    imu.linear_acceleration.x = math.nan
    with pytest.raises(g.InvalidInputError, match='non_finite'):
        m.decode_imu(imu)
    js2, odom2, imu2 = m.encode_sensors(sample(), 5, [0.0] * 4)
    imu2.header.stamp = m.ns_to_stamp(6)
    with pytest.raises(g.InvalidInputError, match='stamp_mismatch'):
        m.decode_sensors(js2, odom2, imu2)


def test_command_round_trip_and_checks():
    msg = m.encode_command([90.0, 91.0, 92.0, 93.0], 123_456_789)
    assert m.stamp_to_ns(msg.header.stamp) == 123_456_789
    assert list(m.decode_command(msg)) == [90.0, 91.0, 92.0, 93.0]
    msg.effort = [90.0, math.nan, 0.0, 0.0]
    with pytest.raises(g.InvalidInputError, match='non_finite'):
        m.decode_command(msg)
    msg.effort = [90.0, 0.0, 0.0]
    with pytest.raises(g.InvalidInputError, match='bad_length'):
        m.decode_command(msg)


def test_stamp_sync_pairs_by_stamp_and_drops_the_stale():
    sync = StampSync(('a', 'b'))
    assert sync.add('a', 10, 'a10') is None
    assert sync.add('a', 20, 'a20') is None
    assert sync.add('b', 20, 'b20') == {'a': 'a20', 'b': 'b20'}
    # 10 can no longer complete in order: dropped, and a late part for it is refused.
    assert sync.dropped == 1
    assert sync.add('b', 10, 'b10') is None
    assert sync.dropped == 2
    with pytest.raises(KeyError):
        sync.add('c', 30, None)


def test_stamp_sync_valid_part_wins_and_a_bad_part_completes_only_when_resent():
    sync = StampSync(('a', 'b'))
    # A bad copy first, then the good part: the good one is used.
    assert sync.add('a', 10, 'bad', valid=False) is None
    assert sync.add('b', 10, 'b10') is None          # the bad 'a' alone does not complete
    assert sync.add('a', 10, 'a10') == {'a': 'a10', 'b': 'b10'}
    assert sync.invalid_parts == ()
    # A good part is never replaced by a later copy, good or bad.
    assert sync.add('a', 20, 'a20') is None
    assert sync.add('a', 20, 'bad', valid=False) is None
    assert sync.add('a', 20, 'a20-again') is None
    assert sync.duplicates == 2
    assert sync.add('b', 20, 'b20') == {'a': 'a20', 'b': 'b20'}
    # The sender's own part is bad and comes again (a re-sent sample): the set completes,
    # flagged, so that it can be answered.
    assert sync.add('a', 30, 'bad1', valid=False) is None
    assert sync.add('b', 30, 'b30') is None
    assert sync.add('a', 30, 'other', valid=False) is None    # a different bad copy
    assert sync.add('a', 30, 'bad1', valid=False) == {'a': 'bad1', 'b': 'b30'}
    assert sync.invalid_parts == ('a',)


def diagnosis_output(t_s: float = 1.5):
    from fourwia_model.contracts import DiagnosisOutput

    return DiagnosisOutput(
        t_s=t_s, mu_hat=np.array([0.8, 0.8, 0.79, 0.81]), k_hat=np.array([30.0, 29.5, 30.0, 9.0]),
        phi_nm=np.array([1.0, -2.0, 0.5, 3.0]), e_k=np.array([0.0, -0.02, 0.0, -0.7]),
        threshold=np.array([0.1, 0.1, 0.12, 0.1]), faulty=np.array([False, False, False, True]),
        excited=np.array([True, True, False, True]),
        omega_hat_radps=np.array([33.0, 33.1, 33.2, 33.3]), isolated_wheel=3,
        detection_time_s=1.25, mu_bar=0.8)


def test_diagnosis_round_trip_and_cannot_tell():
    out = diagnosis_output()
    msg = m.encode_diagnosis(m.s_to_ns(out.t_s), 30.0, out)
    assert msg.inputs_valid and list(msg.k_nominal) == [30.0] * 4
    assert list(msg.detectable) == [0.2, 0.2, 0.24, 0.2]          # eq. 39 = 2 x eq. 36
    back = m.decode_diagnosis(msg, 30.0)
    assert back.t_s == out.t_s and back.isolated_wheel == 3 and back.detection_time_s == 1.25
    for key in ('mu_hat', 'k_hat', 'phi_nm', 'e_k', 'threshold', 'faulty', 'excited',
                'omega_hat_radps'):
        assert list(getattr(back, key)) == list(getattr(out, key)), key
    held = m.encode_diagnosis(7, 30.0, out, inputs_valid=False)
    assert not held.inputs_valid and list(held.excited) == [False] * 4
    assert list(held.k_hat) == list(out.k_hat) and list(held.faulty) == list(out.faulty)
    empty = m.encode_diagnosis(7, 30.0, None, inputs_valid=False)
    assert m.stamp_to_ns(empty.header.stamp) == 7 and list(empty.excited) == [False] * 4


@pytest.mark.parametrize('mutate,kind', [
    (lambda d: setattr(d, 'k_hat', [30.0, math.nan, 30.0, 30.0]), 'non_finite'),
    (lambda d: setattr(d, 'mu_hat', [5.0] * 4), 'implausible'),
    (lambda d: setattr(d, 'k_hat', [30.0, 301.0, 30.0, 30.0]), 'implausible'),
    (lambda d: setattr(d, 'isolated_wheel', 7), 'implausible'),
])
def test_bad_diagnosis_is_refused(mutate, kind):
    msg = m.encode_diagnosis(0, 30.0, diagnosis_output())
    mutate(msg)
    with pytest.raises(g.InvalidInputError) as err:
        m.decode_diagnosis(msg, 30.0)
    assert err.value.kind == kind


def test_reference_decode_and_checks():
    from fourwia_msgs.msg import DriverReference

    assert m.decode_reference(DriverReference(desired_speed=12.0, road_wheel_angle=0.1)) == (
        12.0, 0.1)
    for speed, angle, kind in ((math.nan, 0.0, 'non_finite'), (150.0, 0.0, 'implausible'),
                               (10.0, 0.9, 'implausible')):
        with pytest.raises(g.InvalidInputError) as err:
            m.decode_reference(DriverReference(desired_speed=speed, road_wheel_angle=angle))
        assert err.value.kind == kind


def test_diagnostics_status_names_carry_the_namespace():
    from builtin_interfaces.msg import Time

    from fourwia_ros.diagnostics import diagnostic_array, diagnostic_status

    def names(namespace):
        statuses = [diagnostic_status('fourwia/plant', 0, 'ok', 'plant_node')]
        return [s.name for s in diagnostic_array(Time(sec=1), statuses, namespace).status]

    assert names('/') == ['fourwia/plant']
    assert names('/car1') == ['car1/fourwia/plant']
    assert names('/fleet/car2') == ['fleet/car2/fourwia/plant']
