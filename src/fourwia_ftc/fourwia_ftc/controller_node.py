"""controller_node: sliding-mode control and allocation (paper Sec. 4) on the ROS graph.

Inputs: ``wheel_states``, ``odom``, ``imu``, ``driver/reference`` (paired by header.stamp) and
``fault_diagnosis``. For the sample stamped t_k the controller uses the diagnosis of the previous
sample t_{k-1}: the diagnosis of t_k runs in parallel with this cycle, as it would onboard. In
``lockstep`` (use_sim_time) it waits for exactly that diagnosis, so runs are repeatable; in
realtime it takes the newest one it has and never waits.

The pairing, the fault memory and the safe command are the ftc core's (``fourwia_ftc.pairing``,
``fault_memory``, ``safe_command``; the in-process loop runs the same classes); this node
decodes, gates, logs and publishes.

Outputs: ``wheel_torque_cmd`` (JointState, effort = k0 u per wheel, N m, stamped t_k) and
``controller/status`` (fourwia_msgs/ControllerStatus).

Bad input (rules of fourwia_ros.gate, counted per kind, logged once per episode, on
``/diagnostics``): a message failing its checks, or stamped at or before the newest sample taken,
or more than ``future_tolerance_s`` ahead of the node's clock, is dropped (in lockstep a bad part
stamped with the current sim time completes its sample as invalid, so the sample is answered).
A sample re-sent by the plant (lockstep: our answer was lost) is answered again.

Safe command (``ControllerStatus.safe_mode`` true, the reason in ``fallback``), sent for a
complete sample that is invalid, moved faster than the vehicle can (SampleGate), is refused by
the controller core, or (realtime) is older than ``state_timeout_s`` when it arrives: the last
good command is held for ``safe_hold_s`` after the last good sample, then every torque ramps to
zero at ``safe_ramp_nm_per_s`` (time by the sample stamps in lockstep, by the node's clock in
realtime). When good samples return the controller resumes at once; after a safe episode longer
than ``state_timeout_s`` its core is reset first (filters restart from the measurements; the
fault flags come back with the next diagnosis). No sample at all (realtime): nothing is sent,
and the plant's own command timeout applies (plant_node: safe ramp to zero).

Diagnosis: a ``fault_diagnosis`` that is non-finite, implausible (mu_hat outside [0, 2], k_hat
beyond 10 k0, isolated wheel outside -1..3) or from the future is dropped. When the newest
diagnosis is older than ``diagnosis_timeout_s`` the controller keeps controlling on the last
estimates (a fault flagged before stays compensated; see ``fault_memory_clear_s`` for a
restarted diagnosis node) and says so: the log (once),
``/diagnostics`` (WARN) and ``ControllerStatus.diagnosis_age``; a restarted diagnosis node's
fresh estimates are used as soon as they come. Every command is finite and within
[k0 u_min, k0 u_max] (clipped as a last guard).

A managed node (fourwia_ros.base_node): configure reads and checks the gains and builds the
controller (a refused gain leaves it unconfigured, with the reason); only an active controller
answers samples. Deactivation stops control at once: the samples that follow are answered with
the last command ramped to zero at ``safe_ramp_nm_per_s`` (no hold; by the sample stamps in
lockstep, by the node's clock in realtime), ``ControllerStatus.fallback`` 'deactivated', and
after the first all-zero command the controller sends nothing. It keeps taking the diagnosis
while inactive (so a re-activated controller does not wait for one); re-activation restarts
the core from the measurements.
"""

from __future__ import annotations

from functools import partial
import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import Imu, JointState

from fourwia_ftc.config import MODES, config_from_dict, load_controller_config, parameter_name
from fourwia_ftc.controller import FaultTolerantController
from fourwia_ftc.fault_memory import FaultMemory
from fourwia_ftc.pairing import DiagnosisPairing, PendingSample
from fourwia_ftc.safe_command import SafeCommand
from fourwia_model.actuators import (
    SAFE_HOLD_S,
    SAFE_RAMP_NM_PER_S,
    SafeRamp,
    clip_torque,
    torque_to_u,
)
from fourwia_model.tire import load_tire_model
from fourwia_msgs.msg import ControllerStatus, DriverReference, FaultDiagnosis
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
    decode_diagnosis,
    decode_part,
    decode_reference,
    encode_command,
    ns_to_stamp,
    sample_from_parts,
)
from fourwia_ros.params import ParameterError
from fourwia_ros.qos import DIAGNOSIS_QOS, LATCHED_QOS, OUTPUT_QOS, SENSOR_QOS
from fourwia_ros.run import run_node
from fourwia_ros.sync import StampSync
from fourwia_ros.timing import PeriodWatch


class ControllerNode(FourwiaNode):
    """SMC + allocation for each state sample, with the diagnosis of the previous sample."""

    def __init__(self) -> None:
        super().__init__('controller_node')

    def configure(self) -> None:
        """Parameters, the controller core, publishers, subscriptions, timers."""
        p = self.param
        rate = p('rate_hz', 200.0, 'control rate, Hz', lo=10.0, hi=2000.0, read_only=True)
        self.state_timeout_s = p('state_timeout_s', 0.05, 'realtime: a sample older than '
                                 'this on arrival is answered with the safe command, s',
                                 lo=0.001, hi=10.0)
        safe_hold_s = p('safe_hold_s', SAFE_HOLD_S, 'safe command: the last good command is '
                        'held this long after the last good sample, s', lo=0.0, hi=10.0)
        safe_ramp = p('safe_ramp_nm_per_s', SAFE_RAMP_NM_PER_S, 'safe command: then every torque '
                      'ramps to zero at this rate, N m/s', lo=1.0, hi=1e6)
        future_tol = p('future_tolerance_s', 0.5, "a message stamped further ahead of this "
                       "node's clock is refused, s", lo=0.001, hi=60.0, read_only=True)
        memory_clear_s = p('fault_memory_clear_s', FaultMemory.clear_s, 'a wheel flagged '
                           'faulty once stays flagged until the diagnosis calls it healthy '
                           'while excited for this long, s', lo=0.0, hi=60.0)
        self.diag_timeout_s = p('diagnosis_timeout_s', 0.1, 'diagnosis age beyond which the '
                                'controller says it runs on its last estimates, s', lo=0.001,
                                hi=60.0)
        self.wait_diag_s = p('lockstep_diagnosis_wait_s', 2.0, 'lockstep: wall time to wait for '
                             "the previous sample's diagnosis before going on without it, s",
                             lo=0.0, hi=60.0)
        self.constant_torque = p('constant_torque_nm', 0.0, 'diagnosis test drive: send this '
                                 'torque on every wheel instead of controlling (the diag-* '
                                 'scenarios), N m; 0 = control', lo=0.0, hi=1000.0,
                                 read_only=True)
        self.status_every = p('status_every', 1, 'publish controller/status for every Nth '
                              'cycle (and for every cycle with a fallback or the safe command); '
                              '1 = every cycle', lo=1, hi=10000, read_only=True)
        defaults = load_controller_config()
        values = {}
        for name in type(defaults).__dataclass_fields__:
            if name == 'extra':
                continue
            default = getattr(defaults, name)
            if isinstance(default, tuple):
                default = [float(v) for v in default]
            key = parameter_name(name)
            if name == 'mode':
                values[key] = p('mode', default, 'controller: ' + ', '.join(MODES),
                                choices=MODES, read_only=True)
                continue
            values[key] = p(key, default, f'controller config {name} (see config/controller.yaml)')
        try:
            config = config_from_dict(values)
        except (ValueError, TypeError) as err:
            raise ParameterError(str(err)) from None
        self.values = values
        params = self.vehicle_params()
        self.k0 = params.k0
        self.dt = 1.0 / rate
        try:
            self.ctrl = FaultTolerantController(params, load_tire_model(), config, self.dt)
        except ValueError as err:
            raise ParameterError(str(err)) from None
        self.add_on_set_parameters_callback(self._check_config)
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        self.memory = FaultMemory(memory_clear_s)
        self.pairing = DiagnosisPairing(self.lockstep)
        self.safe = SafeCommand(SafeRamp(safe_ramp, safe_hold_s), self.k0)
        self.stop_ramp: SafeCommand | None = None     # deactivated: ramping to zero

        self.pub_cmd = self.create_publisher(JointState, 'wheel_torque_cmd', OUTPUT_QOS)
        self.pub_status = self.create_publisher(ControllerStatus, 'controller/status', OUTPUT_QOS)
        self.wire = WireEncoder() if self.wire_cdr else None
        self.sync = StampSync(('wheel_states', 'odom', 'imu', 'reference'))
        self.gate = SampleGate(future_tol)
        # the fast path of each input (fourwia_ros.messages.FastReader: same rules, one unpack)
        self.readers = {part: FastReader(part) for part in self.sync.parts}
        self.decoders = {part: decode_reference if part == 'reference' else
                         partial(decode_part, part) for part in self.sync.parts}
        for msg_type, topic, part in ((JointState, 'wheel_states', 'wheel_states'),
                                      (Odometry, 'odom', 'odom'), (Imu, 'imu', 'imu'),
                                      (DriverReference, 'driver/reference', 'reference')):
            self.create_decoded_subscription(msg_type, topic, partial(self.on_part, part),
                                             SENSOR_QOS, self.readers[part])
        # Lockstep takes the diagnosis history too (nothing published before this reader matched
        # is lost: the runs are repeatable); realtime only live ones (a late joiner would get the
        # history oldest first and control on a second-old diagnosis): the newest comes from
        # the latched reader below.
        self.create_decoded_subscription(FaultDiagnosis, 'fault_diagnosis', self.on_diagnosis,
                                         DIAGNOSIS_QOS if self.lockstep else SENSOR_QOS)
        # A late joiner gets the diagnosis history (up to 100) oldest first, one message per
        # executor round: a one-shot depth-1 transient-local reader hands it the newest at once.
        self.latest_sub = self.create_subscription(FaultDiagnosis, 'fault_diagnosis',
                                                   self.on_latest_diagnosis, LATCHED_QOS)
        self.latest_done = False
        # (t_ns, the command as published, its torques N m): for resends and the stop ramp
        self.last_cmd: tuple[int, object, np.ndarray] | None = None
        self.diag_stale_said = False
        self.fallbacks = 0
        self.cycles = 0
        self.diag_stale_entries = 0
        self.resends_answered = 0
        self.watch = PeriodWatch(self.dt)   # complete samples: periods, answers after T
        self.wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self.watchdog, clock=self.wall_clock)
        self.create_timer(1.0, self.publish_health, clock=self.wall_clock)
        self.get_logger().info(f'controller_node: mode {config.mode}, {rate:g} Hz, '
                               f'{"lockstep" if self.lockstep else "realtime"}')

    # ------------------------------------------------------------ lifecycle
    def activate(self) -> None:
        """Control from the next sample on (after a pause: the core restarts from the
        measurements, nothing from before the pause is held)."""
        self.stop_ramp = None
        if self.last_cmd is not None:
            self.ctrl.reset()
            self.safe.last_good = None
            self.safe.active = False

    def deactivate(self) -> None:
        """Stop controlling: ramp the last command to zero on the next samples, then silence."""
        if self.last_cmd is None:
            return
        t_ns, _, torque = self.last_cmd
        if not np.any(torque != 0.0):
            return
        self.stop_ramp = SafeCommand(SafeRamp(self.safe.ramp.rate_nm_per_s, 0.0), self.k0,
                                     last_good=(t_ns * 1e-9, torque))
        self.get_logger().info(f'deactivated after t = {t_ns * 1e-9:.3f} s: torques ramp to zero '
                               f'at {self.safe.ramp.rate_nm_per_s:g} N m/s, then no command')

    @property
    def commanding(self) -> bool:
        """Active, or deactivated and still ramping to zero."""
        return self.lifecycle_active or self.stop_ramp is not None

    def _check_config(self, params: list) -> SetParametersResult:
        return self.refuse_fixed_config(
            params, self.values, config_from_dict,
            'controller gains are fixed while running: restart the node with the new value')

    @staticmethod
    def wall_s() -> float:
        """Steady wall time, s (CLOCK_MONOTONIC, the clock of the node's STEADY_TIME timers)."""
        return time.monotonic()

    # ------------------------------------------------------------ inputs
    def on_diagnosis(self, msg: FaultDiagnosis) -> None:
        t_ns = self.input_stamp('fault_diagnosis', msg)
        if t_ns is None:
            return
        try:
            diag = decode_diagnosis(msg, self.k0)
            self.gate.check_future(t_ns, self.now_ns())
        except InvalidInputError as err:
            self.input_error(err.kind, f'fault_diagnosis: {err.detail}')
            return
        diag, events = self.memory.apply(diag)
        for ev in events:
            self.log_event(ev.key, ev.text, ev.level)
        if self.pairing.add_diagnosis(t_ns, diag):
            self.run_waiting(self.pairing.pop())

    def on_part(self, part: str, msg) -> None:
        """One part of a sample: a message view, or (fast path) its checked Decoded value."""
        if not self.commanding:
            return                          # inactive: no sample is answered
        fast = type(msg) is Decoded
        t_ns = msg.t_ns if fast else self.input_stamp(part, msg)
        if t_ns is None:
            return
        if self.last_cmd is not None and t_ns == self.last_cmd[0]:
            if part == 'wheel_states':
                # The plant published this sample again (it did not get our answer): answer
                # again. The other parts of a re-sent sample are ignored, and so is a bad copy.
                try:
                    if not fast:
                        decode_part(part, msg)
                except InvalidInputError as err:
                    self.input_error(err.kind, f'{part} at {t_ns * 1e-9:.3f} s: {err.detail}')
                    return
                self.resends_answered += 1
                self.publish(self.pub_cmd, self.last_cmd[1])
            return
        admitted = self.admit_part(part, t_ns, msg, self.decoders[part], self.gate,
                                   self.lockstep)
        if admitted is None:
            return
        done = self.sync.add(part, t_ns, *admitted)
        if done is None:
            return
        self.watch.tick(self.wall_s())
        self.gate.take(t_ns)
        reason = ''
        sample = None
        ref = (0.0, 0.0)
        if self.sync.invalid_parts:
            reason = 'invalid ' + ', '.join(self.sync.invalid_parts)
        else:
            sample = sample_from_parts(t_ns, done['wheel_states'], done['odom'], done['imu'])
            ref = done['reference']
            try:
                self.gate.check_sample(sample)
                self.gate.accept(sample)
            except InvalidInputError as err:
                self.input_error(err.kind, f'sample at {t_ns * 1e-9:.3f} s: {err.detail}')
                sample, reason = None, err.kind
        older = self.pairing.queue(t_ns, sample, ref, self.wall_s(), reason)
        if older is not None:
            self.run_waiting(older)    # a newer sample is here: do not hold the old one
        if self.pairing.ready():
            self.run_waiting(self.pairing.pop())

    def on_latest_diagnosis(self, msg: FaultDiagnosis) -> None:
        if self.latest_sub is None:
            return
        self.on_diagnosis(msg)
        self.latest_done = True

    def watchdog(self) -> None:
        if self.latest_done and self.latest_sub is not None:
            self.destroy_subscription(self.latest_sub)
            self.latest_sub = None
        if self.commanding and self.pairing.overdue(self.wall_s(), self.wait_diag_s):
            pending = self.pairing.pop()
            self.input_error('diagnosis_missing', f'no diagnosis for '
                             f'{(pending.prev_ns or 0) * 1e-9:.3f} s after {self.wait_diag_s:g} '
                             's: controlling on the last estimates')
            self.run_waiting(pending)

    # ------------------------------------------------------------ one cycle
    def safe_command(self, t_s: float, reason: str):
        """The safe command (fourwia_ftc.safe_command), timed by the sample stamps in lockstep,
        by the node's clock in realtime; its start is logged."""
        now_s = t_s if self.lockstep else max(t_s, self.now_ns() * 1e-9)
        out, entered = self.safe.output(self.ctrl, t_s, now_s, reason)
        if entered:
            ramp = self.safe.ramp
            self.log_event('safe', f'safe command from t = {t_s:.3f} s ({reason}): last command '
                           f'held {ramp.hold_s:g} s, then torques ramp to zero at '
                           f'{ramp.rate_nm_per_s:g} N m/s')
        return out

    def run_waiting(self, pending: PendingSample) -> None:
        """Answer a complete sample (with the diagnosis DiagnosisPairing pairs it with)."""
        t_ns, sample, reason = pending.t_ns, pending.sample, pending.reason
        v_des, delta = pending.reference
        diag = self.pairing.diagnosis_for(pending)
        if self.stop_ramp is not None:
            self.answer_deactivated(t_ns, diag)
            return
        if not self.lifecycle_active:
            return
        if sample is None:
            diag_age = math.inf if diag is None else max(0.0, t_ns * 1e-9 - diag.t_s)
            self.answer(t_ns, self.safe_command(t_ns * 1e-9, reason), diag_age)
            return
        now_s = self.now_ns() * 1e-9
        state_age = max(0.0, now_s - t_ns * 1e-9)
        if not self.lockstep:
            self.watch.age(state_age)
        diag_age = math.inf if diag is None else max(0.0, sample.t_s - diag.t_s)
        if self.constant_torque > 0:
            # Same torque on every wheel, no control: what the diag-* scenarios drive with.
            out = self.ctrl.safe_output(sample.t_s, '')
            out.u = torque_to_u(np.full(4, self.constant_torque), self.k0)
            out.torque_cmd_nm = np.full(4, self.constant_torque)
            out.fallback, out.status, out.mode, out.safe_mode = None, 'constant', 'constant', False
        elif not self.lockstep and state_age > self.state_timeout_s:
            self.watch.late += 1
            self.input_error('stale_state', f'sample at {sample.t_s:.3f} s arrived '
                                            f'{state_age * 1e3:.0f} ms old')
            out = self.safe_command(sample.t_s, f'state {state_age * 1e3:.0f} ms old')
        else:
            if self.memory.take_reprobe():
                self.ctrl.reset()
            good = self.safe.last_good
            if self.safe.active and good is not None and \
                    sample.t_s - good[0] > self.state_timeout_s:
                self.ctrl.reset()
                self.log_event('reset', f'good state again at t = {sample.t_s:.3f} s after '
                               f'{sample.t_s - good[0]:.2f} s: controller restarted '
                               'from the measurements', 'info')
            try:
                out = self.ctrl.update(sample, v_des, delta, diag)
                self.input_ok()
                if self.safe.leave():
                    self.log_event('safe_left', f'safe command left at t = {sample.t_s:.3f} s',
                                   'info')
            except ValueError as err:
                self.input_error('rejected_by_controller', str(err))
                out = self.safe_command(sample.t_s, f'input refused: {err}')
        stale = diag is not None and diag_age > self.diag_timeout_s
        if stale and not self.diag_stale_said:
            self.diag_stale_entries += 1
            self.log_event('diag_stale', f'diagnosis is {diag_age:.2f} s old: controlling on the '
                           'last estimates')
        elif not stale and self.diag_stale_said:
            self.log_event('diag_fresh', 'fresh diagnosis again', 'info')
        self.diag_stale_said = stale
        self.answer(t_ns, out, diag_age)

    def answer_deactivated(self, t_ns: int, diag) -> None:
        """Deactivated: the last command ramped toward zero; the all-zero one is the last."""
        t_s = t_ns * 1e-9
        now_s = t_s if self.lockstep else max(t_s, self.now_ns() * 1e-9)
        out, _ = self.stop_ramp.output(self.ctrl, t_s, now_s, 'deactivated')
        diag_age = math.inf if diag is None else max(0.0, t_s - diag.t_s)
        self.answer(t_ns, out, diag_age)
        if not np.any(np.asarray(out.torque_cmd_nm) != 0.0):
            self.stop_ramp = None
            self.log_event('stopped', f'deactivated: torques at zero at t = {t_s:.3f} s, no '
                           'command from now on', 'info', period_s=0.0)

    def answer(self, t_ns: int, out, diag_age: float) -> None:
        """Publish the command answering the sample t_ns (finite, within the motor range)."""
        torque = np.asarray(out.torque_cmd_nm, dtype=float)
        if not np.all(np.isfinite(torque)):
            out = self.safe_command(t_ns * 1e-9, 'non-finite command')
            torque = np.asarray(out.torque_cmd_nm, dtype=float)
        torque = clip_torque(torque, self.k0, self.ctrl.u_min, self.ctrl.u_max)
        self.safe.sent(t_ns * 1e-9, torque, out.safe_mode)
        cmd = (self.wire.command(torque, t_ns) if self.wire is not None
               else encode_command(torque, t_ns))
        self.publish(self.pub_cmd, cmd)
        self.last_cmd = (t_ns, cmd, torque)
        if not self.lockstep and self.now_ns() - t_ns > self.watch.period_s * 1e9:
            self.watch.missed += 1      # the plant's next sample is out before this answer
        self.cycles += 1
        if out.fallback:
            self.fallbacks += 1
        if out.fallback or out.safe_mode or self.cycles % self.status_every == 0:
            self.publish(self.pub_status, self.status_msg(t_ns, out, diag_age))

    def timing_values(self) -> dict:
        """Deadline figures (fourwia_ros.timing): periods between complete samples, answers
        published more than one period after their sample's stamp (missed), samples too old
        on arrival (late: answered with the safe command), worst sample age (realtime)."""
        return self.watch.values()

    def status_msg(self, t_ns: int, out, diag_age: float) -> Any:
        """controller/status of the cycle answering sample t_ns: bytes (``wire`` cdr) or the
        message."""
        values = {
            'reference': [float(v) if math.isfinite(v) else 0.0 for v in out.reference],
            'sliding_surface': [float(v) if math.isfinite(v) else 0.0
                                for v in out.sliding_surface],
            'virtual_control': [float(v) for v in out.v],
            'achieved': [float(v) for v in out.achieved],
            'allocation_residual': float(out.residual_weighted),
            'gains_used': [float(v) for v in out.gains_used],
            'solver_iterations': int(out.iterations), 'solve_time': float(out.solve_time_s),
            'safe_mode': bool(out.safe_mode), 'diagnosis_age': float(diag_age)}
        if self.wire is not None:
            return self.wire.status(t_ns, out.mode, out.fallback or '', values)
        msg = ControllerStatus(mode=out.mode, fallback=out.fallback or '', **values)
        msg.header.stamp = ns_to_stamp(t_ns)
        msg.header.frame_id = 'base_link'
        return msg

    # ------------------------------------------------------------ health on /diagnostics
    def input_ages(self) -> tuple[float, float]:
        """(state age, diagnosis age) by this node's clock, s (inf before the first)."""
        now = self.now_ns()
        newest = self.gate.newest_ns
        state_age = math.inf if newest is None else max(0.0, (now - newest) * 1e-9)
        newest_diag = self.pairing.newest_ns
        diag_age = (math.inf if newest_diag is None
                    else max(0.0, (now - newest_diag) * 1e-9))
        return state_age, diag_age

    def publish_health(self) -> None:
        state_age, diag_age = self.input_ages()
        refusing = [k for k, v in self._episodes.items() if v]
        no_state = (not self.lockstep and self.gate.newest_ns is not None
                    and state_age > self.state_timeout_s)
        if not self.lifecycle_active:
            level, message = DiagnosticStatus.OK, (
                'inactive: ramping the torques to zero' if self.commanding
                else 'inactive: no command sent')
        elif self.safe.active:
            level, message = DiagnosticStatus.WARN, f'safe command ({self.safe.reason})'
        elif no_state:
            level, message = DiagnosticStatus.WARN, (
                f'no state for {state_age:.2f} s: nothing sent (the plant command timeout '
                'applies)')
        elif self.diag_stale_said:
            level, message = DiagnosticStatus.WARN, (
                f'diagnosis {diag_age:.2f} s old: controlling on the last estimates')
        elif refusing:
            level, message = DiagnosticStatus.WARN, 'refusing inputs: ' + ', '.join(refusing)
        else:
            level, message = DiagnosticStatus.OK, 'ok'
        status = diagnostic_status(
            'fourwia/controller', level, message, 'controller_node',
            {'state_age_s': state_age, 'diagnosis_age_s': diag_age,
             'diagnosis_stale': self.diag_stale_said, 'safe_mode': self.safe.active,
             'cycles': self.cycles, 'safe_cycles': self.safe.cycles,
             'safe_entries': self.safe.entries, 'diagnosis_stale_entries': self.diag_stale_entries,
             'fallbacks': self.fallbacks, 'resends_answered': self.resends_answered,
             'sync_dropped': self.sync.dropped, 'sync_duplicates': self.sync.duplicates,
             **refused_values(self.input_errors), **timing_values(self.timing_values())})
        self.publish(self.pub_diag, diagnostic_array(self.get_clock().now().to_msg(), [status],
                                                     self.get_namespace()))


def main(args=None) -> int:
    return run_node(ControllerNode, args)
