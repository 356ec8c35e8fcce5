"""The input gate: the rules every message a node takes must pass, in one place.

A message that fails a rule raises :class:`InvalidInputError`, whose ``kind`` names the rule; the
node counts it per kind (``refused_<kind>`` on /diagnostics) and logs it once per episode
(:meth:`fourwia_ros.base_node.FourwiaNode.input_error`). Pure Python (no rclpy).

Rules (each refuses the whole message or sample; the kind is in brackets):

* header stamps with nanosec < 1e9 and sec >= 0 [bad_stamp]: :func:`check_stamp`, run once per
  message by the node base (:meth:`~fourwia_ros.base_node.FourwiaNode.input_stamp`) before
  anything else reads the message;
* per node (:class:`SampleGate`): a stamp equal to the newest one already taken
  [stamp_repeated], older [stamp_backwards], or more than ``future_tolerance_s`` ahead of the
  node's clock [stamp_future];
* every value the nodes use is finite [non_finite]: :func:`finite`;
* JointState arrays as long as ``name`` [bad_length]; each expected joint exactly once
  [bad_names]; no joint the topic does not define [unknown_names]: :func:`joint_index`;
* absolute plausibility, :data:`LIMITS` [implausible]: :func:`within`; odometry orientation a
  unit quaternion [implausible];
* change since the last accepted sample within what the vehicle can do in the elapsed time plus
  a noise margin, :data:`RATE_LIMITS` [implausible_jump]: a glitch (one or a few samples) never
  reaches an estimator, a real change is followed once the elapsed-time allowance covers it.

The content rules are applied by the decoders of :mod:`fourwia_ros.messages`, while they read
each value, so a message is read once.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from fourwia_model import WHEELS
from fourwia_model.contracts import SensorSample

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
    """A message refused by an input rule.

    :param kind: short rule name ('non_finite', 'bad_length', 'bad_names', 'implausible', ...).
    :param detail: human-readable reason.
    """

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f'{kind}: {detail}')
        self.kind = kind
        self.detail = detail


def check_stamp(stamp: Any) -> int:
    """A header stamp (builtin_interfaces/Time) -> integer nanoseconds, refusing malformed ones.

    :raises InvalidInputError: [bad_stamp] negative seconds or nanosec >= 1e9.
    """
    if stamp.sec < 0 or not 0 <= stamp.nanosec < 1_000_000_000:
        raise InvalidInputError('bad_stamp', f'stamp sec={stamp.sec} nanosec={stamp.nanosec}')
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def finite(where: str, values: Sequence[float]) -> None:
    """:raises InvalidInputError: [non_finite] a value of ``values`` is nan or infinite."""
    for v in values:
        if not math.isfinite(v):
            raise InvalidInputError('non_finite', f'{where} holds {v}')


def within(where: str, value: float, limit: float) -> None:
    """:raises InvalidInputError: [implausible] |value| > limit."""
    if abs(value) > limit:
        raise InvalidInputError('implausible', f'{where} = {value:.4g} beyond +/-{limit:g}')


def joint_index(names: Sequence[str], joints: Sequence[str]) -> list[int]:
    """Index in ``names`` (a JointState's) of each of ``joints``, in the order of ``joints``.

    :raises InvalidInputError: [bad_names] a name repeated or a joint missing;
        [unknown_names] a name that is not one of ``joints``.
    """
    names = list(names)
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


class SampleGate:
    """Per-node checks of a stream of samples: stamp order, stamps from the future, rates.

    The node feeds it the stamp of each message (:meth:`check_stamp`, or :meth:`check_future`
    for a stream without order, e.g. commands) and each complete sample (:meth:`check_sample`,
    then :meth:`accept` if it is used).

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
        self.check_future(t_ns, now_ns)

    def check_future(self, t_ns: int, now_ns: int) -> None:
        """Refuse a stamp more than ``future_tolerance_s`` ahead of the node's clock.

        :param now_ns: the node's clock; 0 = unknown: nothing is refused.
        :raises InvalidInputError: stamp_future.
        """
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
