"""diagnosis_node: the four per-wheel fault estimators (paper Sec. 3) on the ROS graph.

Inputs: ``wheel_states``, ``odom``, ``imu`` (one sample per stamp, paired by header.stamp) and
``wheel_torque_cmd`` (the command answering each sample). The sample stamped t_k is diagnosed
with the command that was applied during the period ending at t_k, i.e. the one stamped t_{k-1}
(zero for the first sample of a run). Outputs: ``fault_diagnosis`` (fourwia_msgs/FaultDiagnosis,
latched so a late joiner gets the newest) for every sample, and ``/diagnostics`` (one status per
wheel: OK healthy, WARN cannot tell, ERROR faulty) at ``diagnostics_rate_hz`` and at once on a
change. Each fault onset is logged once.

The gains and rules are the keys of config/diagnosis.yaml, declared as parameters of this node.
"""

from __future__ import annotations

from collections import OrderedDict
import dataclasses
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import Imu, JointState

from fourwia_diagnosis.config import _KEY_TO_FIELD, config_from_parameters, load_diagnosis_config
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_msgs.msg import FaultDiagnosis
from fourwia_plant import WHEELS
from fourwia_plant.base_node import (
    DIAGNOSIS_QOS,
    DIAGNOSTICS_QOS,
    SENSOR_QOS,
    FourwiaNode,
    ParameterError,
    diagnostic_array,
    diagnostic_status,
    run_node,
)
from fourwia_plant.messages import (
    InvalidInputError,
    decode_command,
    decode_sensors,
    ns_to_stamp,
    stamp_to_ns,
)
from fourwia_plant.params import load_vehicle_params
from fourwia_plant.sync import StampSync
from fourwia_plant.tire import load_tire_model


class DiagnosisNode(FourwiaNode):
    """Runs FaultDiagnoser on each sensor sample with the command it answers."""

    def __init__(self) -> None:
        super().__init__('diagnosis_node')
        p = self.param
        rate = p('rate_hz', 200.0, 'sample rate the observer is discretised for, Hz', lo=10.0,
                 hi=2000.0, read_only=True)
        k0 = p('k0', 0.0, 'nominal motor gain k0, N m per unit control; 0 keeps vehicle.yaml',
               lo=0.0, hi=1000.0, read_only=True)
        self.diag_rate = p('diagnostics_rate_hz', 2.0, '/diagnostics publish rate, Hz',
                           lo=0.1, hi=100.0)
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
        params = load_vehicle_params()
        if k0 > 0:
            params = dataclasses.replace(params, k0=k0)
        self.k0 = params.k0
        try:
            self.diagnoser = FaultDiagnoser(params, load_tire_model(), config, 1.0 / rate)
        except ValueError as err:
            raise ParameterError(str(err)) from None
        self.add_on_set_parameters_callback(self._check_config)

        self.pub = self.create_publisher(FaultDiagnosis, 'fault_diagnosis', DIAGNOSIS_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.sync = StampSync(('wheel_states', 'odom', 'imu'))
        self.create_subscription(JointState, 'wheel_states',
                                 lambda m: self.on_part('wheel_states', m), SENSOR_QOS)
        self.create_subscription(Odometry, 'odom', lambda m: self.on_part('odom', m), SENSOR_QOS)
        self.create_subscription(Imu, 'imu', lambda m: self.on_part('imu', m), SENSOR_QOS)
        self.create_subscription(JointState, 'wheel_torque_cmd', self.on_command, SENSOR_QOS)
        self.commands: OrderedDict[int, np.ndarray] = OrderedDict()
        self.pending: OrderedDict[int, object] = OrderedDict()   # samples waiting for a command
        self.prev_ns: int | None = None
        self.last_out = None
        self.last_levels: tuple | None = None
        self.last_diag_pub_s = -math.inf
        self.announced = [False] * 4
        self.samples = 0
        self.get_logger().info(f'diagnosis_node: {rate:g} Hz, k0 {self.k0:g}, known_mu '
                               f'{config.known_mu}, d0 {config.d0_n:g} N')

    def _check_config(self, params: list) -> SetParametersResult:
        changed = {q.name: q.value for q in params if q.name in self._config_keys}
        if not changed:
            return SetParametersResult(successful=True)
        try:
            config_from_parameters({**self.values, **changed})
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=False, reason='diagnosis gains are fixed while '
                                   'running (the estimates depend on them): restart the node '
                                   'with the new value')

    # ------------------------------------------------------------ inputs
    def on_part(self, part: str, msg) -> None:
        done = self.sync.add(part, stamp_to_ns(msg.header.stamp), msg)
        if done is None:
            return
        t_ns = stamp_to_ns(done['wheel_states'].header.stamp)
        try:
            sample = decode_sensors(done['wheel_states'], done['odom'], done['imu'])
        except InvalidInputError as err:
            self.input_error(err.kind, f'sensor sample at {t_ns * 1e-9:.3f} s: {err.detail}')
            return
        if self.prev_ns is not None and t_ns <= self.prev_ns:
            self.input_error('stamp_backwards', f'sample at {t_ns * 1e-9:.3f} s is not after '
                                                f'{self.prev_ns * 1e-9:.3f} s')
            return
        self.pending[t_ns] = (sample, self.prev_ns)
        self.prev_ns = t_ns
        self.drain()

    def on_command(self, msg: JointState) -> None:
        t_ns = stamp_to_ns(msg.header.stamp)
        try:
            torque = decode_command(msg)
        except InvalidInputError as err:
            self.input_error(err.kind, f'wheel_torque_cmd at {t_ns * 1e-9:.3f} s: {err.detail}')
            return
        self.commands[t_ns] = torque / self.k0
        while len(self.commands) > 200:
            self.commands.popitem(last=False)
        self.drain()

    def drain(self) -> None:
        """Diagnose waiting samples, in order, as soon as the command each one needs is here."""
        while self.pending:
            t_ns, (sample, prev_ns) = next(iter(self.pending.items()))
            if prev_ns is None:
                u = np.zeros(4)   # the first sample: nothing was applied before it
            elif prev_ns in self.commands:
                u = self.commands[prev_ns]
            elif len(self.pending) > 1:
                # A newer sample is here and the command for this one never came: the plant
                # applied something we did not see. Skip it rather than guess.
                self.pending.popitem(last=False)
                self.input_error('missing_command', f'no command for {prev_ns * 1e-9:.3f} s')
                continue
            else:
                return
            self.pending.popitem(last=False)
            self.diagnose(t_ns, sample, u)

    # ------------------------------------------------------------ outputs
    def diagnose(self, t_ns: int, sample, u: np.ndarray) -> None:
        try:
            out = self.diagnoser.update(sample, u)
        except ValueError as err:
            self.input_error('rejected_by_estimator', str(err))
            return
        self.input_ok()
        self.samples += 1
        self.last_out = out
        msg = FaultDiagnosis()
        msg.header.stamp = ns_to_stamp(t_ns)
        msg.header.frame_id = 'base_link'
        msg.mu_hat = [float(v) for v in out.mu_hat]
        msg.mu_bar = float(out.mu_bar) if math.isfinite(out.mu_bar) else 0.0
        msg.k_hat = [float(v) for v in out.k_hat]
        msg.k_nominal = [float(self.k0)] * 4
        msg.phi = [float(v) for v in out.phi_nm]
        msg.e_k = [float(v) for v in out.e_k]
        msg.threshold = [float(v) for v in out.threshold]
        msg.detectable = [2.0 * float(v) for v in out.threshold]   # eq. 39 = 2 x eq. 36
        msg.omega_hat = [float(v) for v in out.omega_hat_radps]
        msg.faulty = [bool(v) for v in out.faulty]
        msg.excited = [bool(v) for v in out.excited]
        msg.inputs_valid = True
        msg.isolated_wheel = int(out.isolated_wheel)
        msg.detection_time = (float(out.detection_time_s)
                              if math.isfinite(out.detection_time_s) else 0.0)
        self.publish(self.pub, msg)
        for i, w in enumerate(WHEELS):
            if out.faulty[i] and not self.announced[i]:
                self.announced[i] = True
                self.get_logger().error(
                    f'FAULT on wheel {w} at t = {sample.t_s:.3f} s: k_hat {out.k_hat[i]:.2f} '
                    f'(k0 {self.k0:g}), e_k {out.e_k[i]:+.3f}, threshold {out.threshold[i]:.3f}')
            elif not out.faulty[i] and self.announced[i]:
                self.announced[i] = False
                self.get_logger().info(f'wheel {w} fault cleared at t = {sample.t_s:.3f} s')
        self.publish_diagnostics(sample.t_s, out, msg.header.stamp)

    def publish_diagnostics(self, t_s: float, out, stamp) -> None:
        levels = tuple(DiagnosticStatus.ERROR if out.faulty[i] else (
            DiagnosticStatus.OK if out.excited[i] else DiagnosticStatus.WARN) for i in range(4))
        if levels == self.last_levels and t_s - self.last_diag_pub_s < 1.0 / self.diag_rate:
            return
        self.last_levels = levels
        self.last_diag_pub_s = t_s
        statuses = []
        for i, w in enumerate(WHEELS):
            text = {DiagnosticStatus.ERROR: 'motor/driver fault',
                    DiagnosticStatus.OK: 'healthy',
                    DiagnosticStatus.WARN: 'cannot tell (low excitation)'}[levels[i]]
            statuses.append(diagnostic_status(
                f'fourwia/diagnosis/wheel_{w}', levels[i], text, f'motor_{w}',
                {'mu_hat': float(out.mu_hat[i]), 'k_hat': float(out.k_hat[i]),
                 'phi_nm': float(out.phi_nm[i]), 'e_k': float(out.e_k[i]),
                 'threshold': float(out.threshold[i]), 'excited': bool(out.excited[i])}))
        self.publish(self.pub_diag, diagnostic_array(stamp, statuses))


def main(args=None) -> int:
    return run_node(DiagnosisNode, args)
