"""plant_node: the simulated 4WIA vehicle on the ROS graph.

Publishes the sensor sample of every control period (``wheel_states``, ``odom``, ``imu``), the
driver's reference (``driver/reference``) and, for recording and scoring only, the truth
(``truth/plant``); applies the commands it receives on ``wheel_torque_cmd``; offers
``~/inject_fault`` (fourwia_msgs/InjectFault).

A managed node (fourwia_ros.base_node): configure builds the simulation from the parameters;
activate lets the run start (at once when the graph has matched: sensor subscribers and a
command publisher; else as soon as it has); deactivate stops applying commands, ramps the
torques to zero at ``safe_ramp_nm_per_s`` (in lockstep at once, in sim time; in realtime one
period per tick) and then the plant falls silent (no stepping, no publishing) until activated
again; cleanup drops the simulation.

Clock modes (parameter ``clock_mode``):

* ``lockstep``: the plant owns time. It publishes ``/clock`` and the sample stamped t_k, then steps
  only when the command stamped t_k has arrived; same inputs, same outputs, at whatever speed the
  graph can go. A sample whose command does not come within ``resend_timeout_s`` (wall) is
  published again (same stamp); a refused command holds the last good one for that step.
* ``realtime``: a wall-clock timer steps the plant at ``rate_hz`` with the newest command. When no
  good command has arrived for ``command_timeout_s``, the safe command applies: torques ramp to
  zero at ``safe_ramp_nm_per_s``; this is logged once and shown on ``/diagnostics`` (WARN) until
  commands return.

Commands (``wheel_torque_cmd``) are refused, counted per kind and reported once per episode when
they fail the rules of fourwia_ros.gate (bad stamp, then joint names, lengths, non-finite,
beyond 5000 N m); in lockstep a refused command for the waiting sample holds the last
good command for that step. In realtime a command must answer one of the last 400 samples
published and be newer than the last one applied [unknown_stamp / stale_command]. A good
command is clipped to the motor-driver range [k0 u_min, k0 u_max].

When the scenario's duration is reached the plant stops stepping and latches ``plant/done``.
"""

from __future__ import annotations

from collections import deque
import math
import time

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool

from fourwia_model import WHEELS
from fourwia_model.actuators import SAFE_RAMP_NM_PER_S, SafeRamp, applied_u
from fourwia_model.params import load_vehicle_params
from fourwia_model.sample_clock import SampleClock
from fourwia_msgs.msg import DriverReference, PlantTruth
from fourwia_msgs.srv import InjectFault
from fourwia_plant.build import build_plant_sim
from fourwia_plant.mismatch import parse_plant_tire, parse_sensor_faults
from fourwia_plant.motors import Fault, parse_faults
from fourwia_plant.scenarios import list_scenarios, load_scenario
from fourwia_ros.base_node import FourwiaNode
from fourwia_ros.diagnostics import (
    diagnostic_array,
    diagnostic_status,
    refused_values,
    timing_values,
)
from fourwia_ros.frames import FrameBroadcaster
from fourwia_ros.gate import InvalidInputError
from fourwia_ros.messages import (
    Decoded,
    FastReader,
    WireEncoder,
    decode_command,
    encode_sensors,
    ns_to_stamp,
    s_to_ns,
)
from fourwia_ros.params import ParameterError, check_by
from fourwia_ros.qos import CLOCK_QOS, LATCHED_QOS, OUTPUT_QOS, SENSOR_QOS
from fourwia_ros.run import run_node
from fourwia_ros.timing import PeriodWatch


def _parse_faults(spec: str) -> None:
    if spec != 'scenario':
        parse_faults(spec)


class PlantNode(FourwiaNode):
    """The simulated plant, stepping in lockstep with the controller or on the wall clock."""

    SENSORS_ON_ROS = True
    """False in a subclass that carries sensors and commands elsewhere (fourwia_plant
    .can_vehicle_node: on CAN); :meth:`publish_sensors` is then its own."""

    def __init__(self, name: str = 'plant_node') -> None:
        super().__init__(name)

    def configure(self) -> None:
        """Parameters, the simulation, publishers, subscriptions, services, timers."""
        p = self.param
        scenario = p('scenario', 'j-turn', 'scenario name (' + ', '.join(list_scenarios())
                     + ') or path of a scenario YAML', check=check_by(load_scenario),
                     read_only=True)
        mu = p('mu', -1.0, 'true tire-road friction; < 0 keeps the scenario value', lo=-1.0,
               hi=1.5, read_only=True)
        faults = p('faults', 'scenario', "fault schedule, e.g. 'rr:0.3@2.3' or 'none'; "
                   "'scenario' keeps the scenario's", check=check_by(_parse_faults),
                   read_only=True)
        driver_lag = p('driver_lag_s', -1.0, 'driver response lag tau3 (eq. 47), s; < 0: the '
                       'driver does not correct', lo=-1.0, hi=30.0, read_only=True)
        duration = p('duration_s', 0.0, 'run length, s; 0 keeps the scenario duration',
                     lo=0.0, hi=3600.0, read_only=True)
        self.clock_mode = p('clock_mode', 'lockstep', 'lockstep (sim time, /clock) or realtime '
                            '(wall clock)', choices=('lockstep', 'realtime'), read_only=True)
        rate = p('rate_hz', 200.0, 'sensor and control rate, Hz', lo=10.0, hi=2000.0,
                 read_only=True)
        integ_dt = p('integration_dt_s', 0.001, 'plant integration step, s (the control period '
                     'must be a whole multiple)', lo=1e-5, hi=0.01, read_only=True)
        seed = p('seed', 0, 'sensor-noise seed', lo=0, hi=2**31 - 1, read_only=True)
        plant_tire = p('plant_tire', '', "the plant's true tire as factors on the nominal "
                       "Magic Formula B, C, D, E ('B=0.8,rear.D=1.2'); '' = nominal",
                       check=check_by(parse_plant_tire), read_only=True)
        sensor_faults = p('sensor_faults', '', "wheel-speed sensor faults, comma-separated "
                          "'WHEEL:KIND:VALUE@SECONDS' (bias, scale, stuck, dropout); '' = none",
                          check=check_by(parse_sensor_faults), read_only=True)
        sensors = p('sensor_preset', 'default', 'sensor model preset',
                    choices=('default', 'perfect'), read_only=True)
        self.command_timeout_s = p('command_timeout_s', 0.05, 'realtime: command age after '
                                   'which the safe command applies, s', lo=0.001, hi=10.0)
        self.safe_ramp = p('safe_ramp_nm_per_s', SAFE_RAMP_NM_PER_S, 'realtime safe command: '
                           'torque ramp to zero, N m/s', lo=1.0, hi=1e6)
        self.resend_timeout_s = p('resend_timeout_s', 1.0, 'lockstep: wall time without the '
                                  'answering command before the sample is published again, s',
                                  lo=0.01, hi=60.0)
        delay = p('command_delay_periods', 0, 'test: each controller command is applied this '
                  'many periods late (a controller that answers late; the samples report what '
                  'was applied, wheel_states effort), periods', lo=0, hi=100, read_only=True)
        stamp_on_cycle = p('stamp_on_cycle', False, 'realtime: stamp the samples one period '
                           'apart (fourwia_model.sample_clock, at most 10 ms before the tick) '
                           "as the physics advances, instead of the tick's wall time",
                           read_only=True)
        self.catch_up = p('catch_up', False, 'realtime: after a late tick step (and publish) '
                          'every period the wall clock advanced, samples stamped on that '
                          'schedule, instead of one period per tick', read_only=True)
        self.clock_every = p('clock_every', 1, 'lockstep: publish /clock every Nth step (the '
                             "nodes' sim clock then lags up to N - 1 steps); 1 = every step",
                             lo=1, hi=1000, read_only=True)
        self.publish_truth = p('publish_truth', True, 'publish truth/plant (scoring and '
                               'recording only; a car has no truth)', read_only=True)
        vehicle = self.vehicle_params()

        dt = 1.0 / rate
        n_sub = dt / integ_dt
        if abs(n_sub - round(n_sub)) > 1e-6:
            raise ParameterError(f'1/rate_hz = {dt} s is not a whole multiple of '
                                 f'integration_dt_s = {integ_dt} s')
        try:
            self.sim = build_plant_sim(scenario, mu=None if mu < 0 else mu,
                                       faults=None if faults == 'scenario' else faults,
                                       driver_lag_s=None if driver_lag < 0 else driver_lag,
                                       control_dt=dt, integration_dt=integ_dt, seed=seed,
                                       sensor_preset=sensors, plant_tire=plant_tire or None,
                                       sensor_faults=sensor_faults or None,
                                       params=None if vehicle == load_vehicle_params()
                                       else vehicle)
        except ValueError as err:
            raise ParameterError(str(err)) from None
        self.dt_ns = s_to_ns(dt)
        self.sample_clock = SampleClock(self.dt_ns, 10_000_000) if stamp_on_cycle else None
        self.duration_s = duration if duration > 0 else self.sim.scenario.duration_s
        self.k0 = self.sim.params.k0

        self.pub_clock = self.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        if self.SENSORS_ON_ROS:
            self.pub_wheels = self.create_publisher(JointState, 'wheel_states', OUTPUT_QOS)
            self.pub_odom = self.create_publisher(Odometry, 'odom', OUTPUT_QOS)
            self.pub_imu = self.create_publisher(Imu, 'imu', OUTPUT_QOS)
            self.pub_ref = self.create_publisher(DriverReference, 'driver/reference', OUTPUT_QOS)
            # the odometry source broadcasts odom -> base_link and the wheel frames (REP-105)
            self.frames = FrameBroadcaster(self, self.sim.params)
            self.frames.publish_static()
        frames = ((self.frames.base_frame, self.frames.odom_frame) if self.SENSORS_ON_ROS
                  else ())
        self.wire = WireEncoder(*frames) if self.wire_cdr else None
        self.pub_truth = (self.create_publisher(PlantTruth, 'truth/plant', OUTPUT_QOS)
                          if self.publish_truth else None)
        self.pub_done = self.create_publisher(Bool, 'plant/done', LATCHED_QOS)
        if self.SENSORS_ON_ROS:
            self.create_decoded_subscription(JointState, 'wheel_torque_cmd', self.on_command,
                                             SENSOR_QOS, FastReader('command'))
        self.create_service(InjectFault, '~/inject_fault', self.on_inject_fault)

        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.started = False
        self.done = False
        self.stopping = False                # deactivated: ramping the torques to zero
        self.wheel_angle = np.zeros(4)
        self.last_u = np.zeros(4)            # control signal applied in the last period
        self.last_good_cmd_wall = None       # monotonic s of the newest good command
        self.pending_u = np.zeros(4)         # realtime: newest good command (control signal)
        self.late_u: deque[np.ndarray] = deque([np.zeros(4)] * delay)   # test: not yet applied
        self.safe_mode = False
        self.commands_applied = 0
        self.commands_refused = 0
        self.late_commands = 0
        self.resends = 0
        self.t0_wall_ns = 0
        self.current_ns = 0                  # stamp of the sample waiting for its command
        self.recent: deque[int] = deque(maxlen=400)   # realtime: stamps published lately
        self.recent_set: set[int] = set()
        self.applied_ns: int | None = None   # realtime: stamp of the newest applied command
        self.safe_entries = 0
        self.refused_current = False         # lockstep: a refused command for this step came
        self.holds = 0                       # lockstep: steps run on the held command
        self.safe_ticks = 0
        self.safe_entry_age_s = math.nan     # command age (wall) when the safe command began
        self.cmd_latency_max_s = 0.0         # realtime: arrival - stamp, largest since status
        self.watch = PeriodWatch(dt)         # realtime: tick periods, missed deadlines
        self.sample = self.sim.reset()
        self.sent_wall = 0.0
        if self.clock_mode == 'lockstep':
            self.create_timer(0.05, self.lockstep_watchdog, clock=self.wall)
        else:
            self.create_timer(dt, self.realtime_tick, clock=self.wall)
        self.create_timer(1.0, self.publish_status, clock=self.wall)
        self.publish(self.pub_done, Bool(data=False))
        self.get_logger().info(
            f'plant_node: scenario {self.sim.scenario.name}, mu {self.sim.mu}, faults '
            f'{self.sim.faults.to_string()}, {self.clock_mode} at {rate:g} Hz, '
            f'{self.duration_s:g} s' + ('' if self.autostart else ', waiting for activation'))

    # ------------------------------------------------------------ lifecycle, start
    def activate(self) -> None:
        """The run starts (now if the graph has matched) or resumes where it was paused."""
        self.stopping = False
        if not self.started:
            if self.ready_to_start():
                self.get_logger().info('activated, graph matched: starting')
                self.start()
        elif not self.done and self.clock_mode == 'lockstep':
            self.publish_sample()          # the exchange goes on from the waiting sample

    def deactivate(self) -> None:
        """Stop applying commands: ramp the torques to zero, then fall silent."""
        if not self.started or self.done:
            return
        self.stopping = True
        self.get_logger().info(f'deactivated at t = {self.sim.t_s:.3f} s: torques ramp to zero '
                               f'at {self.safe_ramp:g} N m/s, then the plant pauses')
        if self.clock_mode == 'lockstep':   # sim time: the ramp runs now
            while self.stopping:
                self.ramp_down_step()

    def ramp_down_step(self) -> None:
        """One period of the deactivation ramp; silent (paused) once every torque is zero."""
        if np.any(self.last_u != 0.0) and not self.done:
            self.advance(SafeRamp(self.safe_ramp).step_u(self.last_u, self.sim.control_dt,
                                                         self.k0))
        if self.done or not np.any(self.last_u != 0.0):
            self.stopping = False
            self.log_event('paused', f'torques at zero at t = {self.sim.t_s:.3f} s: paused',
                           'info', period_s=0.0)

    def ready_to_start(self) -> bool:
        return (self.pub_wheels.get_subscription_count() > 0
                and self.pub_odom.get_subscription_count() > 0
                and self.count_publishers('wheel_torque_cmd') > 0)

    def start(self) -> None:
        self.started = True
        self.t0_wall_ns = time.time_ns()
        if self.clock_mode == 'lockstep':
            self.publish_sample()

    # ------------------------------------------------------------ publishing a sample
    def stamp_ns(self) -> int:
        if self.clock_mode == 'lockstep':
            return s_to_ns(self.sim.t_s)
        now = self.now_ns()
        if self.catch_up and self.started:      # its time on the wall schedule
            return min(self.t0_wall_ns + s_to_ns(self.sim.t_s), now)
        return now if self.sample_clock is None else self.sample_clock.stamp(now)

    def publish_sample(self) -> None:
        t_ns = self.stamp_ns()
        self.current_ns = t_ns
        if self.clock_mode == 'realtime':
            if len(self.recent) == self.recent.maxlen:
                self.recent_set.discard(self.recent[0])
            self.recent.append(t_ns)
            self.recent_set.add(t_ns)
        truth = self.sim.truth()
        self.publish_sensors(t_ns, truth)
        self.sent_wall = time.monotonic()
        self.refused_current = False
        if self.pub_truth is None:
            return
        state = truth['state']
        values = {
            'sim_time': float(truth['t_s']), 'mu': float(truth['mu']),
            'k': [float(v) for v in truth['k']], 'torque': [float(v) for v in state.torque_nm],
            'fx': [float(v) for v in truth['fx_n']], 'fy': [float(v) for v in truth['fy_n']],
            'fz': [float(v) for v in truth['fz_n']], 'x': float(state.x_m),
            'y': float(state.y_m), 'yaw': float(state.psi_rad), 'vx': float(state.vx_mps),
            'vy': float(state.vy_mps), 'yaw_rate': float(state.yaw_rate_radps),
            'omega': [float(v) for v in state.omega_radps],
            'road_wheel_angle': float(truth['delta_rad'])}
        if self.wire is not None:
            self.publish(self.pub_truth, self.wire.truth(t_ns, values))
            return
        msg = PlantTruth(**values)
        msg.header.stamp = ns_to_stamp(t_ns)
        msg.header.frame_id = 'base_link'
        self.publish(self.pub_truth, msg)

    def publish_sensors(self, t_ns: int, truth: dict) -> None:
        """Publish /clock (lockstep) and the sensor sample and driver reference of t_ns."""
        if self.clock_mode == 'lockstep' and (t_ns // self.dt_ns) % self.clock_every == 0:
            if self.wire is not None:
                self.publish(self.pub_clock, self.wire.clock(t_ns))
            else:
                clock = ClockMsg()
                clock.clock = ns_to_stamp(t_ns)
                self.publish(self.pub_clock, clock)
        frames = self.frames
        v_des, delta = self.sim.driver_reference()
        if self.wire is not None:
            wheels, odom, imu = self.wire.sensors(self.sample, t_ns, self.wheel_angle)
            ref = self.wire.reference(t_ns, v_des, delta, truth['delta_correction_rad'])
        else:
            wheels, odom, imu = encode_sensors(self.sample, t_ns, self.wheel_angle,
                                               frame_id=frames.base_frame,
                                               odom_frame=frames.odom_frame)
            ref = DriverReference(desired_speed=float(v_des), road_wheel_angle=float(delta),
                                  corrective_angle=float(truth['delta_correction_rad']))
            ref.header.stamp = ns_to_stamp(t_ns)
            ref.header.frame_id = frames.base_frame
        self.publish(self.pub_ref, ref)
        self.publish(self.pub_imu, imu)
        self.publish(self.pub_odom, odom)
        frames.publish_odom(t_ns, self.sample.x_m, self.sample.y_m, self.sample.psi_rad,
                            self.wheel_angle, self.sample.delta_rad)
        self.publish(self.pub_wheels, wheels)

    def periods_due(self) -> int:
        """Realtime: control periods to step now: 1, or with ``catch_up`` every period the
        wall clock has advanced past the physics (0 on a tick before the next one is due; at
        most 20: a longer stall is not re-run), each one published (a late sampler's samples
        come late, none is left out)."""
        if not self.catch_up:
            return 1
        behind = (time.time_ns() - self.t0_wall_ns) // self.dt_ns - round(
            self.sim.t_s * 1e9 / self.dt_ns)
        return int(min(max(behind, 0), 20))

    def advance(self, u: np.ndarray) -> None:
        """Step the plant one control period with control signals u, then publish."""
        self.last_u = u
        self.sample = self.sim.step(u)
        self.wheel_angle = np.mod(self.wheel_angle + self.sample.omega_radps * self.sim.control_dt,
                                  2.0 * math.pi)
        if self.sim.t_s >= self.duration_s - 1e-9:
            self.finish()
            return
        self.publish_sample()

    def finish(self) -> None:
        if self.done:
            return
        self.done = True
        # Publish the final sample too (so the last state is on record), then latch done.
        self.publish_sample()
        self.publish(self.pub_done, Bool(data=True))
        self.get_logger().info(f'scenario done at t = {self.sim.t_s:.3f} s: '
                               f'{self.commands_applied} commands applied, '
                               f'{self.commands_refused} refused, {self.resends} resends')

    # ------------------------------------------------------------ commands
    def on_command(self, msg: JointState) -> None:
        if not self.lifecycle_active:
            return                          # inactive: commands are not applied
        fast = type(msg) is Decoded      # the fast path: stamp and torques already checked
        t_ns = msg.t_ns if fast else self.input_stamp('wheel_torque_cmd', msg)
        if t_ns is None:
            self.commands_refused += 1
            return
        try:
            torque = msg.value if fast else decode_command(msg)
        except InvalidInputError as err:
            self.commands_refused += 1
            self.input_error(err.kind, f'wheel_torque_cmd: {err.detail}')
            if self.clock_mode == 'lockstep' and t_ns == self.current_ns:
                # A good command for this step may still come (a bad copy must not pre-empt
                # it); if none has by the resend timeout, the last good command is held.
                self.refused_current = True
            return
        u = applied_u(torque, self.k0, self.sim.params.u_min, self.sim.params.u_max)
        if self.clock_mode == 'lockstep':
            if not self.started or self.done or t_ns != self.current_ns:
                self.late_commands += 1     # duplicate, stale or early: not for this step
                return
            self.input_ok()
            self.commands_applied += 1
            self.advance(self.delayed(u))
        else:
            if t_ns not in self.recent_set:
                self.commands_refused += 1
                self.input_error('unknown_stamp', f'wheel_torque_cmd stamped {t_ns * 1e-9:.3f} '
                                 's answers no sample published lately')
                return
            if t_ns < self.current_ns:
                self.watch.late += 1        # the next sample was out before it came
            if self.applied_ns is not None and t_ns <= self.applied_ns:
                self.late_commands += 1     # older than one applied already: out of order
                return
            self.input_ok()
            latency = self.now_ns() - t_ns
            self.cmd_latency_max_s = max(self.cmd_latency_max_s, latency * 1e-9)
            self.applied_ns = t_ns
            self.commands_applied += 1
            self.pending_u = u
            self.last_good_cmd_wall = time.monotonic()

    def delayed(self, u: np.ndarray) -> np.ndarray:
        """The command to apply now: u itself, or (``command_delay_periods``) the one given
        that many periods ago."""
        if not self.late_u:
            return u
        self.late_u.append(u)
        return self.late_u.popleft()

    # ------------------------------------------------------------ lockstep watchdog
    def lockstep_watchdog(self) -> None:
        if not self.lifecycle_active:
            return
        if not self.started:
            if self.ready_to_start():
                self.get_logger().info('graph matched: starting')
                self.start()
            return
        if self.done:
            return
        if time.monotonic() - self.sent_wall > self.resend_timeout_s:
            if self.refused_current:
                self.holds += 1
                self.get_logger().warning(
                    f'only refused commands for t = {self.current_ns * 1e-9:.3f} s within '
                    f'{self.resend_timeout_s:g} s: holding the last good command for this step')
                self.advance(self.last_u)
                return
            self.resends += 1
            if self.resends == 1 or self.resends % 50 == 0:
                self.get_logger().warning(
                    f'no command for t = {self.current_ns * 1e-9:.3f} s after '
                    f'{self.resend_timeout_s:g} s: publishing the sample again '
                    f'({self.resends} resends)')
            self.publish_sample()

    # ------------------------------------------------------------ realtime
    def stepping(self) -> bool:
        """Realtime: start once active and ready, run the deactivation ramp, and say whether
        the run steps now."""
        if self.stopping:
            self.ramp_down_step()
            return False
        if not self.lifecycle_active:
            return False
        if not self.started:
            if not self.ready_to_start():
                return False
            self.start()
        return not self.done

    def realtime_tick(self) -> None:
        if not self.stepping():
            self.watch.pause()
            return
        now = time.monotonic()
        self.watch.tick(now)
        if self.current_ns and self.applied_ns != self.current_ns:
            self.watch.missed += 1          # sample k+1 goes out with no command for k
        fresh = (self.last_good_cmd_wall is not None
                 and now - self.last_good_cmd_wall <= self.command_timeout_s)
        if fresh:
            if self.safe_mode:
                self.log_event('safe_left', 'commands are back: leaving the safe command', 'info')
            self.safe_mode = False
            u = self.delayed(self.pending_u)
        else:
            if not self.safe_mode and self.last_good_cmd_wall is not None:
                self.safe_entries += 1
                self.safe_entry_age_s = now - self.last_good_cmd_wall
                self.log_event('safe', f'no command for {self.safe_entry_age_s:.3f} s (timeout '
                               f'{self.command_timeout_s:g} s): safe command (torques ramp to '
                               f'zero at {self.safe_ramp:g} N m/s)')
            self.safe_mode = self.last_good_cmd_wall is not None or self.sim.t_s > 0.5
            if self.safe_mode:
                self.safe_ticks += 1
            u = SafeRamp(self.safe_ramp).step_u(self.last_u, self.sim.control_dt, self.k0)
        for _ in range(self.periods_due()):
            if not self.done:
                self.advance(u)

    # ------------------------------------------------------------ services, status
    def on_inject_fault(self, request: InjectFault.Request,
                        response: InjectFault.Response) -> InjectFault.Response:
        try:
            wheel = WHEELS.index(request.wheel.strip().lower())
        except ValueError:
            response.accepted = False
            response.message = f'unknown wheel {request.wheel!r}; use one of {list(WHEELS)}'
            return response
        shape = request.shape.strip().lower() or 'step'
        try:
            onset = max(float(request.onset_time), self.sim.t_s)
            kwargs = {}
            if shape == 'ramp':
                kwargs['ramp_s'] = float(request.ramp_duration)
            elif shape == 'intermittent':
                kwargs['period_s'] = float(request.period)
                kwargs['duty'] = float(request.duty) if request.duty > 0 else 0.5
            if not 0.0 <= request.gain_factor <= 1.5:
                raise ValueError(f'gain_factor {request.gain_factor} outside [0, 1.5]')
            fault = Fault(wheel, float(request.gain_factor), onset, shape, **kwargs)
        except (ValueError, TypeError) as err:
            response.accepted = False
            response.message = str(err)
            return response
        self.sim.inject_fault(fault)
        response.accepted = True
        response.message = f'scheduled {fault.to_string()}'
        self.get_logger().info(f'fault injected: {fault.to_string()}')
        return response

    def timing_values(self) -> dict:
        """Deadline figures (fourwia_ros.timing; realtime: tick periods, samples published
        without a command for the previous one, commands that came after the next sample)."""
        return self.watch.values()

    def publish_status(self) -> None:
        level = DiagnosticStatus.WARN if self.safe_mode or self.input_errors else \
            DiagnosticStatus.OK
        message = 'safe command applied' if self.safe_mode else (
            'refused commands' if self.input_errors else 'ok')
        status = diagnostic_status(
            'fourwia/plant', level, message, 'plant_node',
            {'sim_time_s': self.sim.t_s, 'clock_mode': self.clock_mode,
             'commands_applied': self.commands_applied, 'commands_refused': self.commands_refused,
             'late_commands': self.late_commands, 'resends': self.resends,
             'holds': self.holds, 'safe_entries': self.safe_entries, 'safe_ticks': self.safe_ticks,
             'safe_entry_command_age_s': self.safe_entry_age_s,
             'command_timeout_s': self.command_timeout_s,
             'command_latency_max_s': self.cmd_latency_max_s,
             'faults': self.sim.faults.to_string(), **refused_values(self.input_errors),
             **timing_values(self.timing_values())})
        self.cmd_latency_max_s = 0.0
        self.publish(self.pub_diag, diagnostic_array(self.get_clock().now().to_msg(), [status],
                                                     self.get_namespace()))


def main(args=None) -> int:
    return run_node(PlantNode, args)
