"""can_bridge_node: the vehicle's CAN on the ROS graph, in place of plant_node on a car.

Receives the vehicle's frames (fourwia.dbc: inverter status x4, steering angle, IMU, vehicle
speed, driver input) on a python-can bus and publishes exactly what plant_node publishes in
realtime, with the same types and QoS: ``wheel_states``, ``odom``, ``imu``,
``driver/reference`` (one sample per cycle of frames, stamped on the vehicle's cycle: one
period per cycle its alive counters count, bounded by the interface's receive time of its last
frame on the system clock; see fourwia_can.receiver.SampleClock). Odometry's pose is the
GNSS/INS pose (``InsPosition``, ``InsHeading``: the epoch of the sample's cycle), dead-reckoned
from the sample's speeds and yaw rate over a cycle without one (fourwia_can.receiver); a pose
stale for more than 2.5 INS cycles stays dead-reckoned and is marked: the odometry pose
covariance's x, y and yaw variances are -1 ("not measured", the sensor_msgs/Imu convention for
a field not provided), counted ``stale_InsPose`` on /diagnostics (WARN). ``pose_source``
'dead_reckoning' ignores the INS (every pose marked so). Stale or invalid signals are
published as NaN, which every input gate refuses: the estimators answer "cannot tell".
``wheel_states`` effort is what each inverter executed over the cycle: the torque of the
command frame whose counter its status frame names (fourwia_can.command.CommandEncoder
.sent_torque), NaN when it names none (no command yet, its own timeout ramp) or one the bridge
did not send lately; the diagnosis answers such a sample "cannot tell" (counted here as
``applied_none`` / ``applied_unknown``, per wheel and sample).

Encodes ``wheel_torque_cmd`` into the four E2E-protected command frames; applies the command
timeout and the command authority (fourwia_can.command). Publishes the inverters' telemetry
on ``motor/states`` (sensor_msgs/JointState: velocity = inverter wheel speed, rad/s; effort =
inverter torque estimate, N m) and on ``/diagnostics`` (per inverter: current, temperature,
fault bits, derating: ERROR on a fault bit, WARN while derating or silent), beside the bridge's
own status with every bus fault counted.

A managed node (fourwia_ros.base_node): configure opens the bus; only an active bridge
publishes samples and forwards commands; deactivation ramps the torques it sent last to zero
at ``safe_ramp_nm_per_s`` (command frames every period), then it sends no frame (the
inverters' own timeout holds them at zero) and publishes no sample; cleanup closes the bus.
"""

from __future__ import annotations

from collections import deque
import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import Imu, JointState

from fourwia_can.codec import COMMAND_FRAMES, INPUT_FRAMES, INS_FRAMES, WHEEL_CODES, CanCodec
from fourwia_can.command import Authority, CommandEncoder, CommandPath
from fourwia_can.link import BusLink, bus_factory
from fourwia_can.receiver import CanSample, InputSupervisor
from fourwia_model.actuators import SAFE_HOLD_S, SAFE_RAMP_NM_PER_S, SafeRamp
from fourwia_model.contracts import SensorSample
from fourwia_msgs.msg import DriverReference
from fourwia_ros import cdr
from fourwia_ros.base_node import FourwiaNode
from fourwia_ros.diagnostics import diagnostic_array, diagnostic_status, refused_values
from fourwia_ros.frames import FrameBroadcaster
from fourwia_ros.gate import InvalidInputError
from fourwia_ros.messages import WHEEL_JOINTS, decode_command, encode_sensors, ns_to_stamp
from fourwia_ros.params import ParameterError
from fourwia_ros.qos import OUTPUT_QOS, SENSOR_QOS
from fourwia_ros.run import run_node

DEFAULT_CHANNEL = '239.74.163.2'
POSE_VARIANCES = (0, 7, 35)     # x, y, yaw in nav_msgs/Odometry's 6 x 6 pose covariance


class CanBridgeNode(FourwiaNode):
    """CAN <-> ROS for the vehicle (see the module doc)."""

    def __init__(self) -> None:
        super().__init__('can_bridge_node')

    def configure(self) -> None:
        """Parameters, codec, command path, publishers, subscriptions, timers; opens the bus."""
        p = self.param
        interface = p('interface', 'udp_multicast', 'python-can interface (socketcan on a car, '
                      'udp_multicast between processes here, virtual in one process)',
                      read_only=True)
        channel = p('channel', DEFAULT_CHANNEL, "python-can channel ('can0'; a multicast "
                    'group for udp_multicast)', read_only=True)
        bitrate = p('bitrate', 500000, 'bus bit rate, bit/s (interfaces that set it)',
                    lo=10000, hi=1000000, read_only=True)
        port = p('port', 0, 'udp_multicast port; 0: the interface default', lo=0, hi=65535,
                 read_only=True)
        self.codec = CanCodec()
        default_ids = [self.codec.frame_id(n) for n in INPUT_FRAMES]
        receive_ids = p('receive_ids', default_ids, 'receive filter: the frame ids taken '
                        '(default: every frame the bridge decodes)', read_only=True)
        rate = p('rate_hz', 200.0, 'control rate = the sample frames cycle, Hz', lo=10.0,
                 hi=2000.0, read_only=True)
        max_delta = p('max_counter_delta', 3, 'largest alive-counter step accepted (E2E)',
                      lo=1, hi=14, read_only=True)
        self.command_timeout_s = p('command_timeout_s', 0.05, 'no command from the controller '
                                   'for this long: the bridge ramps the torques to zero, s',
                                   lo=0.001, hi=10.0, read_only=True)
        ramp = p('safe_ramp_nm_per_s', SAFE_RAMP_NM_PER_S, 'safe torque ramp, N m/s', lo=1.0,
                 hi=1e6, read_only=True)
        hold = p('safe_hold_s', SAFE_HOLD_S, 'authority alarm: last good command held this '
                 'long before the ramp, s', lo=0.0, hi=10.0, read_only=True)
        source = p('command_source', 'controller_node', 'the one node allowed to publish '
                   "wheel_torque_cmd (a relative name is taken in this node's namespace)",
                   read_only=True)
        self.command_source = source if source.startswith('/') else \
            self.get_namespace().rstrip('/') + '/' + source
        max_lag = p('stamp_max_lag_s', 0.1, 'samples are stamped on the vehicle cycle, at '
                    'most this long before their receive time (the late cycles a vehicle '
                    'sends in a burst after a stall keep their periods within it), s; < 0: '
                    'the receive time itself', lo=-1.0, hi=1.0, read_only=True)
        pose_source = p('pose_source', 'ins', "odometry pose: 'ins' (the GNSS/INS frames, "
                        "dead-reckoned between them) or 'dead_reckoning' (from the speeds "
                        'and yaw rate only, marked not measured)',
                        choices=('ins', 'dead_reckoning'), read_only=True)
        telemetry = p('telemetry_rate_hz', 50.0, 'motor/states rate, Hz', lo=0.1, hi=2000.0,
                      read_only=True)
        vehicle = self.vehicle_params()
        unknown = sorted(set(receive_ids) - set(default_ids))
        if unknown:
            raise ParameterError(f'receive_ids {unknown} are not frames the bridge decodes '
                                 f'({default_ids})')
        ins_ids = [self.codec.frame_id(n) for n in INS_FRAMES]
        if pose_source == 'ins' and not set(ins_ids) <= set(receive_ids):
            raise ParameterError(f"pose_source 'ins' needs the INS frames {ins_ids} in "
                                 "receive_ids (or pose_source 'dead_reckoning')")
        self.period_s = 1.0 / rate
        self.sup = InputSupervisor(self.codec, self.period_s, max_delta=max_delta,
                                   close_after_s=2.0 * self.period_s,
                                   stamp_max_lag_s=None if max_lag < 0 else max_lag,
                                   pose_from_ins=pose_source == 'ins')
        # without the INS the bridge starts on every other input frame
        self.start_frames = INPUT_FRAMES if pose_source == 'ins' else tuple(
            n for n in INPUT_FRAMES if n not in INS_FRAMES)
        self.path = CommandPath(vehicle.k0 * vehicle.u_min, vehicle.k0 * vehicle.u_max,
                                self.command_timeout_s, ramp, hold)
        self.encoder = CommandEncoder(self.codec)
        self.authority = Authority(self.command_source)
        self.telemetry_dt = 1.0 / telemetry

        self.pub_wheels = self.create_publisher(JointState, 'wheel_states', OUTPUT_QOS)
        self.pub_odom = self.create_publisher(Odometry, 'odom', OUTPUT_QOS)
        self.pub_imu = self.create_publisher(Imu, 'imu', OUTPUT_QOS)
        self.pub_ref = self.create_publisher(DriverReference, 'driver/reference', OUTPUT_QOS)
        self.pub_motor = self.create_publisher(JointState, 'motor/states', OUTPUT_QOS)
        # the odometry source broadcasts odom -> base_link and the wheel frames (REP-105)
        self.frames = FrameBroadcaster(self, vehicle)
        self.frames.publish_static()
        self._decode_js = cdr.codec_for(JointState).decode
        self.sub_cmd = self.create_subscription(JointState, 'wheel_torque_cmd', self.on_command,
                                                SENSOR_QOS, raw=True)

        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.lock = threading.Lock()
        own = [self.codec.frame_id(n) for n in COMMAND_FRAMES]
        self.link = BusLink(bus_factory(interface, channel, bitrate, receive_ids, port),
                            self.on_frame, own_ids=own,
                            log=lambda text: self.log_event('bus', text),
                            on_idle=self.on_idle, idle_s=2.0 * self.period_s)
        self.recent: deque[int] = deque(maxlen=400)
        self.recent_set: set[int] = set()
        self.forwarded_ns: int | None = None
        self.wheel_angle = np.zeros(4)
        self.last_pose_t: float | None = None
        self.pose_stale = False
        self.last_telemetry = -math.inf
        self.samples_published = 0
        self.all_seen = False
        self.samples_incomplete = 0
        self.applied_counts = {'applied_none': 0, 'applied_unknown': 0}
        self.commands_forwarded = 0
        self.frames_sent = 0
        self.safe_frames = 0
        self.motor_levels = [DiagnosticStatus.OK] * 4
        self.safe_ramp = SafeRamp(ramp)
        self.last_sent = np.zeros(4)                  # torques of the last command frames
        self.stop_from: tuple[float, np.ndarray] | None = None   # deactivated: ramp start
        self.link.start()
        self.last_tick = -math.inf
        self.create_timer(2.0 * self.period_s, self.backup_tick, clock=self.wall)
        self.create_timer(0.2, self.check_graph, clock=self.wall)
        self.create_timer(1.0, self.publish_status, clock=self.wall)
        self.get_logger().info(f'can_bridge_node: {interface} {channel}'
                               + (f':{port}' if port else '') + f', {rate:g} Hz, commands '
                               f'from {self.command_source} only')

    # ------------------------------------------------------------ frames in
    def on_frame(self, frame_id: int, payload: bytes, t_s: float, stamp_ns: int) -> None:
        """Receive thread: check the frame and publish the samples it closes, right here (rclpy
        publishing is thread-safe; the state shared with the executor's callbacks is under
        ``self.lock``). No executor wake-up per frame: at 200 Hz that cost the bridge more CPU
        than all its decoding."""
        with self.lock:
            for sample in self.sup.on_frame(frame_id, payload, t_s, stamp_ns):
                self.publish_sample(sample)
            self._periodic(time.monotonic())

    def on_idle(self) -> None:
        """Receive thread, no frame for 2 periods (or the bus down): every frame received has
        been taken, so a cycle still open has lost its missing frames: closed here (c), never
        while its frames may still wait in the interface (a receive thread that ran late)."""
        with self.lock:
            for sample in self.sup.poll(time.monotonic()):
                self.publish_sample(sample)

    def backup_tick(self) -> None:
        """Executor timer: the periodic checks while the bus is silent."""
        with self.lock:
            self._periodic(time.monotonic())

    def _periodic(self, now: float) -> None:
        if now - self.last_tick >= self.period_s - 5e-4:
            self.last_tick = now
            self.tick(now)

    def publish_sample(self, s: CanSample) -> None:
        if not self.lifecycle_active:
            return
        if not self.all_seen:     # start-up: nothing until every input frame has come once
            self.all_seen = all(n in self.sup.latest for n in self.start_frames)
            if not self.all_seen:
                return
        if s.pose_source == 'none':   # and the INS has sent a complete epoch
            return
        # Stamped on the vehicle's cycle (fourwia_can.receiver.SampleClock): one period per
        # vehicle cycle, within [receive time - max lag, receive time] of the interface's
        # receive time (never later than now), always after the last sample published.
        now_ns = self.get_clock().now().nanoseconds
        t_ns = min(s.stamp_ns, now_ns) if s.stamp_ns else now_ns
        if self.recent and t_ns <= self.recent[-1]:
            t_ns = self.recent[-1] + 1
        if len(self.recent) == self.recent.maxlen:
            self.recent_set.discard(self.recent[0])
        self.recent.append(t_ns)
        self.recent_set.add(t_ns)
        if not s.complete:
            self.samples_incomplete += 1
        if np.all(np.isfinite(s.omega_radps)):
            dt = 0.0 if self.last_pose_t is None else t_ns * 1e-9 - self.last_pose_t
            self.wheel_angle = np.mod(self.wheel_angle + s.omega_radps * dt, 2.0 * math.pi)
        self.last_pose_t = t_ns * 1e-9     # the sample stamps: the vehicle's cycle
        sample = SensorSample(t_s=t_ns * 1e-9, omega_radps=s.omega_radps, vx_mps=s.vx_mps,
                              vy_mps=s.vy_mps, yaw_rate_radps=s.yaw_rate_radps,
                              ax_mps2=s.ax_mps2, ay_mps2=s.ay_mps2, delta_rad=s.delta_rad,
                              x_m=s.x_m, y_m=s.y_m, psi_rad=s.psi_rad,
                              applied_torque_nm=self._applied(s))
        new = self.new_message
        frames = self.frames
        wheels, odom, imu = encode_sensors(sample, t_ns, self.wheel_angle, new=new,
                                           frame_id=frames.base_frame,
                                           odom_frame=frames.odom_frame)
        if not s.pose_valid:      # dead-reckoned past the INS's staleness: not measured
            cov = list(odom.pose.covariance)
            for k in POSE_VARIANCES:
                cov[k] = -1.0
            odom.pose.covariance = cov
        if s.pose_valid == self.pose_stale:
            self.pose_stale = not s.pose_valid
            if self.pose_stale and self.sup.pose_from_ins:
                self.log_event('pose_stale', 'no GNSS/INS pose for more than '
                               f'{self.sup.ins_stale_cycles:g} cycles: odometry pose '
                               'dead-reckoned, covariance -1 (not measured)')
            elif not self.pose_stale:
                self.log_event('pose_back', 'GNSS/INS pose back', 'info')
        ref = new(DriverReference)
        ref.header.stamp = ns_to_stamp(t_ns)
        ref.header.frame_id = frames.base_frame
        ref.desired_speed = float(s.desired_speed_mps)
        ref.road_wheel_angle = float(s.reference_angle_rad)
        ref.corrective_angle = float(s.corrective_angle_rad)
        self.publish(self.pub_ref, ref)
        self.publish(self.pub_imu, imu)
        self.publish(self.pub_odom, odom)
        frames.publish_odom(t_ns, s.x_m, s.y_m, s.psi_rad, self.wheel_angle, s.delta_rad)
        self.publish(self.pub_wheels, wheels)
        self.samples_published += 1
        if s.t_s - self.last_telemetry >= self.telemetry_dt - 1e-4:
            self.last_telemetry = s.t_s
            js = new(JointState)
            js.header.stamp = ns_to_stamp(t_ns)
            js.header.frame_id = frames.base_frame
            js.name = list(WHEEL_JOINTS)
            js.position = []
            js.velocity = [float(m.wheel_speed_radps) for m in self.sup.motors]
            js.effort = [float(m.torque_nm) for m in self.sup.motors]
            self.publish(self.pub_motor, js)
            levels = [self._motor_level(i) for i in range(4)]
            if levels != self.motor_levels:   # an inverter's own fault: reported at once
                for i, (old, lvl) in enumerate(zip(self.motor_levels, levels)):
                    if lvl != old:
                        self.get_logger().warning(
                            f'inverter {WHEEL_CODES[i].lower()} reports: '
                            f'{self._motor_text(i, lvl)}')
                self.motor_levels = levels
                self._publish_status()

    def _applied(self, s: CanSample) -> np.ndarray:
        """Per wheel the torque of the command its inverter says it executed (NaN: unknown)."""
        # when the cycle's frames came (the interface's receive time, system clock): the age
        # is the frames', not this thread's
        now = s.receive_ns * 1e-9 if s.receive_ns else time.time()
        out = np.full(4, math.nan)
        for i, counter in enumerate(s.executed_counter):
            if not math.isfinite(s.omega_radps[i]):
                continue                     # status frame missing: the sample is refused
            if counter is None:
                self.applied_counts['applied_none'] += 1
                continue
            out[i] = self.encoder.sent_torque(i, counter, now)
            if not math.isfinite(out[i]):
                self.applied_counts['applied_unknown'] += 1
        return out

    # ------------------------------------------------------------ commands out
    def on_command(self, data: bytes) -> None:
        with self.lock:
            if self.lifecycle_active:
                self._on_command(data)

    def _on_command(self, data: bytes) -> None:
        now = time.monotonic()
        try:
            msg = self._decode_js(data)
        except cdr.CdrError as err:
            self.input_error('malformed', f'wheel_torque_cmd: {err}')
            return
        if not self.authority.accept(self.sub_cmd.get_publisher_count(), now):
            self.input_error('authority', f'wheel_torque_cmd while {self.publisher_text()}: '
                             'not forwarded (authority alarm)')
            return
        t_ns = self.input_stamp('wheel_torque_cmd', msg)
        if t_ns is None:
            return
        try:
            torque = decode_command(msg)
        except InvalidInputError as err:
            self.input_error(err.kind, f'wheel_torque_cmd: {err.detail}')
            return
        if t_ns not in self.recent_set:
            self.input_error('unknown_stamp', f'wheel_torque_cmd stamped {t_ns * 1e-9:.3f} s '
                             'answers no sample published lately')
            return
        if self.forwarded_ns is not None and t_ns <= self.forwarded_ns:
            self.input_error('stale_command', 'wheel_torque_cmd older than one forwarded')
            return
        self.input_ok()
        self.forwarded_ns = t_ns
        was_safe = self.path.safe
        self.send(self.path.command(torque, now))
        self.commands_forwarded += 1
        if was_safe:
            self.log_event('safe_left', 'controller commands are back: forwarding them', 'info')

    def send(self, torque) -> None:
        self.last_sent = np.asarray(torque, dtype=float)
        for frame_id, payload in self.encoder.frames(torque, time.time()):
            if self.link.send(frame_id, payload):
                self.frames_sent += 1

    def tick(self, now: float) -> None:
        """The safe command while no good command comes; the deactivation ramp."""
        if self.stop_from is not None:
            t0, torque = self.stop_from
            torque = self.safe_ramp.torque_after(torque, now - t0)
            self.send(torque)
            self.safe_frames += 1
            if not np.any(torque != 0.0):
                self.stop_from = None
                self.log_event('stopped', 'deactivated: torques at zero, no frame sent from '
                               'now on', 'info', period_s=0.0)
            return
        if not self.lifecycle_active:
            return
        was_safe = self.path.safe
        torque = self.path.tick(now, self.authority.alarm)
        if torque is not None:
            if not was_safe:
                self.log_event('safe', f'{self.path.safe_reason}: the bridge sends the safe '
                               'command (hold, then torques ramp to zero)')
            self.safe_frames += 1
            self.send(torque)

    # ------------------------------------------------------------ authority
    def publisher_text(self) -> str:
        return (f'{self.sub_cmd.get_publisher_count()} publishers matched, others in the '
                f'graph: {list(self.authority.others)}')

    def check_graph(self) -> None:
        with self.lock:
            self._check_graph()

    def _check_graph(self) -> None:
        infos = self.get_publishers_info_by_topic(self.sub_cmd.topic_name)
        # An endpoint whose node the graph cache does not know yet (_NODE_NAME_UNKNOWN_) is
        # left to the matched-writer count, which sees every writer that can deliver data.
        names = [(i.node_namespace.rstrip('/') + '/' + i.node_name) for i in infos
                 if 'UNKNOWN' not in i.node_name]
        now = time.monotonic()
        self.authority.matched(self.sub_cmd.get_publisher_count(), now)
        self.authority.update(names, now)
        if self.authority.alarm:
            self.log_event('authority', f'command authority alarm: {self.publisher_text()}; '
                           f'only {self.command_source} may command the motors')

    # ------------------------------------------------------------ status
    def _motor_level(self, i: int) -> int:
        m = self.sup.motors[i]
        if m.faults:
            return DiagnosticStatus.ERROR
        if m.derating or time.monotonic() - m.t_s > 0.1:
            return DiagnosticStatus.WARN
        return DiagnosticStatus.OK

    def _motor_text(self, i: int, level: int) -> str:
        m = self.sup.motors[i]
        if m.faults:
            return 'fault: ' + ', '.join(m.faults)
        return 'derating' if m.derating else ('silent' if level else 'ok')

    def publish_status(self) -> None:
        with self.lock:
            self._publish_status()

    def _publish_status(self) -> None:
        a, path, link = self.authority, self.path, self.link
        if a.alarm or not link.up:
            level = DiagnosticStatus.ERROR
            message = 'command authority alarm' if a.alarm else 'CAN bus down'
        elif path.safe or self.sup.counts or self.input_errors or self.pose_stale:
            level = DiagnosticStatus.WARN
            message = 'safe command sent' if path.safe else (
                'pose dead-reckoned (no GNSS/INS)' if self.pose_stale else 'bus faults counted')
        else:
            level, message = DiagnosticStatus.OK, 'ok'
        values = {'bus_up': link.up, 'reconnects': link.reconnects,
                  'samples_published': self.samples_published,
                  'samples_incomplete': self.samples_incomplete,
                  'frames_accepted': self.sup.frames_ok, 'frames_sent': self.frames_sent,
                  'commands_forwarded': self.commands_forwarded, 'safe': path.safe,
                  'safe_reason': path.safe_reason, 'safe_entries': path.safe_entries,
                  'safe_frames': self.safe_frames, 'authority_alarm': a.alarm,
                  'authority_alarms': a.alarms, 'authority_refused': a.refused,
                  'other_publishers': ','.join(a.others),
                  'gap_last_s': self.sup.last_gap_s, 'gap_max_s': self.sup.max_gap_s,
                  'stamp_lag_max_s': self.sup.stamp_lag_max_s,
                  'stamp_lag_mean_s': self.sup.stamp_lag_sum_s / max(1, self.sup.samples),
                  'pose_stale': self.pose_stale, 'samples_pose_ins': self.sup.samples_ins,
                  'samples_pose_dead_reckoned': self.sup.samples_dead_reckoned,
                  **self.applied_counts}
        values.update({f'frames_{k}': v for k, v in sorted(self.sup.counts.items())})
        values.update({f'bus_{k}': v for k, v in sorted(link.counts.items())})
        values.update(refused_values(self.input_errors))
        statuses = [diagnostic_status('fourwia/can_bridge', level, message, 'can_bridge_node',
                                      values)]
        for i, w in enumerate(WHEEL_CODES):
            m = self.sup.motors[i]
            lvl = self._motor_level(i)
            text = self._motor_text(i, lvl)
            statuses.append(diagnostic_status(
                f'fourwia/inverter/{w.lower()}', lvl, text, f'INV_{w}',
                {'phase_current_a': m.current_a, 'temperature_c': m.temperature_c,
                 'torque_nm': m.torque_nm, 'wheel_speed_radps': m.wheel_speed_radps,
                 'faults': ','.join(m.faults), 'derating': m.derating}))
        self.publish(self.pub_diag, diagnostic_array(self.get_clock().now().to_msg(),
                                                     statuses, self.get_namespace()))

    # ------------------------------------------------------------ lifecycle
    def activate(self) -> None:
        with self.lock:
            self.stop_from = None
            self.path.last_good_t = -math.inf    # no command yet in this activation

    def deactivate(self) -> None:
        with self.lock:
            if np.any(self.last_sent != 0.0):
                self.stop_from = (time.monotonic(), self.last_sent.copy())
                self.get_logger().info(
                    f'deactivated: torques ramp to zero at {self.safe_ramp.rate_nm_per_s:g} '
                    'N m/s, then no frame is sent')

    def release(self) -> None:
        link = getattr(self, 'link', None)
        if link is None:
            return
        self.get_logger().info(
            f'can_bridge_node: {self.samples_published} samples published '
            f'({self.samples_incomplete} incomplete), {self.commands_forwarded} commands '
            f'forwarded, frames: {self.sup.counts}, bus: {link.counts}, refused: '
            f'{self.input_errors}, gap max {self.sup.max_gap_s:.3f} s, applied: '
            f'{self.applied_counts}, pose: {self.sup.samples_ins} from the INS, '
            f'{self.sup.samples_dead_reckoned} dead-reckoned, stamp lag mean '
            f'{self.sup.stamp_lag_sum_s / max(1, self.sup.samples) * 1e3:.2f} ms, max '
            f'{self.sup.stamp_lag_max_s * 1e3:.2f} ms')
        link.stop()
        self.link = None


def main(args=None) -> int:
    return run_node(CanBridgeNode, args)
