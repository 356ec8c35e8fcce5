"""diagnosis_node: the four per-wheel fault estimators (paper Sec. 3) on the ROS graph.

Inputs: ``wheel_states``, ``odom``, ``imu`` (one sample per stamp, paired by header.stamp).
The sample stamped t_k is diagnosed with the control signals its ``wheel_states`` effort says
the motor drivers executed over the period ending at t_k (fourwia_diagnosis.pairing: the
plant's or the inverters' own report, so a late controller, a held command or a safe ramp are
diagnosed with what was applied); a sample is answered as soon as its three messages are here.
Only with ``applied_source: previous_command`` (recordings made before wheel_states carried
the effort) does the node subscribe ``wheel_torque_cmd`` and pair the sample with the command
stamped t_{k-1}, the old assumption. Outputs: ``fault_diagnosis`` (fourwia_msgs/FaultDiagnosis,
latched so a late joiner gets the newest) for every sample, and ``/diagnostics`` (one status per
wheel: OK healthy, WARN cannot tell, ERROR faulty) at ``diagnostics_rate_hz`` and at once on a
change. Each fault onset is logged once.

The gains and rules are the keys of config/diagnosis.yaml, declared as parameters of this node.

Bad and stale input (rules of fourwia_ros.gate; each refusal counted per kind, logged once
per episode, shown on ``/diagnostics``):

* a message failing its checks (non-finite, lengths, joint names, implausible, bad stamp) or
  with a stamp at or before the newest sample taken, or more than ``future_tolerance_s`` ahead
  of the node's clock, is dropped (in lockstep a bad part stamped with the current sim time
  completes its sample as invalid, so the sample is answered);
* a complete sample that is invalid, moved faster than the vehicle can (SampleGate), or whose
  applied torque is not reported, of the wrong length or unknown (NaN; counted
  ``refused_applied_missing`` / ``_applied_bad_length`` / ``_applied_unknown``), or (legacy
  pairing) whose command never came, is not given to the estimator. A ``fault_diagnosis``
  is published for it all the same: the held estimates and fault flags, every wheel
  ``excited = false`` ("cannot tell") and ``inputs_valid = false``. Nothing is raised or
  cleared from such a sample;
* realtime: no sample for ``input_timeout_s`` (wall) = inputs stale: ``/diagnostics`` says
  "cannot tell (inputs stale)" for every wheel until samples return (the estimates are held:
  the estimator only moves on samples).

A managed node (fourwia_ros.base_node): configure reads and checks the gains and builds the
estimator; only an active node takes samples and commands and publishes ``fault_diagnosis``
(inactive, inputs are dropped; its input status stays on ``/diagnostics``); cleanup drops the
estimator (the next configure starts from the initial estimates).
"""

from __future__ import annotations

from functools import partial
import math
import time

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import Imu, JointState

from fourwia_diagnosis.config import _KEY_TO_FIELD, config_from_parameters, load_diagnosis_config
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_diagnosis.pairing import CommandPairing, applied_control
from fourwia_model import WHEELS
from fourwia_model.actuators import applied_u
from fourwia_model.tire import load_tire_model
from fourwia_msgs.msg import FaultDiagnosis
from fourwia_ros.base_node import FourwiaNode
from fourwia_ros.diagnostics import (
    diagnostic_array,
    diagnostic_status,
    refused_values,
    timing_values,
)
from fourwia_ros.gate import InvalidInputError, SampleGate
from fourwia_ros.messages import (
    Decoded,
    FastReader,
    WireEncoder,
    decode_command,
    decode_part,
    encode_diagnosis,
    ns_to_stamp,
    sample_from_parts,
)
from fourwia_ros.params import ParameterError
from fourwia_ros.qos import DIAGNOSIS_QOS, OUTPUT_QOS, SENSOR_QOS
from fourwia_ros.run import run_node
from fourwia_ros.sync import StampSync
from fourwia_ros.timing import PeriodWatch


class DiagnosisNode(FourwiaNode):
    """Runs FaultDiagnoser on each sensor sample with the command it answers."""

    def __init__(self) -> None:
        super().__init__('diagnosis_node')

    def configure(self) -> None:
        """Parameters, the estimator, publishers, subscriptions, timers."""
        p = self.param
        rate = p('rate_hz', 200.0, 'sample rate the observer is discretised for, Hz', lo=10.0,
                 hi=2000.0, read_only=True)
        self.diag_rate = p('diagnostics_rate_hz', 2.0, '/diagnostics publish rate, Hz',
                           lo=0.1, hi=100.0)
        future_tol = p('future_tolerance_s', 0.5, "a message stamped further ahead of this "
                       "node's clock is refused, s", lo=0.001, hi=60.0, read_only=True)
        self.wait_cmd_s = p('lockstep_command_wait_s', 2.0, 'lockstep: wall time a sample '
                            'waits for the command it needs before it is skipped, s', lo=0.0,
                            hi=60.0)
        self.applied_source = p('applied_source', 'sample', "where u comes from: 'sample' (the "
                                "wheel_states effort: what the drivers executed) or "
                                "'previous_command' (the command stamped t_{k-1}: only for "
                                "recordings made before wheel_states carried it)",
                                choices=('sample', 'previous_command'), read_only=True)
        self.input_timeout_s = p('input_timeout_s', 0.1, 'realtime: no sensor sample for this '
                                 'long (wall) = inputs stale, every wheel "cannot tell", s',
                                 lo=0.005, hi=60.0)
        defaults = load_diagnosis_config()
        self._config_keys = {}
        values = {}
        for key, field in _KEY_TO_FIELD.items():
            default = getattr(defaults, field)
            if isinstance(default, bool):
                pass
            elif isinstance(default, (int, float)):
                default = float(default)
            values[key] = p(key, default, f'diagnosis config {field} (see config/diagnosis.yaml)')
            self._config_keys[key] = field
        try:
            config = config_from_parameters(values)
        except ValueError as err:
            raise ParameterError(str(err)) from None
        self.values = values
        params = self.vehicle_params()
        self.k0 = params.k0
        self.u_min, self.u_max = params.u_min, params.u_max
        try:
            self.diagnoser = FaultDiagnoser(params, load_tire_model(), config, 1.0 / rate)
        except ValueError as err:
            raise ParameterError(str(err)) from None
        self.add_on_set_parameters_callback(self._check_config)

        self.pub = self.create_publisher(FaultDiagnosis, 'fault_diagnosis', DIAGNOSIS_QOS)
        self.wire = WireEncoder() if self.wire_cdr else None
        self.sync = StampSync(('wheel_states', 'odom', 'imu'))
        self.gate = SampleGate(future_tol)
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        # the fast path of each input (fourwia_ros.messages.FastReader: same rules, one unpack)
        self.readers = {part: FastReader(part) for part in self.sync.parts}
        self.decoders = {part: partial(decode_part, part) for part in self.sync.parts}
        for msg_type, part in ((JointState, 'wheel_states'), (Odometry, 'odom'), (Imu, 'imu')):
            self.create_decoded_subscription(msg_type, part, partial(self.on_part, part),
                                             SENSOR_QOS, self.readers[part])
        self.legacy = self.applied_source == 'previous_command'
        if self.legacy:
            # Transient local (the controller publishes OUTPUT_QOS): a command published
            # before this reader matched (start-up, a restart) is still delivered.
            self.create_decoded_subscription(JointState, 'wheel_torque_cmd', self.on_command,
                                             OUTPUT_QOS)
        self.pairing = CommandPairing()   # legacy: samples waiting for the command before them
        self.last_out = None
        self.last_levels: tuple | None = None
        self.last_diag_pub_s = -math.inf
        self.announced = [False] * 4
        self.samples = 0
        self.cannot_tell = 0          # samples answered with "cannot tell" (inputs not usable)
        self.command_wait_max_s = 0.0   # longest wall wait of a sample for its command
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.last_sample_wall: float | None = None
        self.stale = False
        self.stale_entries = 0
        self.watch = PeriodWatch(1.0 / rate)   # complete samples: periods, late answers
        self.create_timer(0.05, self.watchdog, clock=self.wall)
        self.create_timer(1.0, self.publish_input_status, clock=self.wall)
        self.get_logger().info(f'diagnosis_node: {rate:g} Hz, k0 {self.k0:g}, known_mu '
                               f'{config.known_mu}, d0 {config.d0_n:g} N')

    def _check_config(self, params: list) -> SetParametersResult:
        return self.refuse_fixed_config(
            params, self._config_keys, config_from_parameters,
            'diagnosis gains are fixed while running (the estimates depend on them): restart '
            'the node with the new value')

    @staticmethod
    def wall_s() -> float:
        """Steady wall time, s (CLOCK_MONOTONIC, the clock of the node's STEADY_TIME timers)."""
        return time.monotonic()

    # ------------------------------------------------------------ inputs
    def on_part(self, part: str, msg) -> None:
        """One part of a sample: a message view, or (fast path) its checked Decoded value."""
        if not self.lifecycle_active:
            return
        t_ns = msg.t_ns if type(msg) is Decoded else self.input_stamp(part, msg)
        if t_ns is None:
            return
        admitted = self.admit_part(part, t_ns, msg, self.decoders[part], self.gate,
                                   self.lockstep)
        if admitted is None:
            return
        done = self.sync.add(part, t_ns, *admitted)
        if done is None:
            return
        self.gate.take(t_ns)
        self.last_sample_wall = self.wall_s()
        self.watch.tick(self.last_sample_wall)
        sample = None
        if self.sync.invalid_parts:
            reason = 'invalid ' + ', '.join(self.sync.invalid_parts)
        else:
            sample = sample_from_parts(t_ns, done['wheel_states'], done['odom'], done['imu'])
            try:
                self.gate.check_sample(sample)
                self.gate.accept(sample)
                reason = ''
            except InvalidInputError as err:
                self.input_error(err.kind, f'sample at {t_ns * 1e-9:.3f} s: {err.detail}')
                sample, reason = None, err.kind
        if self.legacy:
            self.pairing.add_sample(t_ns, sample, reason, self.wall_s())
            self.drain()
            return
        if sample is not None:
            u, reason = applied_control(sample, self.k0, self.u_min, self.u_max)
            if u is not None:
                self.diagnose(t_ns, sample, u)
                return
            self.input_error(reason, f'sample at {t_ns * 1e-9:.3f} s: applied torque '
                             f'{reason[len("applied_"):].replace("_", " ")}')
        self.publish_cannot_tell(t_ns, reason)

    def on_command(self, msg: JointState) -> None:
        if not self.lifecycle_active:
            return
        t_ns = self.input_stamp('wheel_torque_cmd', msg)
        if t_ns is None:
            return
        try:
            torque = decode_command(msg)
            self.gate.check_future(t_ns, self.now_ns())
        except InvalidInputError as err:
            self.input_error(err.kind, f'wheel_torque_cmd: {err.detail}')
            return
        pending = self.pairing.pending
        if pending and next(iter(pending.values())).prev_ns == t_ns:
            self.watch.late += 1     # a sample was here before the command it needs
        # What the plant applies: the command clipped to the motor-driver input range.
        self.pairing.add_command(t_ns, applied_u(torque, self.k0, self.u_min, self.u_max))
        self.drain()

    def drain(self) -> None:
        """Legacy pairing: diagnose waiting samples, in order, once each one's command is here.

        A sample whose command has not come is skipped ("cannot tell") in realtime as soon as a
        newer sample is here; in lockstep only after ``lockstep_command_wait_s`` (wall): there
        the command is only late (a reliable sample re-sent by DDS), and skipping would make the
        run differ from the in-process one.
        """
        max_wait = self.wait_cmd_s if self.lockstep else None
        for p in self.pairing.pop_ready(self.wall_s(), max_wait):
            if p.sample is not None:
                self.command_wait_max_s = max(self.command_wait_max_s, p.waited_s)
                self.diagnose(p.t_ns, p.sample, p.u)
                continue
            if p.reason == 'missing_command':
                self.input_error('missing_command', f'no command for {p.prev_ns * 1e-9:.3f} s')
            self.publish_cannot_tell(p.t_ns, p.reason)

    # ------------------------------------------------------------ outputs
    def diagnose(self, t_ns: int, sample, u: np.ndarray) -> None:
        try:
            out = self.diagnoser.update(sample, u)
        except ValueError as err:
            self.input_error('rejected_by_estimator', str(err))
            self.publish_cannot_tell(t_ns, 'rejected_by_estimator')
            return
        self.input_ok()
        self.samples += 1
        self.last_out = out
        if self.wire is not None:
            self.publish(self.pub, self.wire.diagnosis(t_ns, self.k0, out))
        else:
            self.publish(self.pub, encode_diagnosis(t_ns, self.k0, out))
        if not self.lockstep:
            age = (self.now_ns() - t_ns) * 1e-9
            self.watch.age(age)
            if age > self.watch.period_s:
                self.watch.missed += 1    # the controller's next cycle is due before this
        for i, w in enumerate(WHEELS):
            if out.faulty[i] and not self.announced[i]:
                self.announced[i] = True
                self.get_logger().error(
                    f'FAULT on wheel {w} at t = {sample.t_s:.3f} s: k_hat {out.k_hat[i]:.2f} '
                    f'(k0 {self.k0:g}), e_k {out.e_k[i]:+.3f}, threshold {out.threshold[i]:.3f}')
            elif not out.faulty[i] and self.announced[i]:
                self.announced[i] = False
                self.get_logger().info(f'wheel {w} fault cleared at t = {sample.t_s:.3f} s')
        self.publish_diagnostics(sample.t_s, out, t_ns)

    def publish_cannot_tell(self, t_ns: int, reason: str) -> None:
        """A sample the estimator could not use: held estimates, every wheel "cannot tell"."""
        self.cannot_tell += 1
        out = self.diagnoser.last_output
        msg = encode_diagnosis(t_ns, self.k0, out, inputs_valid=False)
        if out is None:
            cfg = self.diagnoser.config
            msg.mu_hat = [float(cfg.mu_known if cfg.known_mu else cfg.mu_init)] * 4
            msg.k_hat = [float(self.k0)] * 4
            msg.threshold = [math.inf] * 4
            msg.detectable = [math.inf] * 4
            msg.isolated_wheel = -1
        self.publish(self.pub, msg)
        if out is not None:
            self.publish_diagnostics(t_ns * 1e-9, out, t_ns, cannot_tell=f'inputs {reason}')

    def publish_diagnostics(self, t_s: float, out, stamp_ns: int, cannot_tell: str = '') -> None:
        """Per-wheel status on /diagnostics (stamped ``stamp_ns``) when a level changed or
        1 / diagnostics_rate_hz has passed (by ``t_s``)."""
        if cannot_tell:
            levels = tuple(DiagnosticStatus.ERROR if out.faulty[i] else DiagnosticStatus.WARN
                           for i in range(4))
        else:
            levels = tuple(DiagnosticStatus.ERROR if out.faulty[i] else (
                DiagnosticStatus.OK if out.excited[i] else DiagnosticStatus.WARN)
                for i in range(4))
        key = (levels, cannot_tell)
        if key == self.last_levels and t_s - self.last_diag_pub_s < 1.0 / self.diag_rate:
            return
        self.last_levels = key
        self.last_diag_pub_s = t_s
        statuses = []
        for i, w in enumerate(WHEELS):
            text = {DiagnosticStatus.ERROR: 'motor/driver fault',
                    DiagnosticStatus.OK: 'healthy',
                    DiagnosticStatus.WARN: f'cannot tell ({cannot_tell or "low excitation"})'
                    }[levels[i]]
            statuses.append(diagnostic_status(
                f'fourwia/diagnosis/wheel_{w}', levels[i], text, f'motor_{w}',
                {'mu_hat': float(out.mu_hat[i]), 'k_hat': float(out.k_hat[i]),
                 'phi_nm': float(out.phi_nm[i]), 'e_k': float(out.e_k[i]),
                 'threshold': float(out.threshold[i]), 'excited': bool(out.excited[i])}))
        self.publish(self.pub_diag, diagnostic_array(ns_to_stamp(stamp_ns), statuses,
                                                     self.get_namespace()))

    # ------------------------------------------------------------ staleness, input status
    def watchdog(self) -> None:
        """Realtime: inputs stale when no sample came for input_timeout_s (wall)."""
        if not self.lifecycle_active:
            return
        if self.lockstep:
            if self.pairing.pending:
                self.drain()      # the command wait of the oldest sample may have run out
            return
        if self.last_sample_wall is None:
            return
        age = self.wall_s() - self.last_sample_wall
        stale = age > self.input_timeout_s
        if stale and not self.stale:
            self.stale_entries += 1
            self.log_event('stale', f'no sensor sample for {age:.2f} s: inputs stale, '
                           'estimates held, every wheel "cannot tell"')
            out = self.diagnoser.last_output
            if out is not None:
                self.last_levels = None
                self.publish_diagnostics(self.last_diag_pub_s, out, self.now_ns(),
                                         cannot_tell='inputs stale')
        elif not stale and self.stale:
            self.log_event('fresh', 'sensor samples are back', 'info')
        self.stale = stale

    def input_ages(self) -> tuple[float, float]:
        """(sensor sample age, command age) by this node's clock, s (inf before the first)."""
        now = self.now_ns()
        newest = self.gate.newest_ns
        sample_age = math.inf if newest is None else max(0.0, (now - newest) * 1e-9)
        newest_cmd = self.pairing.newest_cmd_ns   # legacy pairing only (else no commands)
        cmd_age = math.inf if newest_cmd is None else max(0.0, (now - newest_cmd) * 1e-9)
        return sample_age, cmd_age

    def publish_input_status(self) -> None:
        sample_age, cmd_age = self.input_ages()
        bad = self.stale or any(self._episodes.values())
        level = DiagnosticStatus.WARN if bad else DiagnosticStatus.OK
        message = ('inputs stale: estimates held' if self.stale else
                   'refusing inputs: ' + ', '.join(k for k, v in self._episodes.items() if v)
                   if bad else 'ok')
        status = diagnostic_status(
            'fourwia/diagnosis/inputs', level, message, 'diagnosis_node',
            {'sample_age_s': sample_age, 'command_age_s': cmd_age, 'stale': self.stale,
             'applied_source': self.applied_source,
             'samples_diagnosed': self.samples,
             'command_wait_max_s': self.command_wait_max_s, 'stale_entries': self.stale_entries,
             'cannot_tell_samples': self.cannot_tell,
             'sync_dropped': self.sync.dropped, 'sync_duplicates': self.sync.duplicates,
             **refused_values(self.input_errors), **timing_values(self.timing_values())})
        self.publish(self.pub_diag, diagnostic_array(self.get_clock().now().to_msg(), [status],
                                                     self.get_namespace()))

    def timing_values(self) -> dict:
        """Deadline figures (fourwia_ros.timing): periods between complete samples,
        diagnoses published more than one period after their sample's stamp (missed), samples
        that waited for their command (late commands), worst sample age (realtime)."""
        return self.watch.values()


def main(args=None) -> int:
    return run_node(DiagnosisNode, args)
