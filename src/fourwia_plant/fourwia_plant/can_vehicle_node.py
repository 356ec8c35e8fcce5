"""can_vehicle: the simulated vehicle behind the CAN (the bench side of can_bridge_node).

The plant simulation of plant_node (realtime only), but its sensors leave on CAN frames of
fourwia_can's DBC and its torque commands come in on CAN: inverter status x4 (wheel speed,
torque estimate, phase current, temperature, fault bits), steering angle, IMU, vehicle speed,
driver input and the GNSS/INS pose (``InsPosition``, ``InsHeading``: the plant's odometry pose,
with the sim plant's sensor noise, in the local frame of the run's start) every control period
(driver input and pose sent first in the burst, so they reach the bridge before the sample
frames of their cycle close it). What the
plant publishes for evaluation stays on ROS as plant_node has it: ``truth/plant``,
``plant/done``, ``/diagnostics``, ``~/inject_fault``. Managed as plant_node is (configure opens
the bus, activate starts the run, deactivate ramps every inverter's torque to zero and then
sends no frame, cleanup closes the bus).

Each inverter checks its command frames itself (CRC, alive counter: fourwia_can.codec) and has
its own timeout: no good frame for ``command_timeout_s`` (from the interface's receive time of
the frame) and its torque ramps to zero at ``safe_ramp_nm_per_s`` (reported on /diagnostics,
like plant_node's realtime safe command). The bus is polled at each step, in the step's own
thread (fourwia_can.link.BusLink.poll): every command frame received before the step is
executed by it. ``catch_up`` is on by default here (an ECU keeps its cycle); at cleanup the
node logs how many of its ticks stepped 0, 1, 2 and 3+ periods.
Its status frame names the command it executed over the step just ended
(``TorqueCmdCounter``, ``TorqueCmdExecuted`` 0 while it runs none: before the first command,
its own ramp), so the bridge can say what was applied.

Fault injection on the bus (bench tests): ``drop_fraction`` of the frames sent are dropped at
random (seed ``drop_seed``); no frame at all is sent for ``gap_s`` from sim time ``gap_at_s``;
no INS frame for ``ins_gap_s`` from sim time ``ins_gap_at_s`` (a GNSS/INS outage);
``inverter_fault`` 'WHEEL:KIND@SECONDS' sets an inverter's own fault bit from that time
(KIND overcurrent, overtemp, dclink or derating).
"""

from __future__ import annotations

from collections import deque
import math
import time

from diagnostic_msgs.msg import DiagnosticStatus
from fourwia_can.codec import (
    COMMAND_FRAMES,
    STATUS_FRAMES,
    WHEEL_CODES,
    CanCodec,
    CounterCheck,
    FrameError,
)
from fourwia_can.link import BusLink, bus_factory
import numpy as np

from fourwia_model import WHEELS
from fourwia_model.actuators import SafeRamp, applied_u
from fourwia_plant.plant_node import PlantNode
from fourwia_ros.diagnostics import diagnostic_array, diagnostic_status
from fourwia_ros.params import ParameterError, check_by
from fourwia_ros.run import run_node

FAULT_KINDS = {'overcurrent': 'FaultOverCurrent', 'overtemp': 'FaultOverTemp',
               'dclink': 'FaultDcLink', 'derating': 'Derating'}


def parse_inverter_fault(spec: str) -> tuple[int, str, float] | None:
    """'rr:derating@3' -> (3, 'Derating', 3.0); 'none' or '' -> None.

    :raises ValueError: on anything else.
    """
    spec = spec.strip().lower()
    if spec in ('', 'none'):
        return None
    try:
        wheel, rest = spec.split(':')
        kind, at = rest.split('@')
        return WHEELS.index(wheel), FAULT_KINDS[kind], float(at)
    except (ValueError, KeyError):
        raise ValueError(f"inverter_fault {spec!r}: use 'WHEEL:KIND@SECONDS' with WHEEL in "
                         f'{list(WHEELS)} and KIND in {sorted(FAULT_KINDS)}') from None


class CanVehicleNode(PlantNode):
    """The simulated vehicle ECU on CAN (see the module doc)."""

    SENSORS_ON_ROS = False

    def __init__(self) -> None:
        super().__init__('can_vehicle')

    def configure(self) -> None:
        # a vehicle ECU keeps its cycle (a hardware timer): after a late step every period due
        # is stepped and sent (plant_node's catch_up, on by default here)
        self.param('catch_up', True, 'after a late step, step (and send) every period the '
                   'wall clock advanced, as an ECU on its hardware timer does; false: one '
                   'period per step', read_only=True)
        super().configure()
        if self.clock_mode != 'realtime':
            raise ParameterError('can_vehicle runs on the wall clock only: clock_mode must be '
                                 'realtime')
        p = self.param
        interface = p('interface', 'udp_multicast', 'python-can interface', read_only=True)
        channel = p('channel', '239.74.163.2', 'python-can channel', read_only=True)
        bitrate = p('bitrate', 500000, 'bit rate, bit/s', lo=10000, hi=1000000, read_only=True)
        port = p('port', 0, 'udp_multicast port; 0: default', lo=0, hi=65535, read_only=True)
        self.drop_fraction = p('drop_fraction', 0.0, 'fraction of frames dropped at random',
                               lo=0.0, hi=1.0, read_only=True)
        drop_seed = p('drop_seed', 1, 'seed of the frame drops', lo=0, hi=2**31 - 1,
                      read_only=True)
        self.gap_at_s = p('gap_at_s', -1.0, 'sim time of a gap without any frame, s; < 0: none',
                          lo=-1.0, hi=3600.0, read_only=True)
        self.gap_s = p('gap_s', 0.1, 'length of that gap, s', lo=0.0, hi=60.0, read_only=True)
        self.ins_gap_at_s = p('ins_gap_at_s', -1.0, 'sim time of an INS outage (no InsPosition '
                              'or InsHeading frame), s; < 0: none', lo=-1.0, hi=3600.0,
                              read_only=True)
        self.ins_gap_s = p('ins_gap_s', 0.3, 'length of that outage, s', lo=0.0, hi=60.0,
                           read_only=True)
        self.ins_gap_frames = 0
        self.kt = p('motor_kt_nm_per_a', 1.6, 'motor torque constant (phase current = torque / '
                    'kt), N m/A', lo=0.01, hi=100.0, read_only=True)
        self.inverter_fault = parse_inverter_fault(
            p('inverter_fault', 'none', "an inverter's own fault bit, 'WHEEL:KIND@SECONDS' or "
              "'none'", check=check_by(parse_inverter_fault), read_only=True))
        self.codec = CanCodec()
        self.rng = np.random.default_rng(drop_seed)
        self.cmd_ids = {self.codec.frame_id(n): i for i, n in enumerate(COMMAND_FRAMES)}
        self.cmd_checks = [CounterCheck(3, 0.02) for _ in COMMAND_FRAMES]
        self.cmd_u = np.zeros(4)
        self.cmd_counter = [0] * 4           # counter of the frame that set cmd_u, per wheel
        self.executed: list[int | None] = [None] * 4   # counter run over the last step
        self.cmd_wall: list[float | None] = [None] * 4
        self.counters: dict[str, int] = {}
        self.cycle = 0
        self.dropped = 0
        self.gap_frames = 0
        self.sent = 0
        self.temperature = np.full(4, 25.0)
        self.wheel_safe = [False] * 4
        self.frames: deque = deque()
        self.steps_per_tick = [0, 0, 0, 0]   # ticks that stepped 0, 1, 2, 3+ periods
        own = [self.codec.frame_id(n) for n in self.codec.by_name if n not in COMMAND_FRAMES]
        # polled at each step, no receive thread (fourwia_can.link: a thread starved by the
        # step's own work left command frames received in time untaken at the step, and the
        # inverters timed out on them)
        self.link = BusLink(bus_factory(interface, channel, bitrate, list(self.cmd_ids), port),
                            self.on_frame, own_ids=own,
                            log=lambda text: self.log_event('bus', text))
        self.link.poll()
        self.get_logger().info(f'can_vehicle on {interface} {channel}'
                               + (f':{port}' if port else ''))

    def ready_to_start(self) -> bool:
        return self.link.up

    # ------------------------------------------------------------ commands from CAN
    def on_frame(self, frame_id: int, payload: bytes, t_s: float, stamp_ns: int = 0) -> None:
        # taken at the step (link.poll, then drain); the inverter's timeout runs from the
        # interface's receive time (system clock), not from when the step got to the frame
        self.frames.append((frame_id, payload, stamp_ns * 1e-9 if stamp_ns else time.time()))

    def drain(self) -> None:
        while self.frames:
            frame_id, payload, t_s = self.frames.popleft()
            i = self.cmd_ids.get(frame_id)
            if i is None:
                self.input_error('unknown_id', f'frame 0x{frame_id:X}')
                continue
            try:
                dec = self.codec.decode(frame_id, payload)
            except FrameError as err:
                self.commands_refused += 1
                self.input_error(err.kind, f'{COMMAND_FRAMES[i]}: {err.detail}')
                continue
            ok, kind = self.cmd_checks[i].check(dec.counter, t_s)
            if not ok:
                self.commands_refused += 1
                self.input_error(kind, f'{COMMAND_FRAMES[i]}: counter {dec.counter}')
                continue
            torque = dec.values['TorqueCmd']
            if not math.isfinite(torque):
                self.commands_refused += 1
                self.input_error('out_of_range', f'{COMMAND_FRAMES[i]}: torque out of range')
                continue
            self.input_ok()
            self.commands_applied += 1
            self.cmd_u[i] = float(applied_u([torque], self.k0, self.sim.params.u_min,
                                            self.sim.params.u_max)[0])
            self.cmd_counter[i] = dec.counter
            self.cmd_wall[i] = t_s
            self.last_good_cmd_wall = t_s

    def realtime_tick(self) -> None:
        if self.link is not None:   # every frame the interface holds now (reopens it if down)
            self.link.poll()
        if not self.stepping():
            self.frames.clear()      # not stepping: no command is executed
            return
        self.drain()        # the command frames received since the last step
        now = time.time()   # the clock of the frames' receive times
        ramp = SafeRamp(self.safe_ramp)
        u = np.array(self.last_u, dtype=float)
        for i in range(4):
            seen = self.cmd_wall[i]
            if seen is not None and now - seen <= self.command_timeout_s:
                if self.wheel_safe[i]:
                    self.log_event('safe_left', f'{WHEELS[i]} commands are back', 'info')
                self.wheel_safe[i] = False
                u[i] = self.cmd_u[i]
                self.executed[i] = self.cmd_counter[i]
                continue
            self.executed[i] = None           # no command ran: none yet, or the own ramp
            if seen is None and self.sim.t_s <= 0.5:
                u[i] = 0.0
                continue
            if not self.wheel_safe[i]:
                self.safe_entries += 1
                age = math.inf if seen is None else now - seen
                self.safe_entry_age_s = age
                self.log_event(f'safe_{i}', f'inverter {WHEELS[i]}: no good command for '
                               f'{age:.3f} s (timeout {self.command_timeout_s:g} s): torque '
                               f'ramps to zero at {self.safe_ramp:g} N m/s')
            self.wheel_safe[i] = True
            u[i] = ramp.step_u(u[i:i + 1], self.sim.control_dt, self.k0)[0]
        self.safe_mode = any(self.wheel_safe)
        if self.safe_mode:
            self.safe_ticks += 1
        due = self.periods_due()
        self.steps_per_tick[min(due, 3)] += 1
        for _ in range(due):
            if not self.done:
                self.advance(u)

    # ------------------------------------------------------------ sensors to CAN
    def _send(self, name: str, values: dict) -> None:
        t = self.sim.t_s
        if self.gap_at_s >= 0 and self.gap_at_s <= t < self.gap_at_s + self.gap_s:
            self.gap_frames += 1
            return
        if self.drop_fraction > 0 and self.rng.random() < self.drop_fraction:
            self.dropped += 1
            self.counters[name] = self.counters.get(name, 0) + 1   # lost on the wire
            return
        lo_hi = {s: self.codec.signal_range(name, s) for s in values}
        clipped = {s: min(max(float(v), lo_hi[s][0]), lo_hi[s][1]) for s, v in values.items()}
        counter = self.counters.get(name, 0)
        self.counters[name] = counter + 1
        if self.link.send(self.codec.frame_id(name), self.codec.encode(name, clipped, counter)):
            self.sent += 1

    def publish_sensors(self, t_ns: int, truth: dict) -> None:
        s = self.sample
        v_des, delta = self.sim.driver_reference()
        self._send('DriverInput', {'DesiredSpeed': v_des, 'RoadWheelAngle': delta,
                                   'CorrectiveAngle': truth['delta_correction_rad']})
        self.send_pose(s.x_m, s.y_m, s.psi_rad)
        self.cycle += 1
        torque = np.asarray(truth['state'].torque_nm, dtype=float)
        current = torque / self.kt
        dt = self.sim.control_dt
        # first-order winding temperature: 20 mOhm, 0.05 K/W to 25 degC, 2 kJ/K
        self.temperature += dt * (0.02 * current ** 2 - (self.temperature - 25.0) / 0.05) / 2e3
        fault = self.inverter_fault
        for i, name in enumerate(STATUS_FRAMES):
            bits = {'FaultOverCurrent': 0, 'FaultOverTemp': float(self.temperature[i] > 150.0),
                    'FaultDcLink': 0, 'Derating': float(self.temperature[i] > 120.0)}
            if fault is not None and fault[0] == i and self.sim.t_s >= fault[2]:
                bits[fault[1]] = 1
            executed = self.executed[i]
            self._send(name, {'WheelSpeed': s.omega_radps[i], 'TorqueActual': torque[i],
                              'PhaseCurrent': current[i], 'Temperature': self.temperature[i],
                              'TorqueCmdCounter': executed or 0,
                              'TorqueCmdExecuted': float(executed is not None), **bits})
        self._send('SteeringAngle', {'RoadWheelAngle': s.delta_rad})
        self._send('IMU', {'YawRate': s.yaw_rate_radps, 'Ax': s.ax_mps2, 'Ay': s.ay_mps2})
        self._send('VehicleSpeed', {'Vx': s.vx_mps, 'Vy': s.vy_mps})

    def send_pose(self, x_m: float, y_m: float, psi_rad: float) -> None:
        """The INS epoch of this cycle: both frames with the same counter (each frame's
        counter counts every epoch, a frame dropped on the wire too); PoseValid 0 beyond the
        DBC's position range (the INS's local frame ends there: a clipped position would be a
        wrong one)."""
        t = self.sim.t_s
        if self.ins_gap_at_s >= 0 and self.ins_gap_at_s <= t < self.ins_gap_at_s + \
                self.ins_gap_s:
            self.ins_gap_frames += 2
            return
        lo, hi = self.codec.signal_range('InsPosition', 'PosX')
        valid = all(math.isfinite(v) for v in (x_m, y_m, psi_rad)) and lo <= x_m <= hi \
            and lo <= y_m <= hi
        if not valid:
            x_m = y_m = psi_rad = 0.0
        self._send('InsPosition', {'PosX': x_m, 'PosY': y_m, 'PoseValid': float(valid)})
        self._send('InsHeading', {'Heading': math.remainder(psi_rad, 2.0 * math.pi)})

    # ------------------------------------------------------------ status
    def publish_status(self) -> None:
        super().publish_status()
        link = self.link
        level = DiagnosticStatus.OK if link.up else DiagnosticStatus.ERROR
        status = diagnostic_status(
            'fourwia/can_vehicle', level, 'ok' if link.up else 'CAN bus down', 'can_vehicle',
            {'frames_sent': self.sent, 'frames_dropped': self.dropped,
             'frames_gap': self.gap_frames, 'frames_ins_gap': self.ins_gap_frames,
             'reconnects': link.reconnects,
             'inverters_safe': ','.join(w for w, s in zip(WHEELS, self.wheel_safe) if s),
             **{f'bus_{k}': v for k, v in sorted(link.counts.items())},
             **{f'temperature_{w}_c': float(t) for w, t in zip(WHEEL_CODES, self.temperature)}})
        self.publish(self.pub_diag, diagnostic_array(self.get_clock().now().to_msg(), [status],
                                                     self.get_namespace()))

    def release(self) -> None:
        link = getattr(self, 'link', None)
        if link is not None:
            self.get_logger().info(f'can_vehicle: ticks that stepped 0 / 1 / 2 / 3+ periods: '
                                   f'{self.steps_per_tick}')
            link.stop()
            self.link = None


def main(args=None) -> int:
    return run_node(CanVehicleNode, args)
