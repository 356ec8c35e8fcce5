"""Map the cores' data to ROS messages and back: every wire encode/decode of the nodes, once.

Topics and types (wheel order fl, fr, rl, rr; ISO 8855; SI):

* ``wheel_states`` (sensor_msgs/JointState): joints ``wheel_fl..wheel_rr`` (position: wheel
  rotation angle, rad; velocity: wheel speed, rad/s; effort: the torque setpoint the motor
  driver executed over the period ending at the stamp, N m = k0 u of the control signal it
  applied after its clamp, a held command or a safe ramp; not the true torque of a faulty
  motor; NaN = not known, e.g. a CAN status frame naming a command the bridge never sent)
  and ``front_steer`` (position: front road-wheel angle, rad, positive left; effort NaN). An
  empty effort array = not reported (recordings made before the field existed). The diagnosis
  takes its u from the effort (fourwia_diagnosis.pairing); the controller ignores it.
* ``odom`` (nav_msgs/Odometry): pose x, y, yaw in ``odom``; twist vx, vy, yaw rate (``base_link``).
* ``imu`` (sensor_msgs/Imu): linear acceleration ax, ay (m/s^2), angular velocity z (rad/s).
* ``wheel_torque_cmd`` (sensor_msgs/JointState): joints ``wheel_fl..wheel_rr``, effort = commanded
  motor torque k0 * u_i, N m; header.stamp = stamp of the sensor sample the command answers.
* ``driver/reference`` (fourwia_msgs/DriverReference): desired speed (m/s), road-wheel angle (rad).
* ``fault_diagnosis`` (fourwia_msgs/FaultDiagnosis) -> the core's DiagnosisOutput.

The hot path reads bytes too: a :class:`FastReader` per input topic unpacks a message of a
layout it has seen (the sender's frame and joint names; learnt from the first messages decoded
the general way) with one struct unpack and applies the same rules; a message it cannot take
whole (another layout, a value failing a rule) goes the general way, which gives the verdict
and the log line. It publishes bytes: :class:`WireEncoder` packs each message a node sends
every period with a fixed-layout template (fourwia_ros.cdr.Template: the frame and joint names
fixed once, one struct pack per message), the same bytes the message objects of ``encode_*``
serialize to.

Decoders read each value once and apply the content rules of :mod:`fourwia_ros.gate` to it
as they go (finite, lengths, joint names, plausibility); a message that fails one raises
:class:`fourwia_ros.gate.InvalidInputError`. Stamps are not checked here: the node base checks
each message's stamp once, before decoding
(:meth:`fourwia_ros.base_node.FourwiaNode.input_stamp`).
This module imports message types but not rclpy.
"""

from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState

from fourwia_model import WHEELS
from fourwia_model.contracts import DiagnosisOutput, SensorSample
from fourwia_msgs.msg import ControllerStatus, DriverReference, FaultDiagnosis, PlantTruth
from fourwia_ros.cdr import Template
from fourwia_ros.gate import LIMITS, InvalidInputError, check_stamp, finite, joint_index, within

_NO_ORIENTATION = (-1.0,) + (0.0,) * 8    # Imu.orientation_covariance[0] = -1: not provided
WHEEL_JOINTS = tuple(f'wheel_{w}' for w in WHEELS)
STEER_JOINT = 'front_steer'
SENSOR_JOINTS = WHEEL_JOINTS + (STEER_JOINT,)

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
    return _yaw(q.x, q.y, q.z, q.w)


def _yaw(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


# ---------------------------------------------------------------- sensor sample <-> messages

def encode_sensors(sample: SensorSample, t_ns: int, wheel_angle_rad: Sequence[float],
                   frame_id: str = 'base_link',
                   new: Callable[[type], Any] | None = None,
                   odom_frame: str = 'odom') -> tuple[JointState, Odometry, Imu]:
    """Build the three sensor messages of one sample, all stamped ``t_ns``.

    :param frame_id: the body frame (REP-105 base_link; odom's child frame)
    :param odom_frame: the frame odom's pose is in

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
    applied = sample.applied_torque_nm
    js.effort = [] if applied is None else [float(v) for v in applied] + [math.nan]

    odom = new(Odometry)
    odom.header.stamp = stamp
    odom.header.frame_id = odom_frame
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
    idx = joint_index(msg.name, SENSOR_JOINTS)
    n = len(msg.name)
    if len(msg.velocity) != n or len(msg.position) != n:
        raise InvalidInputError('bad_length', f'{n} joints but {len(msg.position)} positions and '
                                         f'{len(msg.velocity)} velocities')
    omega = [float(msg.velocity[i]) for i in idx[:4]]
    delta = float(msg.position[idx[4]])
    finite('wheel speed', omega)
    finite('road-wheel angle', [delta])
    for w, v in zip(WHEELS, omega):
        within(f'wheel speed {w}', v, LIMITS['omega_radps'])
    within('road-wheel angle', delta, LIMITS['delta_rad'])
    return np.array(omega), delta


def decode_applied_torque(msg: JointState) -> np.ndarray | None:
    """JointState ``wheel_states`` -> the applied torque setpoints [4] N m (fl, fr, rl, rr).

    Never raises (the controller does not use the field; the diagnosis judges it with
    fourwia_diagnosis.pairing.applied_control): None when the effort array is empty (not
    reported); an empty array when its length is not the joints' (unusable); NaN for a wheel
    whose value is non-finite or beyond the torque plausibility limit (unknown).
    """
    n = len(msg.effort)
    if n == 0:
        return None
    try:
        idx = joint_index(msg.name, SENSOR_JOINTS)
    except InvalidInputError:
        return np.zeros(0)
    if n != len(msg.name):
        return np.zeros(0)
    limit = LIMITS['torque_nm']
    out = np.array([float(msg.effort[i]) for i in idx[:4]])
    out[~(np.abs(out) <= limit)] = math.nan
    return out


def _decode_wheel_part(msg: JointState) -> tuple[np.ndarray, float, np.ndarray | None]:
    omega, delta = decode_wheel_states(msg)
    return omega, delta, decode_applied_torque(msg)


def decode_odometry(msg: Odometry) -> tuple[float, float, float, float, float, float]:
    """Odometry -> (x, y, yaw, vx, vy, yaw rate).

    :raises InvalidInputError: non-finite or implausible.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    t = msg.twist.twist
    values = [p.x, p.y, q.x, q.y, q.z, q.w, t.linear.x, t.linear.y, t.angular.z]
    finite('odometry', values)
    norm_sq = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w
    if abs(norm_sq - 1.0) > 0.02:
        raise InvalidInputError('implausible', f'orientation quaternion of norm '
                                               f'{math.sqrt(norm_sq):.4g}, not 1')
    within('vx', t.linear.x, LIMITS['speed_mps'])
    within('vy', t.linear.y, LIMITS['speed_mps'])
    within('yaw rate', t.angular.z, LIMITS['yaw_rate_radps'])
    return p.x, p.y, quaternion_to_yaw(q), t.linear.x, t.linear.y, t.angular.z


def decode_imu(msg: Imu) -> tuple[float, float]:
    """Imu -> (ax, ay) in m/s^2.

    :raises InvalidInputError: non-finite or implausible.
    """
    a = msg.linear_acceleration
    finite('imu acceleration', [a.x, a.y, msg.angular_velocity.z])
    within('ax', a.x, LIMITS['accel_mps2'])
    within('ay', a.y, LIMITS['accel_mps2'])
    within('imu yaw rate', msg.angular_velocity.z, LIMITS['yaw_rate_radps'])
    return a.x, a.y


def decode_part(part: str, msg) -> tuple:
    """Decode one part of a sensor sample ('wheel_states', 'odom' or 'imu').

    :return: the decode_* tuple of that part; wheel_states: (wheel speeds, road-wheel angle,
        applied torque setpoints or None: :func:`decode_applied_torque`).
    :raises InvalidInputError: the part fails a content rule (the stamp is the node base's).
    :raises KeyError: an unknown part name.
    """
    return _PART_DECODERS[part](msg)


_PART_DECODERS = {'wheel_states': _decode_wheel_part, 'odom': decode_odometry,
                  'imu': decode_imu}


def sample_from_parts(t_ns: int, wheels: tuple, odom: tuple, imu: tuple) -> SensorSample:
    """SensorSample from the decoded parts of one stamp (see :func:`decode_part`)."""
    omega, delta, *applied = wheels     # (omega, delta[, applied torque]) of the part
    x, y, psi, vx, vy, r = odom
    ax, ay = imu
    return SensorSample(t_s=t_ns * 1e-9, omega_radps=omega, vx_mps=vx, vy_mps=vy,
                        yaw_rate_radps=r, ax_mps2=ax, ay_mps2=ay, delta_rad=delta,
                        x_m=x, y_m=y, psi_rad=psi,
                        applied_torque_nm=applied[0] if applied else None)


def decode_sensors(js: JointState, odom: Odometry, imu: Imu) -> SensorSample:
    """Three messages of one stamp -> SensorSample (t_s from the JointState stamp).

    :raises InvalidInputError: any rule failing (the JointState stamp's too), or stamps that
        differ [stamp_mismatch].
    """
    t_ns = check_stamp(js.header.stamp)
    if stamp_to_ns(odom.header.stamp) != t_ns or stamp_to_ns(imu.header.stamp) != t_ns:
        raise InvalidInputError('stamp_mismatch', 'wheel_states, odom and imu stamps differ')
    return sample_from_parts(t_ns, _decode_wheel_part(js), decode_odometry(odom),
                             decode_imu(imu))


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
    idx = joint_index(msg.name, WHEEL_JOINTS)
    if len(msg.effort) != len(msg.name):
        raise InvalidInputError('bad_length',
                                f'{len(msg.name)} joints but {len(msg.effort)} efforts')
    torque = [float(msg.effort[i]) for i in idx]
    finite('torque command', torque)
    for w, v in zip(WHEELS, torque):
        within(f'torque command {w}', v, LIMITS['torque_nm'])
    return np.array(torque)


# ---------------------------------------------------------------- driver reference, diagnosis

def decode_reference(msg: DriverReference) -> tuple[float, float]:
    """DriverReference -> (desired speed m/s, road-wheel angle rad).

    :raises InvalidInputError: non_finite or implausible.
    """
    v_des, delta = float(msg.desired_speed), float(msg.road_wheel_angle)
    if not (math.isfinite(v_des) and math.isfinite(delta)):
        raise InvalidInputError('non_finite', 'driver/reference holds non-finite values')
    if abs(v_des) > LIMITS['speed_mps'] or abs(delta) > LIMITS['delta_rad']:
        raise InvalidInputError('implausible', f'driver/reference speed {v_des:.4g} m/s, '
                                               f'angle {delta:.4g} rad')
    return v_des, delta


def decode_diagnosis(msg: FaultDiagnosis, k0: float) -> DiagnosisOutput:
    """FaultDiagnosis -> the core's DiagnosisOutput (what the controller takes), refusing one
    the controller must not use.

    :param k0: nominal motor gain, N m per unit control (the k_hat bound is 10 k0).
    :raises InvalidInputError: non_finite (mu_hat, k_hat), implausible (mu_hat outside [0, 2],
        |k_hat| > 10 k0, isolated_wheel outside -1..3).
    """
    if not all(math.isfinite(v) for arr in (msg.mu_hat, msg.k_hat) for v in arr):
        raise InvalidInputError('non_finite', 'fault_diagnosis holds non-finite estimates')
    if not all(0.0 <= v <= 2.0 for v in msg.mu_hat):
        raise InvalidInputError('implausible', f'mu_hat {list(msg.mu_hat)} outside [0, 2]')
    if not all(abs(v) <= 10.0 * k0 for v in msg.k_hat):
        raise InvalidInputError('implausible', f'k_hat {list(msg.k_hat)} beyond 10 k0')
    if not -1 <= msg.isolated_wheel <= 3:
        raise InvalidInputError('implausible', f'isolated_wheel {msg.isolated_wheel}')

    def arr(values) -> np.ndarray:
        return np.array([float(v) for v in values])

    return DiagnosisOutput(
        t_s=stamp_to_ns(msg.header.stamp) * 1e-9, mu_hat=arr(msg.mu_hat), k_hat=arr(msg.k_hat),
        phi_nm=arr(msg.phi), e_k=arr(msg.e_k), threshold=arr(msg.threshold),
        faulty=np.array([bool(v) for v in msg.faulty]),
        excited=np.array([bool(v) for v in msg.excited]), omega_hat_radps=arr(msg.omega_hat),
        isolated_wheel=int(msg.isolated_wheel),
        detection_time_s=float(msg.detection_time) if msg.isolated_wheel >= 0 else math.nan,
        mu_bar=float(msg.mu_bar), mu_observable=np.array([bool(v) for v in msg.mu_observable]),
        stiffness_factor=float(msg.stiffness_factor) if math.isfinite(msg.stiffness_factor)
        and msg.stiffness_factor > 0.0 else 1.0,
        sensor_fault=np.array([bool(v) for v in msg.sensor_fault]),
        sensor_fault_kind=[SENSOR_KINDS[v] if 0 <= v < len(SENSOR_KINDS) else 'unknown'
                           for v in msg.sensor_fault_kind])


SENSOR_KINDS = ('', 'step', 'frozen', 'implausible')
"""FaultDiagnosis.sensor_fault_kind codes (SENSOR_OK, _STEP, _FROZEN, _IMPLAUSIBLE) -> the core's
kind names (fourwia_diagnosis.sensor_check)."""


def encode_diagnosis(t_ns: int, k0: float, out: DiagnosisOutput | None,
                     inputs_valid: bool = True,
                     new: Callable[[type], Any] | None = None) -> FaultDiagnosis:
    """A diagnosis -> FaultDiagnosis stamped ``t_ns`` (the sample it diagnosed).

    :param k0: nominal motor gain (``k_nominal``), N m per unit control.
    :param out: the estimates; None: only the header, ``k_nominal``, ``excited`` and
        ``inputs_valid`` are set (the caller fills the estimates it holds).
    :param inputs_valid: False: the sample could not be used ("cannot tell"): every wheel
        ``excited = false``, the estimates in ``out`` are the held ones.
    :param new: as encode_sensors'
    """
    msg = new(FaultDiagnosis) if new else FaultDiagnosis()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = 'base_link'
    msg.k_nominal = [float(k0)] * 4
    msg.inputs_valid = bool(inputs_valid)
    msg.excited = ([bool(v) for v in out.excited] if inputs_valid and out is not None
                   else [False] * 4)
    if out is None:
        return msg
    for name, value in diagnosis_fields(out).items():
        setattr(msg, name, value)
    return msg


# ---------------------------------------------------------------- the hot path: bytes

_STAMP = ('header.stamp.sec', 'header.stamp.nanosec')


def split_ns(t_ns: int) -> tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec) of a builtin_interfaces/Time."""
    return divmod(int(t_ns), 1_000_000_000)


def diagnosis_fields(out: DiagnosisOutput) -> dict[str, Any]:
    """The FaultDiagnosis fields of a diagnosis (besides header, k_nominal, inputs_valid and
    excited), as :func:`encode_diagnosis` sets them and :class:`WireEncoder` packs them."""
    threshold = [float(v) for v in out.threshold]
    fields = {
        'mu_hat': [float(v) for v in out.mu_hat],
        'mu_bar': float(out.mu_bar) if math.isfinite(out.mu_bar) else 0.0,
        'k_hat': [float(v) for v in out.k_hat], 'phi': [float(v) for v in out.phi_nm],
        'e_k': [float(v) for v in out.e_k], 'threshold': threshold,
        'detectable': [2.0 * v for v in threshold],        # eq. 39 = 2 x eq. 36
        'omega_hat': [float(v) for v in out.omega_hat_radps],
        'faulty': [bool(v) for v in out.faulty],
        'mu_observable': ([bool(v) for v in out.mu_observable]
                          if out.mu_observable is not None else [False] * 4),
        'stiffness_factor': float(out.stiffness_factor),
        'sensor_fault': [False] * 4, 'sensor_fault_kind': [0] * 4,
        'isolated_wheel': int(out.isolated_wheel),
        'detection_time': (float(out.detection_time_s)
                           if math.isfinite(out.detection_time_s) else 0.0)}
    if out.sensor_fault is not None:
        fields['sensor_fault'] = [bool(v) for v in out.sensor_fault]
        fields['sensor_fault_kind'] = [SENSOR_KINDS.index(v) if v in SENSOR_KINDS else 0
                                       for v in (out.sensor_fault_kind or [''] * 4)]
    return fields


_DIAG_FIELDS = ('mu_hat', 'mu_bar', 'k_hat', 'phi', 'e_k', 'threshold', 'detectable',
                'omega_hat', 'faulty', 'mu_observable', 'stiffness_factor', 'sensor_fault',
                'sensor_fault_kind', 'isolated_wheel', 'detection_time')
_STATUS_FIELDS = ('reference', 'sliding_surface', 'virtual_control', 'achieved',
                  'allocation_residual', 'gains_used', 'solver_iterations', 'solve_time',
                  'safe_mode', 'diagnosis_age')
_TRUTH_FIELDS = ('sim_time', 'k', 'mu', 'torque', 'fx', 'fy', 'fz', 'x', 'y', 'yaw', 'vx', 'vy',
                 'yaw_rate', 'omega', 'road_wheel_angle')


class WireEncoder:
    """The messages a node sends every control period, serialized straight to bytes (one
    fixed-layout template per message, built once): what ``encode_sensors``,
    ``encode_command`` and ``encode_diagnosis`` build, as the bytes those messages serialize
    to, without building message objects. Frame names are fixed per encoder.

    :param frame_id: the body frame of the sensor messages and the driver reference
        (header.frame_id; odom's child frame); the command, diagnosis, status and truth say
        'base_link', as their ``encode_*`` functions do
    :param odom_frame: the frame odom's pose is in
    """

    STATUS_LAYOUTS = 64
    """ControllerStatus carries two strings (mode, fallback): one template per pair, at most
    this many kept (a further pair is packed with a template made for it and not kept)."""

    def __init__(self, frame_id: str = 'base_link', odom_frame: str = 'odom') -> None:
        base = {'header.frame_id': frame_id}
        names = {**base, 'name': list(SENSOR_JOINTS)}
        five = {'position': 5, 'velocity': 5, 'effort': 5}
        self._wheels = Template(JointState, _STAMP + ('position', 'velocity', 'effort'),
                                names, five)
        self._wheels_no_effort = Template(JointState, _STAMP + ('position', 'velocity'),
                                          {**names, 'effort': []}, five)
        self._odom = Template(Odometry, _STAMP + (
            'pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.orientation.z',
            'pose.pose.orientation.w', 'twist.twist.linear.x', 'twist.twist.linear.y',
            'twist.twist.angular.z'), {'header.frame_id': odom_frame, 'child_frame_id': frame_id})
        self._imu = Template(Imu, _STAMP + ('angular_velocity.z', 'linear_acceleration.x',
                                            'linear_acceleration.y'),
                             {**base, 'orientation_covariance': _NO_ORIENTATION})
        body = {'header.frame_id': 'base_link'}
        self._command = Template(JointState, _STAMP + ('effort',),
                                 {**body, 'name': list(WHEEL_JOINTS)}, {'effort': 4})
        self._reference = Template(DriverReference, _STAMP + (
            'desired_speed', 'road_wheel_angle', 'corrective_angle'), base)
        self._diagnosis = Template(FaultDiagnosis, _STAMP + (
            'k_nominal', 'inputs_valid', 'excited') + _DIAG_FIELDS, body)
        self._truth = Template(PlantTruth, _STAMP + _TRUTH_FIELDS, body)
        self._clock = Template(ClockMsg, ('clock.sec', 'clock.nanosec'))
        self._body = body
        self._status: dict[tuple[str, str], Template] = {}

    def sensors(self, sample: SensorSample, t_ns: int,
                wheel_angle_rad: Sequence[float]) -> tuple[bytes, bytes, bytes]:
        """The bytes of :func:`encode_sensors`' (wheel_states, odom, imu) of one sample."""
        sec, nsec = split_ns(t_ns)
        position = [float(a) for a in wheel_angle_rad] + [float(sample.delta_rad)]
        velocity = [float(w) for w in sample.omega_radps] + [0.0]
        applied = sample.applied_torque_nm
        if applied is None:
            js = self._wheels_no_effort.pack(sec, nsec, position, velocity)
        else:
            js = self._wheels.pack(sec, nsec, position, velocity,
                                   [float(v) for v in applied] + [math.nan])
        half = 0.5 * float(sample.psi_rad)
        odom = self._odom.pack(sec, nsec, float(sample.x_m), float(sample.y_m), math.sin(half),
                               math.cos(half), float(sample.vx_mps), float(sample.vy_mps),
                               float(sample.yaw_rate_radps))
        imu = self._imu.pack(sec, nsec, float(sample.yaw_rate_radps), float(sample.ax_mps2),
                             float(sample.ay_mps2))
        return js, odom, imu

    def clock(self, t_ns: int) -> bytes:
        """A rosgraph_msgs/Clock of ``t_ns``."""
        return self._clock.pack(*split_ns(t_ns))

    def command(self, torque_nm: Sequence[float], t_ns: int) -> bytes:
        """The bytes of :func:`encode_command`."""
        sec, nsec = split_ns(t_ns)
        return self._command.pack(sec, nsec, [float(v) for v in torque_nm])

    def reference(self, t_ns: int, desired_speed: float, road_wheel_angle: float,
                  corrective_angle: float) -> bytes:
        """A DriverReference stamped ``t_ns``."""
        sec, nsec = split_ns(t_ns)
        return self._reference.pack(sec, nsec, float(desired_speed), float(road_wheel_angle),
                                    float(corrective_angle))

    def diagnosis(self, t_ns: int, k0: float, out: DiagnosisOutput) -> bytes:
        """The bytes of :func:`encode_diagnosis` of a diagnosis with valid inputs."""
        sec, nsec = split_ns(t_ns)
        f = diagnosis_fields(out)
        return self._diagnosis.pack(sec, nsec, [float(k0)] * 4, True,
                                    [bool(v) for v in out.excited],
                                    *(f[k] for k in _DIAG_FIELDS))

    def truth(self, t_ns: int, values: dict[str, Any]) -> bytes:
        """A PlantTruth stamped ``t_ns`` from its field values (``_TRUTH_FIELDS`` keys)."""
        sec, nsec = split_ns(t_ns)
        return self._truth.pack(sec, nsec, *(values[k] for k in _TRUTH_FIELDS))

    def status(self, t_ns: int, mode: str, fallback: str, values: dict[str, Any]) -> bytes:
        """A ControllerStatus stamped ``t_ns`` (the other fields from ``values``)."""
        key = (mode, fallback)
        template = self._status.get(key)
        if template is None:
            template = Template(ControllerStatus, _STAMP + _STATUS_FIELDS,
                                {**self._body, 'mode': mode, 'fallback': fallback})
            if len(self._status) < self.STATUS_LAYOUTS:
                self._status[key] = template
        sec, nsec = split_ns(t_ns)
        return template.pack(sec, nsec, *(values[k] for k in _STATUS_FIELDS))


# ---------------------------------------------------------------- the hot path: reading bytes

class Decoded(NamedTuple):
    """A message read and checked by a :class:`FastReader`: its stamp (integer ns, a valid
    stamp) and the value ``decode_part`` (or ``decode_reference`` / ``decode_command``) gives
    for it."""

    t_ns: int
    value: Any


_COV = ('covariance',)


def _stamp_ok(sec: int, nsec: int) -> bool:
    return sec >= 0 and nsec < 1_000_000_000


def _check_wheels(v: tuple) -> tuple | None:
    sec, nsec, position, velocity, *effort = v
    omega, delta = velocity[:4], position[4]
    limit = LIMITS['omega_radps']
    if not (_stamp_ok(sec, nsec) and math.isfinite(sum(omega) + delta)
            and max(map(abs, omega)) <= limit and abs(delta) <= LIMITS['delta_rad']):
        return None
    applied = None
    if effort:
        torque_limit = LIMITS['torque_nm']
        applied = np.array([e if abs(e) <= torque_limit else math.nan for e in effort[0][:4]])
    return Decoded(sec * 1_000_000_000 + nsec, (np.array(omega), delta, applied))


def _check_odom(v: tuple) -> tuple | None:
    sec, nsec, px, py, qx, qy, qz, qw, vx, vy, r = v[:11]
    speed, norm_sq = LIMITS['speed_mps'], qx * qx + qy * qy + qz * qz + qw * qw
    if not (_stamp_ok(sec, nsec) and math.isfinite(px + py + qx + qy + qz + qw + vx + vy + r)
            and abs(norm_sq - 1.0) <= 0.02 and abs(vx) <= speed and abs(vy) <= speed
            and abs(r) <= LIMITS['yaw_rate_radps']):
        return None
    return Decoded(sec * 1_000_000_000 + nsec, (px, py, _yaw(qx, qy, qz, qw), vx, vy, r))


def _check_imu(v: tuple) -> tuple | None:
    sec, nsec, ax, ay, wz = v[:5]
    accel = LIMITS['accel_mps2']
    if not (_stamp_ok(sec, nsec) and math.isfinite(ax + ay + wz) and abs(ax) <= accel
            and abs(ay) <= accel and abs(wz) <= LIMITS['yaw_rate_radps']):
        return None
    return Decoded(sec * 1_000_000_000 + nsec, (ax, ay))


def _check_reference(v: tuple) -> tuple | None:
    sec, nsec, v_des, delta = v[:4]
    if not (_stamp_ok(sec, nsec) and math.isfinite(v_des + delta)
            and abs(v_des) <= LIMITS['speed_mps'] and abs(delta) <= LIMITS['delta_rad']):
        return None
    return Decoded(sec * 1_000_000_000 + nsec, (v_des, delta))


def _check_command(v: tuple) -> tuple | None:
    sec, nsec, effort = v
    if not (_stamp_ok(sec, nsec) and math.isfinite(sum(effort))
            and max(map(abs, effort)) <= LIMITS['torque_nm']):
        return None
    return Decoded(sec * 1_000_000_000 + nsec, np.array(effort))


def _wheel_layouts(view: Any) -> list[Template]:
    if list(view.name) != list(SENSOR_JOINTS) or len(view.position) != 5 or \
            len(view.velocity) != 5 or len(view.effort) not in (0, 5):
        return []
    fixed = {'header.frame_id': view.header.frame_id, 'name': list(SENSOR_JOINTS)}
    if view.effort:
        return [Template(JointState, _STAMP + ('position', 'velocity', 'effort'), fixed,
                         {'position': 5, 'velocity': 5, 'effort': 5})]
    return [Template(JointState, _STAMP + ('position', 'velocity'), {**fixed, 'effort': []},
                     {'position': 5, 'velocity': 5})]


def _odom_layouts(view: Any) -> list[Template]:
    pose, twist = 'pose.pose.', 'twist.twist.'
    return [Template(Odometry, _STAMP + tuple(pose + f for f in (
        'position.x', 'position.y', 'orientation.x', 'orientation.y', 'orientation.z',
        'orientation.w')) + tuple(twist + f for f in ('linear.x', 'linear.y', 'angular.z')) + (
        pose + 'position.z', twist + 'linear.z', twist + 'angular.x', twist + 'angular.y',
        'pose.covariance', 'twist.covariance'),
        {'header.frame_id': view.header.frame_id, 'child_frame_id': view.child_frame_id})]


def _imu_layouts(view: Any) -> list[Template]:
    return [Template(Imu, _STAMP + (
        'linear_acceleration.x', 'linear_acceleration.y', 'angular_velocity.z',
        'linear_acceleration.z', 'angular_velocity.x', 'angular_velocity.y', 'orientation.x',
        'orientation.y', 'orientation.z', 'orientation.w', 'orientation_covariance',
        'angular_velocity_covariance', 'linear_acceleration_covariance'),
        {'header.frame_id': view.header.frame_id})]


def _reference_layouts(view: Any) -> list[Template]:
    return [Template(DriverReference, _STAMP + (
        'desired_speed', 'road_wheel_angle', 'corrective_angle'),
        {'header.frame_id': view.header.frame_id})]


def _command_layouts(view: Any) -> list[Template]:
    if list(view.name) != list(WHEEL_JOINTS) or len(view.effort) != 4 or view.position or \
            view.velocity:
        return []
    return [Template(JointState, _STAMP + ('effort',), {
        'header.frame_id': view.header.frame_id, 'name': list(WHEEL_JOINTS), 'position': [],
        'velocity': []}, {'effort': 4})]


_READERS = {'wheel_states': (_wheel_layouts, _check_wheels),
            'odom': (_odom_layouts, _check_odom), 'imu': (_imu_layouts, _check_imu),
            'reference': (_reference_layouts, _check_reference),
            'command': (_command_layouts, _check_command)}


class FastReader:
    """The fast path of one input: serialized bytes of a known layout -> :class:`Decoded`,
    with the rules of the general decoder (stamp valid, finite, lengths and joint names by
    the layout, plausibility limits), or None: decode that message the general way
    (:class:`fourwia_ros.cdr.Codec` + ``decode_part``), which refuses it with the reason or
    takes it.

    Layouts are learnt: :meth:`learn` is given each message decoded the general way and
    keeps the layout of a well-formed one (its frame and joint names, its lengths); at most
    :attr:`MAX_LAYOUTS`.

    :param part: 'wheel_states', 'odom', 'imu' (``decode_part``'s value), 'reference'
        (``decode_reference``'s) or 'command' (``decode_command``'s)
    :raises KeyError: another part name
    """

    MAX_LAYOUTS = 4

    def __init__(self, part: str) -> None:
        self.part = part
        self._layouts_of, self._check = _READERS[part]
        self._layouts: list[Template] = []
        self._seen: set = set()
        self.fast = 0          # messages taken by the fast path

    def read(self, data: bytes) -> Decoded | None:
        """The message, read and checked, or None (see the class doc)."""
        for layout in self._layouts:
            values = layout.unpack(data)
            if values is not None:
                out = self._check(values)
                if out is not None:
                    self.fast += 1
                return out
        return None

    def learn(self, view: Any) -> None:
        """Keep the layout of a message decoded the general way (see the class doc)."""
        if len(self._layouts) >= self.MAX_LAYOUTS:
            return
        key = (getattr(view.header, 'frame_id', None), getattr(view, 'child_frame_id', None),
               tuple(getattr(view, 'name', ())), len(getattr(view, 'effort', ())),
               len(getattr(view, 'position', ())), len(getattr(view, 'velocity', ())))
        if key in self._seen or len(self._seen) >= 16 * self.MAX_LAYOUTS:
            return
        self._seen.add(key)
        self._layouts += self._layouts_of(view)
