"""Map the cores' data to standard ROS messages and back, with the input checks of every node.

Topics and types (wheel order fl, fr, rl, rr; ISO 8855; SI):

* ``wheel_states`` (sensor_msgs/JointState): joints ``wheel_fl..wheel_rr`` (position: wheel
  rotation angle, rad; velocity: wheel speed, rad/s) and ``front_steer`` (position: front
  road-wheel angle, rad, positive left).
* ``odom`` (nav_msgs/Odometry): pose x, y, yaw in ``odom``; twist vx, vy, yaw rate (``base_link``).
* ``imu`` (sensor_msgs/Imu): linear acceleration ax, ay (m/s^2), angular velocity z (rad/s).
* ``wheel_torque_cmd`` (sensor_msgs/JointState): joints ``wheel_fl..wheel_rr``, effort = commanded
  motor torque k0 * u_i, N m; header.stamp = stamp of the sensor sample the command answers.

Decoding never lets a bad number through: a message that fails a check raises
:class:`InvalidInputError`, whose ``kind`` names the rule (counted, reported once per episode).
This module imports message types but not rclpy.

Input rules (each refuses the whole message or sample; the kind is in brackets):

* every value the nodes use is finite [non_finite];
* JointState arrays as long as ``name`` [bad_length]; each expected joint exactly once
  [bad_names]; no joint the topic does not define [unknown_names];
* header stamps with nanosec < 1e9 and sec >= 0 [bad_stamp]; per node (:class:`SampleGate`):
  a stamp equal to the newest one already taken [stamp_repeated], older [stamp_backwards], or
  more than ``future_tolerance_s`` ahead of the node's clock [stamp_future];
* absolute plausibility, :data:`LIMITS` [implausible]; odometry orientation a unit
  quaternion [implausible];
* change since the last accepted sample within what the vehicle can do in the elapsed time plus
  a noise margin, :data:`RATE_LIMITS` [implausible_jump]: a glitch (one or a few samples) never
  reaches an estimator, a real change is followed once the elapsed-time allowance covers it.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import Imu, JointState

from fourwia_model import WHEELS
from fourwia_model.contracts import SensorSample

_NO_ORIENTATION = (-1.0,) + (0.0,) * 8    # Imu.orientation_covariance[0] = -1: not provided
WHEEL_JOINTS = tuple(f'wheel_{w}' for w in WHEELS)
STEER_JOINT = 'front_steer'
SENSOR_JOINTS = WHEEL_JOINTS + (STEER_JOINT,)

# Plausibility limits: beyond these a reading is a sensor or bus fault, not vehicle motion.
LIMITS = {
    'omega_radps': 400.0,      # 400 rad/s * 0.33 m = 132 m/s wheel surface speed
    'speed_mps': 100.0,        # 360 km/h
    'yaw_rate_radps': 5.0,     # well past any tire-limited yaw rate
    'accel_mps2': 30.0,        # 3 g
    'delta_rad': 0.7,          # 40 deg road-wheel angle
    'torque_nm': 5000.0,       # far above any motor here: a corrupted command
}

# Rate plausibility (SampleGate): |x_k - x_ref| <= margin + rate * (t_k - t_ref), x_ref the last
# accepted sample. The rates are physical bounds of this vehicle, the margins cover sensor noise
# (config/sensors.yaml std) with a wide factor. Over the six scenarios (closed loop, 200 Hz,
# default noise) the largest sample-to-sample changes seen were: wheel speed 0.14 rad/s, vx
# 0.25 m/s, yaw rate 0.010 rad/s, road-wheel angle 0.0026 rad: all far inside the bounds.
RATE_LIMITS = {
    # wheel: motor limit k0 u_max = 300 N m over I_w = 3 kg m^2 is 100 rad/s^2; drive-only
    # motors and the tire force (which pulls the wheel toward road speed) do not exceed it in
    # the scenarios. Margin: 0.3 rad/s = 10 sigma of the difference of two samples (0.02 rad/s
    # encoder noise). At 200 Hz a single sample may move 0.8 rad/s. A one-sample wheel-speed
    # glitch of 1.5 rad/s made the diagnoser declare a false fault on j-turn (measured), so the
    # bound must stay below that.
    'omega_radps2': 100.0, 'omega_margin_radps': 0.3,
    # vx: 3 g of acceleration; margin 0.5 m/s = 7 sigma of the difference (0.05 m/s GPS noise).
    'vx_mps2': 30.0, 'vx_margin_mps': 0.5,
    # yaw rate: the tires' largest yaw moment (mu 1.2, 7650 N, 0.8 m arm) over I_z 590 kg m^2 is
    # 12.5 rad/s^2 -> 20; margin 0.05 rad/s = 18 sigma (0.002 rad/s gyro noise).
    'yaw_accel_radps2': 20.0, 'yaw_margin_radps': 0.05,
    # road-wheel angle: 2 rad/s steering rate; margin 0.01 rad (0.0005 rad noise).
    'delta_rate_radps': 2.0, 'delta_margin_rad': 0.01,
}


class InvalidInputError(ValueError):
    """A message refused by an input check.

    :param kind: short rule name ('non_finite', 'bad_length', 'bad_names', 'implausible', ...).
    :param detail: human-readable reason.
    """

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f'{kind}: {detail}')
        self.kind = kind
        self.detail = detail


def stamp_to_s(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds (float)."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds (exact; use for pairing by stamp)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(t_ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def s_to_ns(t_s: float) -> int:
    """Seconds -> integer nanoseconds, rounded to the nearest nanosecond."""
    return int(round(t_s * 1e9))


def yaw_to_quaternion(yaw_rad: float) -> Quaternion:
    half = 0.5 * yaw_rad
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def quaternion_to_yaw(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _finite(kind_where: str, values: Sequence[float]) -> None:
    for v in values:
        if not math.isfinite(v):
            raise InvalidInputError('non_finite', f'{kind_where} holds {v}')


def _limit(where: str, value: float, limit: float) -> None:
    if abs(value) > limit:
        raise InvalidInputError('implausible', f'{where} = {value:.4g} beyond +/-{limit:g}')


def _joint_index(msg: JointState, joints: Sequence[str]) -> list[int]:
    names = list(msg.name)
    if len(set(names)) != len(names):
        raise InvalidInputError('bad_names', f'repeated joint names {names}')
    try:
        idx = [names.index(j) for j in joints]
    except ValueError:
        missing = [j for j in joints if j not in names]
        raise InvalidInputError('bad_names', f'joints {missing} missing from {names}') from None
    if len(names) != len(joints):
        unknown = [n for n in names if n not in joints]
        raise InvalidInputError('unknown_names', f'unknown joints {unknown}; expected only '
                                                 f'{list(joints)}')
    return idx


def check_stamp(stamp: Time) -> int:
    """A header stamp -> integer nanoseconds, refusing malformed ones.

    :raises InvalidInputError: [bad_stamp] negative seconds or nanosec >= 1e9.
    """
    if stamp.sec < 0 or not 0 <= stamp.nanosec < 1_000_000_000:
        raise InvalidInputError('bad_stamp', f'stamp sec={stamp.sec} nanosec={stamp.nanosec}')
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# ---------------------------------------------------------------- sensor sample <-> messages

def encode_sensors(sample: SensorSample, t_ns: int, wheel_angle_rad: Sequence[float],
                   frame_id: str = 'base_link',
                   new: Callable[[type], Any] | None = None) -> tuple[JointState, Odometry, Imu]:
    """Build the three sensor messages of one sample, all stamped ``t_ns``.

    :param new: makes an empty message of a type (default: the type itself); a node passes
        FourwiaNode.new_message to get fourwia_ros.cdr views (same fields, cheaper)
    """
    new = new or (lambda cls: cls())
    stamp = ns_to_stamp(t_ns)
    js = new(JointState)
    js.header.stamp = stamp
    js.header.frame_id = frame_id
    js.name = list(SENSOR_JOINTS)
    js.position = [float(a) for a in wheel_angle_rad] + [float(sample.delta_rad)]
    js.velocity = [float(w) for w in sample.omega_radps] + [0.0]

    odom = new(Odometry)
    odom.header.stamp = stamp
    odom.header.frame_id = 'odom'
    odom.child_frame_id = frame_id
    odom.pose.pose.position.x = float(sample.x_m)
    odom.pose.pose.position.y = float(sample.y_m)
    odom.pose.pose.orientation = yaw_to_quaternion(float(sample.psi_rad))
    odom.twist.twist.linear.x = float(sample.vx_mps)
    odom.twist.twist.linear.y = float(sample.vy_mps)
    odom.twist.twist.angular.z = float(sample.yaw_rate_radps)

    imu = new(Imu)
    imu.header.stamp = stamp
    imu.header.frame_id = frame_id
    imu.orientation_covariance = _NO_ORIENTATION  # orientation not provided
    imu.angular_velocity.z = float(sample.yaw_rate_radps)
    imu.linear_acceleration.x = float(sample.ax_mps2)
    imu.linear_acceleration.y = float(sample.ay_mps2)
    return js, odom, imu


def decode_wheel_states(msg: JointState) -> tuple[np.ndarray, float]:
    """JointState -> (wheel speeds [4] rad/s in fl, fr, rl, rr order, road-wheel angle rad).

    :raises InvalidInputError: missing/repeated joints, wrong lengths, non-finite, implausible.
    """
    idx = _joint_index(msg, SENSOR_JOINTS)
    n = len(msg.name)
    if len(msg.velocity) != n or len(msg.position) != n:
        raise InvalidInputError('bad_length', f'{n} joints but {len(msg.position)} positions and '
                                         f'{len(msg.velocity)} velocities')
    omega = [float(msg.velocity[i]) for i in idx[:4]]
    delta = float(msg.position[idx[4]])
    _finite('wheel speed', omega)
    _finite('road-wheel angle', [delta])
    for w, v in zip(WHEELS, omega):
        _limit(f'wheel speed {w}', v, LIMITS['omega_radps'])
    _limit('road-wheel angle', delta, LIMITS['delta_rad'])
    return np.array(omega), delta


def decode_odometry(msg: Odometry) -> tuple[float, float, float, float, float, float]:
    """Odometry -> (x, y, yaw, vx, vy, yaw rate).

    :raises InvalidInputError: non-finite or implausible.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    t = msg.twist.twist
    values = [p.x, p.y, q.x, q.y, q.z, q.w, t.linear.x, t.linear.y, t.angular.z]
    _finite('odometry', values)
    norm_sq = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w
    if abs(norm_sq - 1.0) > 0.02:
        raise InvalidInputError('implausible', f'orientation quaternion of norm '
                                               f'{math.sqrt(norm_sq):.4g}, not 1')
    _limit('vx', t.linear.x, LIMITS['speed_mps'])
    _limit('vy', t.linear.y, LIMITS['speed_mps'])
    _limit('yaw rate', t.angular.z, LIMITS['yaw_rate_radps'])
    return p.x, p.y, quaternion_to_yaw(q), t.linear.x, t.linear.y, t.angular.z


def decode_imu(msg: Imu) -> tuple[float, float]:
    """Imu -> (ax, ay) in m/s^2.

    :raises InvalidInputError: non-finite or implausible.
    """
    a = msg.linear_acceleration
    _finite('imu acceleration', [a.x, a.y, msg.angular_velocity.z])
    _limit('ax', a.x, LIMITS['accel_mps2'])
    _limit('ay', a.y, LIMITS['accel_mps2'])
    _limit('imu yaw rate', msg.angular_velocity.z, LIMITS['yaw_rate_radps'])
    return a.x, a.y


def decode_part(part: str, msg) -> tuple:
    """Decode one part of a sensor sample ('wheel_states', 'odom' or 'imu').

    :return: the decode_* tuple of that part.
    :raises InvalidInputError: the part fails a check (its stamp included).
    :raises KeyError: an unknown part name.
    """
    check_stamp(msg.header.stamp)
    return _PART_DECODERS[part](msg)


_PART_DECODERS = {'wheel_states': decode_wheel_states, 'odom': decode_odometry,
                  'imu': decode_imu}


def sample_from_parts(t_ns: int, wheels: tuple, odom: tuple, imu: tuple) -> SensorSample:
    """SensorSample from the decoded parts of one stamp (see :func:`decode_part`)."""
    omega, delta = wheels
    x, y, psi, vx, vy, r = odom
    ax, ay = imu
    return SensorSample(t_s=t_ns * 1e-9, omega_radps=omega, vx_mps=vx, vy_mps=vy,
                        yaw_rate_radps=r, ax_mps2=ax, ay_mps2=ay, delta_rad=delta,
                        x_m=x, y_m=y, psi_rad=psi)


def decode_sensors(js: JointState, odom: Odometry, imu: Imu) -> SensorSample:
    """Three messages of one stamp -> SensorSample (t_s from the JointState stamp).

    :raises InvalidInputError: any check failing, or stamps that differ.
    """
    t_ns = check_stamp(js.header.stamp)
    if stamp_to_ns(odom.header.stamp) != t_ns or stamp_to_ns(imu.header.stamp) != t_ns:
        raise InvalidInputError('stamp_mismatch', 'wheel_states, odom and imu stamps differ')
    return sample_from_parts(t_ns, decode_wheel_states(js), decode_odometry(odom),
                             decode_imu(imu))


class SampleGate:
    """Per-node checks of a stream of samples: stamp order, stamps from the future, rates.

    Pure Python; the node feeds it the stamp of each message (:meth:`check_stamp`) and each
    complete sample (:meth:`check_sample`, then :meth:`accept` if it is used).

    :param future_tolerance_s: how far a stamp may be ahead of the node's clock, s.
    :param limits: rate bounds (default :data:`RATE_LIMITS`).
    """

    def __init__(self, future_tolerance_s: float = 0.5,
                 limits: dict | None = None) -> None:
        if not (math.isfinite(future_tolerance_s) and future_tolerance_s > 0.0):
            raise ValueError(f'future_tolerance_s must be > 0, got {future_tolerance_s!r}')
        self.future_tolerance_ns = int(future_tolerance_s * 1e9)
        self.limits = dict(RATE_LIMITS if limits is None else limits)
        self.newest_ns: int | None = None     # newest stamp taken (valid or not)
        self._ref: tuple | None = None        # (t_s, omega, vx, r, delta) last accepted

    def check_stamp(self, t_ns: int, now_ns: int) -> None:
        """Refuse a stamp at or before the newest one taken, or too far in the future.

        :param now_ns: the node's clock; 0 = unknown (sim time before the first /clock): the
            future check is skipped.
        :raises InvalidInputError: stamp_repeated, stamp_backwards or stamp_future.
        """
        if self.newest_ns is not None and t_ns <= self.newest_ns:
            if t_ns == self.newest_ns:
                raise InvalidInputError('stamp_repeated', f'stamp {t_ns * 1e-9:.3f} s again')
            raise InvalidInputError('stamp_backwards', f'stamp {t_ns * 1e-9:.3f} s is before '
                                                       f'{self.newest_ns * 1e-9:.3f} s')
        if now_ns > 0 and t_ns > now_ns + self.future_tolerance_ns:
            raise InvalidInputError('stamp_future', f'stamp {t_ns * 1e-9:.3f} s is '
                                                    f'{(t_ns - now_ns) * 1e-9:.3f} s ahead of '
                                                    'the clock')

    def take(self, t_ns: int) -> None:
        """Record that the sample stamped t_ns was taken (valid or not): later stamps only."""
        self.newest_ns = t_ns

    def check_sample(self, sample: SensorSample) -> None:
        """Refuse a sample that changed faster than the vehicle can since the last accepted.

        :raises InvalidInputError: implausible_jump.
        """
        ref = self._ref
        if ref is None:
            return
        lim = self.limits
        dt = max(sample.t_s - ref[0], 0.0)
        bound = lim['omega_margin_radps'] + lim['omega_radps2'] * dt
        omega = sample.omega_radps
        for i in range(4):
            jump = float(omega[i]) - ref[1][i]
            if abs(jump) > bound:
                raise InvalidInputError(
                    'implausible_jump', f'wheel speed {WHEELS[i]} moved {jump:+.3g} rad/s in '
                    f'{dt * 1e3:.0f} ms (bound {bound:.3g})')
        for name, value, old, rate, margin, unit in (
                ('vx', sample.vx_mps, ref[2], 'vx_mps2', 'vx_margin_mps', 'm/s'),
                ('yaw rate', sample.yaw_rate_radps, ref[3], 'yaw_accel_radps2',
                 'yaw_margin_radps', 'rad/s'),
                ('road-wheel angle', sample.delta_rad, ref[4], 'delta_rate_radps',
                 'delta_margin_rad', 'rad')):
            bound = lim[margin] + lim[rate] * dt
            if abs(value - old) > bound:
                raise InvalidInputError(
                    'implausible_jump', f'{name} moved {value - old:+.3g} {unit} in '
                    f'{dt * 1e3:.0f} ms (bound {bound:.3g})')

    def accept(self, sample: SensorSample) -> None:
        """The sample is used: it becomes the reference of the rate checks."""
        self._ref = (float(sample.t_s), [float(w) for w in sample.omega_radps],
                     float(sample.vx_mps), float(sample.yaw_rate_radps),
                     float(sample.delta_rad))

    def reset(self) -> None:
        """Forget the stamp order and the rate reference."""
        self.newest_ns = None
        self._ref = None


# ---------------------------------------------------------------- torque command

def encode_command(torque_nm: Sequence[float], t_ns: int,
                   new: Callable[[type], Any] | None = None) -> JointState:
    """Four commanded motor torques (N m) -> JointState stamped with the sample they answer.

    :param new: as encode_sensors'
    """
    msg = new(JointState) if new else JointState()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = 'base_link'
    msg.name = list(WHEEL_JOINTS)
    msg.effort = [float(v) for v in torque_nm]
    return msg


def decode_command(msg: JointState) -> np.ndarray:
    """JointState -> commanded torques [4] N m in fl, fr, rl, rr order.

    :raises InvalidInputError: missing joints, wrong length, non-finite or implausible effort.
    """
    check_stamp(msg.header.stamp)
    idx = _joint_index(msg, WHEEL_JOINTS)
    if len(msg.effort) != len(msg.name):
        raise InvalidInputError('bad_length',
                                f'{len(msg.name)} joints but {len(msg.effort)} efforts')
    torque = [float(msg.effort[i]) for i in idx]
    _finite('torque command', torque)
    for w, v in zip(WHEELS, torque):
        _limit(f'torque command {w}', v, LIMITS['torque_nm'])
    return np.array(torque)
