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
"""

from __future__ import annotations

import math
from typing import Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import Imu, JointState

from fourwia_plant import WHEELS
from fourwia_plant.sensors import SensorSample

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
        return [names.index(j) for j in joints]
    except ValueError:
        missing = [j for j in joints if j not in names]
        raise InvalidInputError('bad_names', f'joints {missing} missing from {names}') from None


# ---------------------------------------------------------------- sensor sample <-> messages

def encode_sensors(sample: SensorSample, t_ns: int, wheel_angle_rad: Sequence[float],
                   frame_id: str = 'base_link') -> tuple[JointState, Odometry, Imu]:
    """Build the three sensor messages of one sample, all stamped ``t_ns``."""
    stamp = ns_to_stamp(t_ns)
    js = JointState()
    js.header.stamp = stamp
    js.header.frame_id = frame_id
    js.name = list(SENSOR_JOINTS)
    js.position = [float(a) for a in wheel_angle_rad] + [float(sample.delta_rad)]
    js.velocity = [float(w) for w in sample.omega_radps] + [0.0]

    odom = Odometry()
    odom.header.stamp = stamp
    odom.header.frame_id = 'odom'
    odom.child_frame_id = frame_id
    odom.pose.pose.position.x = float(sample.x_m)
    odom.pose.pose.position.y = float(sample.y_m)
    odom.pose.pose.orientation = yaw_to_quaternion(float(sample.psi_rad))
    odom.twist.twist.linear.x = float(sample.vx_mps)
    odom.twist.twist.linear.y = float(sample.vy_mps)
    odom.twist.twist.angular.z = float(sample.yaw_rate_radps)

    imu = Imu()
    imu.header.stamp = stamp
    imu.header.frame_id = frame_id
    imu.orientation_covariance[0] = -1.0  # orientation not provided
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
    return a.x, a.y


def decode_sensors(js: JointState, odom: Odometry, imu: Imu) -> SensorSample:
    """Three messages of one stamp -> SensorSample (t_s from the JointState stamp).

    :raises InvalidInputError: any check failing, or stamps that differ.
    """
    t_ns = stamp_to_ns(js.header.stamp)
    if stamp_to_ns(odom.header.stamp) != t_ns or stamp_to_ns(imu.header.stamp) != t_ns:
        raise InvalidInputError('stamp_mismatch', 'wheel_states, odom and imu stamps differ')
    omega, delta = decode_wheel_states(js)
    x, y, psi, vx, vy, r = decode_odometry(odom)
    ax, ay = decode_imu(imu)
    return SensorSample(t_s=t_ns * 1e-9, omega_radps=omega, vx_mps=vx, vy_mps=vy,
                        yaw_rate_radps=r, ax_mps2=ax, ay_mps2=ay, delta_rad=delta,
                        x_m=x, y_m=y, psi_rad=psi)


# ---------------------------------------------------------------- torque command

def encode_command(torque_nm: Sequence[float], t_ns: int) -> JointState:
    """Four commanded motor torques (N m) -> JointState stamped with the sample they answer."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = 'base_link'
    msg.name = list(WHEEL_JOINTS)
    msg.effort = [float(v) for v in torque_nm]
    return msg


def decode_command(msg: JointState) -> np.ndarray:
    """JointState -> commanded torques [4] N m in fl, fr, rl, rr order.

    :raises InvalidInputError: missing joints, wrong length, non-finite or implausible effort.
    """
    idx = _joint_index(msg, WHEEL_JOINTS)
    if len(msg.effort) != len(msg.name):
        raise InvalidInputError('bad_length',
                                f'{len(msg.name)} joints but {len(msg.effort)} efforts')
    torque = [float(msg.effort[i]) for i in idx]
    _finite('torque command', torque)
    for w, v in zip(WHEELS, torque):
        _limit(f'torque command {w}', v, LIMITS['torque_nm'])
    return np.array(torque)
