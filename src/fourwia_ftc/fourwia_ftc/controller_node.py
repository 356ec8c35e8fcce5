"""controller_node: sliding-mode control and OSQP allocation (paper Sec. 4) on the ROS graph.

Inputs: ``wheel_states``, ``odom``, ``imu``, ``driver/reference`` (paired by header.stamp) and
``fault_diagnosis``. For the sample stamped t_k the controller uses the diagnosis of the previous
sample t_{k-1}: the diagnosis of t_k runs in parallel with this cycle, as it would onboard. In
``lockstep`` (use_sim_time) it waits for exactly that diagnosis, so runs are repeatable; in
realtime it takes the newest one it has and never waits.

Outputs: ``wheel_torque_cmd`` (JointState, effort = k0 u per wheel, N m, stamped t_k) and
``controller/status`` (fourwia_msgs/ControllerStatus).

Safe command: when the state is older than ``state_timeout_s`` the controller sends zero torque
(see FaultTolerantController.safe_output); when the diagnosis is older than
``diagnosis_timeout_s`` it keeps controlling on the last estimates and says so in the status and
the log (once).
"""

from __future__ import annotations

from collections import OrderedDict
import dataclasses
import math

from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import Imu, JointState

from fourwia_diagnosis.estimator import DiagnosisOutput
from fourwia_ftc.config import MODES, config_from_dict, load_controller_config
from fourwia_ftc.controller import FaultTolerantController
from fourwia_msgs.msg import ControllerStatus, DriverReference, FaultDiagnosis
from fourwia_plant.base_node import (
    DIAGNOSIS_QOS,
    SENSOR_QOS,
    FourwiaNode,
    ParameterError,
    run_node,
)
from fourwia_plant.messages import InvalidInputError, decode_sensors, encode_command, stamp_to_ns
from fourwia_plant.params import load_vehicle_params
from fourwia_plant.sync import StampSync
from fourwia_plant.tire import load_tire_model


def diagnosis_from_msg(msg: FaultDiagnosis) -> DiagnosisOutput:
    """FaultDiagnosis message -> the core's DiagnosisOutput (what the controller takes)."""
    def arr(values) -> np.ndarray:
        return np.array([float(v) for v in values])

    return DiagnosisOutput(
        t_s=stamp_to_ns(msg.header.stamp) * 1e-9, mu_hat=arr(msg.mu_hat), k_hat=arr(msg.k_hat),
        phi_nm=arr(msg.phi), e_k=arr(msg.e_k), threshold=arr(msg.threshold),
        faulty=np.array([bool(v) for v in msg.faulty]),
        excited=np.array([bool(v) for v in msg.excited]), omega_hat_radps=arr(msg.omega_hat),
        isolated_wheel=int(msg.isolated_wheel),
        detection_time_s=float(msg.detection_time) if msg.isolated_wheel >= 0 else math.nan,
        mu_bar=float(msg.mu_bar))


def _finite_diagnosis(msg: FaultDiagnosis) -> bool:
    return all(math.isfinite(v) for arr in (msg.mu_hat, msg.k_hat) for v in arr)


class ControllerNode(FourwiaNode):
    """SMC + allocation for each state sample, with the diagnosis of the previous sample."""

    def __init__(self) -> None:
        super().__init__('controller_node')
        p = self.param
        rate = p('rate_hz', 200.0, 'control rate, Hz', lo=10.0, hi=2000.0, read_only=True)
        k0 = p('k0', 0.0, 'nominal motor gain k0, N m per unit control; 0 keeps vehicle.yaml',
               lo=0.0, hi=1000.0, read_only=True)
        self.state_timeout_s = p('state_timeout_s', 0.05, 'state age beyond which the safe '
                                 'command (zero torque) is sent, s', lo=0.001, hi=10.0)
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
        defaults = load_controller_config()
        values = {}
        for name in type(defaults).__dataclass_fields__:
            if name == 'extra':
                continue
            default = getattr(defaults, name)
            if isinstance(default, tuple):
                default = [float(v) for v in default]
            key = name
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
        params = load_vehicle_params()
        if k0 > 0:
            params = dataclasses.replace(params, k0=k0)
        self.k0 = params.k0
        self.dt = 1.0 / rate
        try:
            self.ctrl = FaultTolerantController(params, load_tire_model(), config, self.dt)
        except ValueError as err:
            raise ParameterError(str(err)) from None
        self.add_on_set_parameters_callback(self._check_config)
        self.lockstep = bool(self.get_parameter('use_sim_time').value)

        self.pub_cmd = self.create_publisher(JointState, 'wheel_torque_cmd', SENSOR_QOS)
        self.pub_status = self.create_publisher(ControllerStatus, 'controller/status', SENSOR_QOS)
        self.sync = StampSync(('wheel_states', 'odom', 'imu', 'reference'))
        self.create_subscription(JointState, 'wheel_states',
                                 lambda m: self.on_part('wheel_states', m), SENSOR_QOS)
        self.create_subscription(Odometry, 'odom', lambda m: self.on_part('odom', m), SENSOR_QOS)
        self.create_subscription(Imu, 'imu', lambda m: self.on_part('imu', m), SENSOR_QOS)
        self.create_subscription(DriverReference, 'driver/reference',
                                 lambda m: self.on_part('reference', m), SENSOR_QOS)
        self.create_subscription(FaultDiagnosis, 'fault_diagnosis', self.on_diagnosis,
                                 DIAGNOSIS_QOS)
        self.diagnoses: OrderedDict[int, DiagnosisOutput] = OrderedDict()
        self.latest_diag: DiagnosisOutput | None = None
        self.waiting: tuple | None = None      # (t_ns, sample, ref, prev_ns, since_wall_s)
        self.prev_ns: int | None = None
        self.last_cmd: tuple[int, object] | None = None   # (t_ns, JointState) for resends
        self.diag_stale_said = False
        self.fallbacks = 0
        self.cycles = 0
        self.wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self.watchdog, clock=self.wall_clock)
        self.get_logger().info(f'controller_node: mode {config.mode}, {rate:g} Hz, '
                               f'{"lockstep" if self.lockstep else "realtime"}')

    def _check_config(self, params: list) -> SetParametersResult:
        changed = {q.name: q.value for q in params if q.name in self.values}
        if not changed:
            return SetParametersResult(successful=True)
        try:
            config_from_dict({**self.values, **changed})
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=False, reason='controller gains are fixed while '
                                   'running: restart the node with the new value')

    def wall_s(self) -> float:
        return self.wall_clock.now().nanoseconds * 1e-9

    # ------------------------------------------------------------ inputs
    def on_diagnosis(self, msg: FaultDiagnosis) -> None:
        if not _finite_diagnosis(msg):
            self.input_error('non_finite', 'fault_diagnosis holds non-finite estimates')
            return
        diag = diagnosis_from_msg(msg)
        t_ns = stamp_to_ns(msg.header.stamp)
        self.diagnoses[t_ns] = diag
        while len(self.diagnoses) > 50:
            self.diagnoses.popitem(last=False)
        if self.latest_diag is None or diag.t_s >= self.latest_diag.t_s:
            self.latest_diag = diag
        if self.waiting is not None and self.waiting[3] == t_ns:
            self.run_waiting()

    def on_part(self, part: str, msg) -> None:
        t_ns = stamp_to_ns(msg.header.stamp)
        if part == 'wheel_states' and self.last_cmd is not None and t_ns == self.last_cmd[0]:
            # The plant published this sample again (it did not get our answer): answer again.
            self.publish(self.pub_cmd, self.last_cmd[1])
            return
        done = self.sync.add(part, t_ns, msg)
        if done is None:
            return
        try:
            sample = decode_sensors(done['wheel_states'], done['odom'], done['imu'])
            ref = done['reference']
            v_des, delta = float(ref.desired_speed), float(ref.road_wheel_angle)
            if not (math.isfinite(v_des) and math.isfinite(delta)):
                raise InvalidInputError('non_finite', 'driver/reference holds non-finite values')
        except InvalidInputError as err:
            self.input_error(err.kind, f'sample at {t_ns * 1e-9:.3f} s: {err.detail}')
            return
        if self.prev_ns is not None and t_ns <= self.prev_ns:
            self.input_error('stamp_backwards', f'sample at {t_ns * 1e-9:.3f} s')
            return
        prev_ns, self.prev_ns = self.prev_ns, t_ns
        if self.waiting is not None:
            self.run_waiting(force=True)    # a newer sample is here: do not hold the old one
        self.waiting = (t_ns, sample, (v_des, delta), prev_ns, self.wall_s())
        if not self.lockstep or prev_ns is None or prev_ns in self.diagnoses:
            self.run_waiting()

    def watchdog(self) -> None:
        if self.waiting is not None and self.wall_s() - self.waiting[4] > self.wait_diag_s:
            self.input_error('diagnosis_missing', f'no diagnosis for '
                             f'{(self.waiting[3] or 0) * 1e-9:.3f} s after {self.wait_diag_s:g} '
                             's: controlling on the last estimates')
            self.run_waiting(force=True)

    # ------------------------------------------------------------ one cycle
    def run_waiting(self, force: bool = False) -> None:
        t_ns, sample, (v_des, delta), prev_ns, _ = self.waiting
        self.waiting = None
        if self.lockstep and prev_ns is not None:
            diag = self.diagnoses.get(prev_ns)
            if diag is None:
                diag = self.latest_diag
        else:
            diag = self.latest_diag
        now_s = self.get_clock().now().nanoseconds * 1e-9
        state_age = max(0.0, now_s - t_ns * 1e-9)
        diag_age = math.inf if diag is None else max(0.0, sample.t_s - diag.t_s)
        if self.constant_torque > 0:
            # Same torque on every wheel, no control: what the diag-* scenarios drive with.
            out = self.ctrl.safe_output(sample.t_s, '')
            out.u = np.full(4, self.constant_torque / self.k0)
            out.torque_cmd_nm = np.full(4, self.constant_torque)
            out.fallback, out.status, out.mode, out.safe_mode = None, 'constant', 'constant', False
        elif not self.lockstep and state_age > self.state_timeout_s:
            out = self.ctrl.safe_output(sample.t_s, f'state {state_age * 1e3:.0f} ms old')
        else:
            try:
                out = self.ctrl.update(sample, v_des, delta, diag)
                self.input_ok()
            except ValueError as err:
                self.input_error('rejected_by_controller', str(err))
                out = self.ctrl.safe_output(sample.t_s, f'input refused: {err}')
        stale = diag is not None and diag_age > self.diag_timeout_s
        if stale and not self.diag_stale_said:
            self.get_logger().warning(f'diagnosis is {diag_age:.2f} s old: controlling on the '
                                      'last estimates')
        elif not stale and self.diag_stale_said:
            self.get_logger().info('fresh diagnosis again')
        self.diag_stale_said = stale
        torque = np.asarray(out.torque_cmd_nm, dtype=float)
        if not np.all(np.isfinite(torque)):
            out = self.ctrl.safe_output(sample.t_s, 'non-finite command')
            torque = np.asarray(out.torque_cmd_nm, dtype=float)
        cmd = encode_command(torque, t_ns)
        self.publish(self.pub_cmd, cmd)
        self.last_cmd = (t_ns, cmd)
        self.cycles += 1
        if out.fallback:
            self.fallbacks += 1
        self.publish(self.pub_status, self.status_msg(cmd.header.stamp, out, diag_age))

    def status_msg(self, stamp, out, diag_age: float) -> ControllerStatus:
        msg = ControllerStatus()
        msg.header.stamp = stamp
        msg.header.frame_id = 'base_link'
        msg.mode = out.mode
        msg.reference = [float(v) if math.isfinite(v) else 0.0 for v in out.reference]
        msg.sliding_surface = [float(v) if math.isfinite(v) else 0.0
                               for v in out.sliding_surface]
        msg.virtual_control = [float(v) for v in out.v]
        msg.achieved = [float(v) for v in out.achieved]
        msg.allocation_residual = float(out.residual_weighted)
        msg.gains_used = [float(v) for v in out.gains_used]
        msg.solver_iterations = int(out.iterations)
        msg.solve_time = float(out.solve_time_s)
        msg.fallback = out.fallback or ''
        msg.safe_mode = bool(out.safe_mode)
        msg.diagnosis_age = float(diag_age)
        return msg


def main(args=None) -> int:
    return run_node(ControllerNode, args)
