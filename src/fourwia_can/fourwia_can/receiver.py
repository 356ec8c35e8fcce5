"""The bridge's input side: received frames -> checked signals -> one sensor sample per cycle.

Pure code (no rclpy, no python-can). Every frame goes through the E2E check (CRC, then alive
counter, :mod:`fourwia_can.codec`) and the DBC range check; every refusal is counted by kind.

**Cycles.** The vehicle sends the frames of one sensor sample (:data:`SAMPLE_FRAMES`) once per
control period. A cycle is closed and its sample handed out when (a) every sample frame has
arrived, (b) a sample frame arrives a second time (the next cycle began: the one open lost a
frame), or (c) :meth:`InputSupervisor.poll` finds it open for longer than ``close_after_s``.

**Staleness.** A sample frame missing from its cycle makes its signals NaN in the sample
(counted ``stale_<frame>``); the driver input (not part of the sample: its last value is held)
is stale when it has missed ``stale_factor`` cycles of its own (counted in sample cycles: 2.5
for its 5 ms, 5 for a 10 ms frame). It comes every 5 ms, not at a slower HMI rate, because the
controller differentiates the desired speed from one sample to the next (its reference model's
feedforward): a 10 ms frame held for two 5 ms samples made that derivative 0 and 2a in turn,
and the torque commands alternated (15 / 95 N m on a 55 N m mean, measured on the j-turn).
NaN is refused by every downstream input gate (fourwia_ros.gate, kind non_finite): the
estimators answer "cannot tell", never a motor fault.

**What was applied.** Each status frame names the torque command its inverter executed over
the cycle just ended (``TorqueCmdCounter``, valid with ``TorqueCmdExecuted``); the sample keeps
it per wheel (:attr:`CanSample.executed_counter`, None when the inverter ran no command or the
frame is missing) for the bridge to look up the torque it sent with that counter.
More than ``gap_factor`` periods (3) between two samples is a gap, counted with its length
(``last_gap_s``, ``max_gap_s``).

**Sample time.** The vehicle sampled cycle k at its own period; when its frames reached the
bridge is that time plus a delay that jitters (bus, interface, the bridge's thread: p99 17 ms
here on a loaded machine). The estimators integrate over the stamps' differences, so a
receive-time stamp is a wrong dt in every sample it jitters. Each sample carries how many
vehicle cycles passed since the previous one (:attr:`CanSample.cycles`, from the frames'
alive counters) and :class:`SampleClock` stamps it one period per cycle after the previous
stamp, kept within [receive time - ``stamp_max_lag_s`` (100 ms), receive time]: the stamps
follow the earliest arrivals (the least delayed) and advance by whole periods as the
vehicle's cycles do. The bound is wide because a vehicle that fell behind its schedule and
catches up (the simulated ECU after a stall of its process) sends its late cycles in a burst:
their ages are real and their steps are still one period each; a 10 ms bound squeezed the
stamps of such a burst to the frames' spacing (0.3 ms for 5 ms of physics, the wheel
accelerations the estimators saw 16 times too large). The lag (receive time - stamp) is
counted (``stamp_lag_max_s``, mean): it is what the samples' age grows by against
receive-time stamps.

**Pose.** The GNSS/INS sends its pose of one epoch in two frames (:data:`INS_FRAMES`:
``InsPosition`` x, y, ``InsHeading`` yaw) with the same alive counter, before the sample frames
of its cycle (as the driver input). An epoch is complete when its second frame arrives; one
with ``PoseValid`` 0 (no INS solution) or a signal outside the DBC range is not used (counted
``ins_invalid``). A sample whose cycle brought a complete, valid epoch carries that pose
(:attr:`CanSample.pose_source` 'ins'); any other sample carries the previous sample's pose
dead-reckoned over its vehicle cycles with its own vx, vy and yaw rate ('dead_reckoned': an
INS slower than the control period, a lost INS frame; held when those are not finite). The
pose is stale (:attr:`CanSample.pose_valid` False, counted ``stale_InsPose`` per sample) after
``stale_factor`` INS cycles without an epoch, counted in vehicle cycles: still dead-reckoned
(finite, so no input gate refuses the sample's odometry: the estimators never use the pose),
and marked (the bridge's odometry pose covariance). Before the first epoch there is no pose
(NaN, 'none'). ``pose_from_ins`` False: the INS frames are not used, the pose is dead-reckoned
from the origin and never valid (a car without an INS).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from fourwia_can.codec import (
    COUNTER_MODULO,
    FAULT_BITS,
    INPUT_FRAMES,
    INS_FRAMES,
    SAMPLE_FRAMES,
    STATUS_FRAMES,
    WHEEL_CODES,
    CanCodec,
    CounterCheck,
    Decoded,
    FrameError,
)
from fourwia_model.sample_clock import SampleClock


def _executed(status: dict | None) -> int | None:
    """The counter of the command a status frame says its inverter executed, or None."""
    if status is None or not status['TorqueCmdExecuted'] >= 0.5:
        return None
    counter = status['TorqueCmdCounter']
    return int(counter) if math.isfinite(counter) else None


@dataclass
class MotorReport:
    """What one inverter said last (physical units; NaN before its first good frame)."""

    wheel_speed_radps: float = math.nan
    torque_nm: float = math.nan
    current_a: float = math.nan
    temperature_c: float = math.nan
    faults: tuple = ()          # names of the fault bits set (FAULT_BITS)
    derating: bool = False
    t_s: float = -math.inf      # receive time of that frame


@dataclass
class CanSample:
    """One sensor sample assembled from a cycle of frames (SI; NaN where stale or invalid)."""

    t_s: float
    omega_radps: np.ndarray
    delta_rad: float
    vx_mps: float
    vy_mps: float
    yaw_rate_radps: float
    ax_mps2: float
    ay_mps2: float
    desired_speed_mps: float
    reference_angle_rad: float
    corrective_angle_rad: float
    executed_counter: tuple = (None,) * 4   # per wheel: counter of the command executed
    cycles: int = 1             # vehicle cycles since the previous sample (alive counters)
    missing: tuple = ()         # frames whose signals are stale in this sample
    invalid: tuple = ()         # 'Frame.Signal' outside the DBC range in this sample
    stamp_ns: int | None = None  # its stamp (ns, system clock): on the vehicle cycle
    receive_ns: int | None = None  # newest interface receive time of its frames
    x_m: float = math.nan       # pose in the INS's local frame (see the module doc)
    y_m: float = math.nan
    psi_rad: float = math.nan
    pose_source: str = 'none'   # 'ins' (this cycle's epoch), 'dead_reckoned' or 'none'
    pose_valid: bool = False    # an INS epoch within stale_factor of its cycles

    @property
    def complete(self) -> bool:
        return not self.missing and not self.invalid


@dataclass
class InputSupervisor:
    """Frames in, samples out; counts every refused frame and stale signal by kind.

    :param codec: the DBC codec.
    :param period_s: the control period (the sample frames' cycle), s.
    :param max_delta: largest accepted counter step (max_delta - 1 frames lost).
    :param stale_factor: a slower frame is stale after this many of its cycles.
    :param close_after_s: an open cycle is closed by :meth:`poll` after this long, s.
    :param gap_factor: more periods than this between two samples is a gap (measured on
        the stamps when the frames have receive times: vehicle cycles, not receive jitter).
    :param stamp_max_lag_s: SampleClock's bound, s; None: stamps are the receive times.
    :param pose_from_ins: the pose from the INS frames (else dead-reckoned, never valid).
    """

    codec: CanCodec
    period_s: float = 0.005
    max_delta: int = 3
    stale_factor: float = 2.5
    close_after_s: float | None = None
    gap_factor: float = 3.0
    stamp_max_lag_s: float | None = 0.1
    pose_from_ins: bool = True
    counts: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise ValueError(f'period_s must be > 0, got {self.period_s!r}')
        if self.close_after_s is None:
            self.close_after_s = 0.8 * self.period_s
        self.ids = {self.codec.frame_id(n): n for n in INPUT_FRAMES}
        self.counters = {n: CounterCheck(self.max_delta, resync_after_s=(
            self.max_delta + 0.5) * self.codec.cycle_s(n)) for n in INPUT_FRAMES}
        self.latest: dict[str, tuple[float, dict]] = {}
        self.motors = [MotorReport() for _ in WHEEL_CODES]
        self.open: dict[str, dict] = {}
        self.invalid_open: list[str] = []
        self.open_since = math.inf
        self.last_sample_t = math.nan
        self.last_gap_s = 0.0
        self.max_gap_s = 0.0
        self.samples = 0
        self.frames_ok = 0
        self.cycles_since_driver = 0
        self.open_stamp_ns: int | None = None
        self.clock = None if self.stamp_max_lag_s is None else SampleClock(
            int(round(self.period_s * 1e9)), int(round(self.stamp_max_lag_s * 1e9)))
        self.last_stamp_ns: int | None = None
        self.last_receive_ns: int | None = None
        self.stamp_lag_max_s = 0.0      # receive time - stamp: largest, and summed
        self.stamp_lag_sum_s = 0.0
        self.open_counters: dict[str, int] = {}
        self.last_counters: dict[str, int] = {}
        self.ins_parts: dict[str, tuple[int, float, Decoded]] = {}
        self.ins_epoch: tuple[float, float, float] | None = None   # arrived, not yet used
        self.pose: list[float] | None = None
        self.cycles_since_ins = math.inf
        self.ins_stale_cycles = self.stale_factor * (
            self.codec.cycle_s(INS_FRAMES[0]) / self.period_s)
        self.samples_ins = 0
        self.samples_dead_reckoned = 0

    def count(self, kind: str, n: int = 1) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + n

    # ------------------------------------------------------------ frames
    def on_frame(self, frame_id: int, payload: bytes, t_s: float,
                 stamp_ns: int | None = None) -> list[CanSample]:
        """One received frame at receive time t_s (monotonic, s) and, optionally, the
        interface's receive time ``stamp_ns`` (system clock, ns: the sample's stamp is the
        newest of its frames'); returns the samples it closed (0..2)."""
        name = self.ids.get(frame_id)
        if name is None:
            self.count('unknown_id')
            return []
        try:
            dec = self.codec.decode(frame_id, bytes(payload))
        except FrameError as err:
            self.count(err.kind)
            return []
        accept, kind = self.counters[name].check(dec.counter, t_s)
        if kind is not None:
            self.count(kind)
        if not accept:
            return []
        self.frames_ok += 1
        if dec.bad:
            self.count('out_of_range', len(dec.bad))
        self.latest[name] = (t_s, dec.values)
        if name == 'DriverInput':
            self.cycles_since_driver = 0
        if name in STATUS_FRAMES:
            self._motor(STATUS_FRAMES.index(name), dec.values, t_s)
        if name in INS_FRAMES and self.pose_from_ins:
            self._ins(name, dec, t_s)
        out: list[CanSample] = []
        if name in SAMPLE_FRAMES:
            if name in self.open:          # (b) the next cycle began
                out.append(self._close(t_s))
            if not self.open:
                self.open_since = t_s
            self.open[name] = dec.values
            self.open_counters[name] = dec.counter
            if stamp_ns is not None:
                self.open_stamp_ns = max(self.open_stamp_ns or 0, stamp_ns)
            self.invalid_open += [f'{name}.{s}' for s in dec.bad]
            if len(self.open) == len(SAMPLE_FRAMES):   # (a) complete
                out.append(self._close(t_s))
        return out

    def poll(self, t_s: float) -> list[CanSample]:
        """(c) Close a cycle open for longer than close_after_s."""
        if self.open and t_s - self.open_since > self.close_after_s:
            return [self._close(t_s)]
        return []

    def _ins(self, name: str, dec: Decoded, t_s: float) -> None:
        """An INS frame: the epoch is complete with the other frame of the same counter,
        received within one INS cycle."""
        self.ins_parts[name] = (dec.counter, t_s, dec)
        other = self.ins_parts.get(INS_FRAMES[1 - INS_FRAMES.index(name)])
        if other is None or other[0] != dec.counter or \
                t_s - other[1] > self.codec.cycle_s(name):
            return
        pos = self.ins_parts['InsPosition'][2]
        head = self.ins_parts['InsHeading'][2]
        if pos.values['PoseValid'] < 0.5 or pos.bad or head.bad:
            self.count('ins_invalid')
            return
        self.ins_epoch = (pos.values['PosX'], pos.values['PosY'], head.values['Heading'])

    def _pose(self, sample: CanSample) -> None:
        """The sample's pose: this cycle's INS epoch, else dead-reckoned (module doc)."""
        if self.ins_epoch is not None:
            self.pose = list(self.ins_epoch)
            self.ins_epoch = None
            self.cycles_since_ins = 0
            sample.pose_source = 'ins'
            self.samples_ins += 1
        else:
            self.cycles_since_ins += sample.cycles
            dt = sample.cycles * self.period_s
            if self.pose is None:
                if self.pose_from_ins:
                    return
                self.pose, dt = [0.0, 0.0, 0.0], 0.0   # without the INS: the run's origin
            vx, vy, r = sample.vx_mps, sample.vy_mps, sample.yaw_rate_radps
            if math.isfinite(vx + vy + r):
                x, y, psi = self.pose
                mid = psi + 0.5 * r * dt        # heading at the middle of the interval
                c, sn = math.cos(mid), math.sin(mid)
                self.pose = [x + (vx * c - vy * sn) * dt, y + (vx * sn + vy * c) * dt,
                             psi + r * dt]
            sample.pose_source = 'dead_reckoned'
            self.samples_dead_reckoned += 1
        sample.x_m, sample.y_m, sample.psi_rad = self.pose
        sample.pose_valid = self.pose_from_ins and \
            self.cycles_since_ins <= self.ins_stale_cycles
        if self.pose_from_ins and not sample.pose_valid:
            self.count('stale_InsPose')

    def _motor(self, i: int, v: dict, t_s: float) -> None:
        m = self.motors[i]
        m.wheel_speed_radps = v['WheelSpeed']
        m.torque_nm = v['TorqueActual']
        m.current_a = v['PhaseCurrent']
        m.temperature_c = v['Temperature']
        m.faults = tuple(b for b in FAULT_BITS if v[b] >= 0.5)
        m.derating = v['Derating'] >= 0.5
        m.t_s = t_s

    def _close(self, t_s: float) -> CanSample:
        got = self.open
        missing = tuple(n for n in SAMPLE_FRAMES if n not in got)
        for n in missing:
            self.count(f'stale_{n}')
        nan = math.nan

        def val(frame: str, sig: str) -> float:
            return got[frame][sig] if frame in got else nan

        drv = self.latest.get('DriverInput')
        # Counted in the vehicle's cycles, not in wall time: a sender that runs late is late
        # with every frame, and the sample frames around it are as late.
        drv_fresh = drv is not None and self.cycles_since_driver < self.stale_factor * (
            self.codec.cycle_s('DriverInput') / self.period_s)
        self.cycles_since_driver += 1
        if not drv_fresh:
            self.count('stale_DriverInput')
            missing += ('DriverInput',)
        dv = drv[1] if drv_fresh else {}
        sample = CanSample(
            t_s=t_s,
            omega_radps=np.array([val(n, 'WheelSpeed') for n in STATUS_FRAMES]),
            delta_rad=val('SteeringAngle', 'RoadWheelAngle'),
            vx_mps=val('VehicleSpeed', 'Vx'), vy_mps=val('VehicleSpeed', 'Vy'),
            yaw_rate_radps=val('IMU', 'YawRate'), ax_mps2=val('IMU', 'Ax'),
            ay_mps2=val('IMU', 'Ay'),
            desired_speed_mps=dv.get('DesiredSpeed', nan),
            reference_angle_rad=dv.get('RoadWheelAngle', nan),
            corrective_angle_rad=dv.get('CorrectiveAngle', nan),
            executed_counter=tuple(_executed(got.get(n)) for n in STATUS_FRAMES),
            cycles=self._cycles(t_s),
            missing=missing, invalid=tuple(self.invalid_open), stamp_ns=self.open_stamp_ns,
            receive_ns=self.open_stamp_ns)
        self._pose(sample)
        if sample.receive_ns is not None and self.clock is not None:
            sample.stamp_ns = self.clock.stamp(sample.receive_ns, sample.cycles)
            lag = (sample.receive_ns - sample.stamp_ns) * 1e-9
            self.stamp_lag_max_s = max(self.stamp_lag_max_s, lag)
            self.stamp_lag_sum_s += lag
        if sample.stamp_ns is not None and self.last_stamp_ns is not None:
            interval = (sample.stamp_ns - self.last_stamp_ns) * 1e-9
        elif sample.stamp_ns is None and math.isfinite(self.last_sample_t):
            interval = t_s - self.last_sample_t
        else:
            interval = 0.0
        if sample.stamp_ns is not None:
            self.last_stamp_ns = sample.stamp_ns
            self.last_receive_ns = sample.receive_ns
        if interval:
            if interval > self.gap_factor * self.period_s:
                self.count('gap')
                self.last_gap_s = interval
                self.max_gap_s = max(self.max_gap_s, interval)
        self.last_sample_t = t_s
        self.samples += 1
        self.open = {}
        self.invalid_open = []
        self.open_since = math.inf
        self.open_stamp_ns = None
        self.last_counters = self.open_counters
        self.open_counters = {}
        return sample

    def _cycles(self, t_s: float) -> int:
        """Vehicle cycles since the previous sample. Frames arriving within 12 periods of the
        previous sample's (the 4-bit counters cannot alias): the counter step of a frame in
        both cycles (the vehicle counts every cycle it sends, frames lost on the wire too).
        Beyond, or without a common frame: the interval from the previous sample's stamp (on
        the cycle) to this receive time, in periods (a silent sender counts nothing, and the
        counters wrap). Receive to receive decides, not stamp to receive: a vehicle catching
        up after a stall sends its late cycles in a burst, their stamps up to
        ``stamp_max_lag_s`` behind their receive times, one cycle apart all the same."""
        if not math.isfinite(self.last_sample_t):
            return 1
        if self.open_stamp_ns is not None and self.last_stamp_ns is not None:
            arrivals = (self.open_stamp_ns - (self.last_receive_ns or self.last_stamp_ns)) \
                * 1e-9 / self.period_s
            elapsed = (self.open_stamp_ns - self.last_stamp_ns) * 1e-9 / self.period_s
        else:
            arrivals = elapsed = (t_s - self.last_sample_t) / self.period_s
        if arrivals < 12.0:
            for name, counter in self.open_counters.items():
                before = self.last_counters.get(name)
                if before is not None:
                    return (counter - before) % COUNTER_MODULO or COUNTER_MODULO
        return max(1, round(elapsed))
