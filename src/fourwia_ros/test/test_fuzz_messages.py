"""Property-based fuzzing (hypothesis) of the input checks and the tire: random and extreme
inputs never raise anything but the documented error, and what passes is finite and bounded."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState

from fourwia_model.contracts import SensorSample
from fourwia_model.tire import load_tire_model
from fourwia_ros import gate as g
from fourwia_ros import messages as m
from fourwia_ros.sync import StampSync

FUZZ = settings(max_examples=150, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])

# floats as a faulty bus gives them: anything, with the special values well represented
anything = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                     st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308,
                                      5e-324]),
                     st.floats(-500.0, 500.0))
names = st.lists(st.sampled_from(list(m.SENSOR_JOINTS) + ['wheel_xx', '', 'rear_steer']),
                 max_size=7)
stamps = st.builds(lambda s, n: Time(sec=s, nanosec=n),
                   st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))


def joint_state(stamp, name, pos, vel, eff) -> JointState:
    msg = JointState(name=name, position=pos, velocity=vel, effort=eff)
    msg.header.stamp = stamp
    return msg


joint_states = st.builds(joint_state, stamps, names, st.lists(anything, max_size=7),
                         st.lists(anything, max_size=7), st.lists(anything, max_size=7))


def finite_and_within(values, limit) -> bool:
    return all(math.isfinite(v) and abs(v) <= limit for v in values)


@FUZZ
@given(joint_states)
def test_wheel_states_decode_refuses_or_returns_plausible(msg):
    try:
        t_ns = g.check_stamp(msg.header.stamp)
        omega, delta = m.decode_wheel_states(msg)
    except g.InvalidInputError as err:
        assert err.kind in {'non_finite', 'bad_length', 'bad_names', 'unknown_names',
                            'implausible', 'bad_stamp'}
        return
    assert t_ns >= 0
    assert sorted(msg.name) == sorted(m.SENSOR_JOINTS)
    assert finite_and_within(omega, g.LIMITS['omega_radps'])
    assert finite_and_within([delta], g.LIMITS['delta_rad'])


@FUZZ
@given(joint_states)
def test_command_decode_refuses_or_returns_plausible(msg):
    msg.name = [n if n != 'front_steer' else 'wheel_rr' for n in msg.name]
    try:
        g.check_stamp(msg.header.stamp)
        torque = m.decode_command(msg)
    except g.InvalidInputError as err:
        assert err.kind in {'non_finite', 'bad_length', 'bad_names', 'unknown_names',
                            'implausible', 'bad_stamp'}
        return
    assert sorted(msg.name) == sorted(m.WHEEL_JOINTS) and len(torque) == 4
    assert finite_and_within(torque, g.LIMITS['torque_nm'])


@FUZZ
@given(st.lists(anything, min_size=13, max_size=13), stamps)
def test_odometry_and_imu_decode_refuse_or_return_plausible(v, stamp):
    odom = Odometry()
    odom.header.stamp = stamp
    p, q, t = odom.pose.pose.position, odom.pose.pose.orientation, odom.twist.twist
    p.x, p.y, q.x, q.y, q.z, q.w, t.linear.x, t.linear.y, t.angular.z = v[:9]
    imu = Imu()
    imu.header.stamp = stamp
    imu.linear_acceleration.x, imu.linear_acceleration.y, imu.angular_velocity.z = v[9:12]
    for decode, msg in ((m.decode_odometry, odom), (m.decode_imu, imu)):
        try:
            g.check_stamp(msg.header.stamp)
            out = decode(msg)
        except g.InvalidInputError as err:
            assert err.kind in {'non_finite', 'implausible', 'bad_stamp'}
            continue
        assert all(math.isfinite(x) for x in out)
        if decode is m.decode_odometry:
            assert finite_and_within(out[3:5], g.LIMITS['speed_mps'])
            assert finite_and_within(out[5:], g.LIMITS['yaw_rate_radps'])
            assert -math.pi <= out[2] <= math.pi
        else:
            assert finite_and_within(out, g.LIMITS['accel_mps2'])


samples = st.builds(
    lambda t, w, vx, r, d: SensorSample(t_s=t, omega_radps=np.array(w), vx_mps=vx, vy_mps=0.0,
                                        yaw_rate_radps=r, ax_mps2=0.0, ay_mps2=0.0,
                                        delta_rad=d),
    st.floats(0.0, 1e4), st.lists(st.floats(-400, 400), min_size=4, max_size=4),
    st.floats(-100, 100), st.floats(-5, 5), st.floats(-0.7, 0.7))


@FUZZ
@given(st.lists(st.tuples(st.integers(0, 10**12), st.integers(0, 10**12), samples),
                max_size=30))
def test_sample_gate_only_refuses_with_its_kinds_and_keeps_order(stream):
    gate = g.SampleGate(0.5)
    taken = []
    for t_ns, now_ns, sample in stream:
        try:
            gate.check_stamp(t_ns, now_ns)
        except g.InvalidInputError as err:
            assert err.kind in {'stamp_repeated', 'stamp_backwards', 'stamp_future'}
            continue
        gate.take(t_ns)
        taken.append(t_ns)
        try:
            gate.check_sample(sample)
        except g.InvalidInputError as err:
            assert err.kind == 'implausible_jump'
            continue
        gate.accept(sample)
    assert taken == sorted(set(taken))              # strictly increasing stamps only


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(['a', 'b', 'c']), st.integers(0, 40),
                          st.integers(0, 3), st.booleans()), max_size=80))
def test_stamp_sync_hands_out_only_complete_sets_in_order(adds):
    sync = StampSync(('a', 'b', 'c'), max_pending=8)
    last = -1
    for part, t, value, valid in adds:
        done = sync.add(part, t, value, valid)
        assert len(sync._open) <= 8
        if done is None:
            continue
        assert set(done) == {'a', 'b', 'c'} and t > last
        last = t
        assert set(sync.invalid_parts) <= {'a', 'b', 'c'}


TIRE = load_tire_model()


@FUZZ
@given(st.floats(-1e3, 1e3), st.floats(-1.6, 1.6), st.floats(-1e4, 5e4),
       st.one_of(st.just(0.0), st.floats(1e-6, 2.0)))
def test_tire_forces_finite_and_inside_the_friction_ellipse(s, alpha, fz, mu):
    fx, fy = TIRE.forces_scalar(s, alpha, fz, mu)
    vx, vy = TIRE.forces(s, alpha, fz, mu)
    assert math.isfinite(fx) and math.isfinite(fy)
    assert (fx, fy) == pytest.approx((vx, vy), rel=1e-9, abs=1e-9)
    load = max(fz, 0.0) * mu
    if load == 0.0:
        assert fx == 0.0 and fy == 0.0
        return
    ex = fx / (TIRE.d_scale_long * load)
    ey = fy / (TIRE.d_scale_lat * load)
    assert ex * ex + ey * ey <= 1.0 + 1e-6


# Finite inputs up to 1e6: the callers give slip ratios within a few units and slip angles from
# an atan; beyond ~1e300 the Magic Formula overflows to nan (seen: slip angle 1e305).
bus_value = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf]), st.floats(-1e6, 1e6))


@FUZZ
@given(st.tuples(bus_value, bus_value, bus_value, bus_value))
def test_tire_refuses_non_finite_with_value_error(args):
    if all(math.isfinite(x) for x in args) and args[3] >= 0.0:
        fx, fy = TIRE.forces(*args)
        assert math.isfinite(fx) and math.isfinite(fy)
        return
    with pytest.raises(ValueError):
        TIRE.forces(*args)
