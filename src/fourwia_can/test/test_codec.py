"""The DBC and its E2E codec: round trip of every frame, refusals of corrupted, replayed and
out-of-order frames (each counted by kind), staleness and gaps, on python-can's virtual bus."""

from __future__ import annotations

import math
import os
import time

import can
from fourwia_can.codec import (
    COMMAND_FRAMES,
    INPUT_FRAMES,
    INS_FRAMES,
    SAMPLE_FRAMES,
    CanCodec,
    CounterCheck,
    FrameError,
    data_id,
)
from fourwia_can.command import Authority, CommandEncoder, CommandPath
from fourwia_can.link import BusLink
from fourwia_can.receiver import InputSupervisor
import numpy as np
import pytest

from fourwia_model.sample_clock import SampleClock

CODEC = CanCodec()
RNG = np.random.default_rng(12)


def random_values(name: str, rng=RNG) -> dict:
    msg = CODEC.by_name[name]
    out = {}
    for s in msg.signals:
        if s.name in ('CRC', 'Counter'):
            continue
        out[s.name] = float(rng.uniform(s.minimum, s.maximum))
        if s.length == 1:
            out[s.name] = float(rng.integers(0, 2))
    return out


def test_the_dbc_has_every_frame_with_units_and_cycles():
    names = set(CODEC.by_name)
    assert set(INPUT_FRAMES) | set(COMMAND_FRAMES) == names
    for name in names:
        msg = CODEC.by_name[name]
        assert msg.cycle_time in (5, 10), name
        for s in msg.signals:
            assert s.minimum is not None and s.maximum is not None, (name, s.name)
            if s.name not in ('CRC', 'Counter', 'TorqueCmdCounter') and s.length > 1:
                assert s.unit, (name, s.name)
    assert CODEC.cycle_s('MotorTorqueCmd_RR') == 0.005


@pytest.mark.parametrize('name', sorted(CanCodec().by_name))
def test_round_trip_of_every_frame_within_its_resolution(name):
    msg = CODEC.by_name[name]
    for counter in range(40):
        values = random_values(name)
        payload = CODEC.encode(name, values, counter)
        assert len(payload) == msg.length
        dec = CODEC.decode(msg.frame_id, payload)
        assert dec.name == name and dec.counter == counter % 16 and not dec.bad
        for s in msg.signals:
            if s.name in values:
                assert abs(dec.values[s.name] - values[s.name]) <= s.scale / 2 + 1e-9, s.name


def test_encode_refuses_out_of_range_and_non_finite():
    with pytest.raises(FrameError) as err:
        CODEC.encode('MotorTorqueCmd_FL', {'TorqueCmd': 600.0}, 0)
    assert err.value.kind == 'out_of_range'
    with pytest.raises(FrameError) as err:
        CODEC.encode('MotorTorqueCmd_FL', {'TorqueCmd': math.nan}, 0)
    assert err.value.kind == 'non_finite'


def test_every_single_bit_flip_is_refused_as_bad_crc():
    for name in ('MotorStatus_RR', 'IMU', 'MotorTorqueCmd_FL'):
        payload = CODEC.encode(name, random_values(name), 5)
        fid = CODEC.frame_id(name)
        for bit in range(8 * len(payload)):
            bad = bytearray(payload)
            bad[bit // 8] ^= 1 << (bit % 8)
            with pytest.raises(FrameError) as err:
                CODEC.decode(fid, bytes(bad))
            assert err.value.kind == 'bad_crc', (name, bit)


def test_a_frame_copied_into_another_id_fails_its_crc():
    payload = CODEC.encode('MotorTorqueCmd_FL', {'TorqueCmd': 100.0}, 3)
    with pytest.raises(FrameError) as err:
        CODEC.decode(CODEC.frame_id('MotorTorqueCmd_RR'), payload)
    assert err.value.kind == 'bad_crc'
    assert len({data_id(CODEC.frame_id(n), c) for n in CODEC.by_name for c in range(16)}) > 100


def test_wrong_length_and_unknown_id():
    payload = CODEC.encode('IMU', random_values('IMU'), 0)
    with pytest.raises(FrameError) as err:
        CODEC.decode(CODEC.frame_id('IMU'), payload[:6])
    assert err.value.kind == 'bad_length'
    with pytest.raises(FrameError) as err:
        CODEC.decode(0x7FF, payload)
    assert err.value.kind == 'unknown_id'


def test_counter_check_on_a_grid_of_steps():
    for last in range(16):
        for step in range(16):
            c = CounterCheck(max_delta=3)
            assert c.check(last, 0.0) == (True, 'resync')
            ok, kind = c.check((last + step) % 16, 0.005)
            if step == 0:
                assert (ok, kind) == (False, 'repeated')
            elif step == 1:
                assert (ok, kind) == (True, None)
            elif step <= 3:
                assert (ok, kind) == (True, 'lost') and c.lost == step - 1
            else:
                assert (ok, kind) == (False, 'out_of_order')


def test_counter_resyncs_after_silence_and_after_two_in_sequence():
    c = CounterCheck(max_delta=3, resync_after_s=0.02)
    c.check(0, 0.0)
    assert c.check(9, 0.1) == (True, 'resync')           # after a gap: any counter
    assert c.check(2, 0.105) == (False, 'out_of_order')
    assert c.check(3, 0.11) == (True, 'resync')           # 2, 3: a new sequence


def _pose_values(counter):
    """A valid INS epoch (random_values would make PoseValid 0 half the time)."""
    return {'InsPosition': {'PosX': 0.5 * counter, 'PosY': -0.25 * counter, 'PoseValid': 1.0},
            'InsHeading': {'Heading': math.remainder(0.01 * counter, 2.0 * math.pi)}}


def _cycle(sup, counter, t, skip=(), values=None):
    """One vehicle cycle as can_vehicle sends it: driver input and INS pose first."""
    out = []
    for name in ('DriverInput',) + INS_FRAMES + SAMPLE_FRAMES:
        if name in skip:
            continue
        if values and name in values:
            v = values[name]
        else:
            v = _pose_values(counter)[name] if name in INS_FRAMES else random_values(name)
        out += sup.on_frame(CODEC.frame_id(name), CODEC.encode(name, v, counter), t)
    return out


def test_supervisor_publishes_one_sample_per_complete_cycle():
    sup = InputSupervisor(CODEC, 0.005)
    samples = []
    for k in range(50):
        samples += _cycle(sup, k, 0.005 * k)
    assert len(samples) == 50 and all(s.complete for s in samples)
    assert set(sup.counts) <= {'resync'}   # the first frame of each id


def test_supervisor_refuses_corrupted_replayed_and_out_of_order_and_counts_each():
    sup = InputSupervisor(CODEC, 0.005)
    fid = CODEC.frame_id('IMU')
    frames = [CODEC.encode('IMU', random_values('IMU'), k) for k in range(6)]
    for k in range(4):
        _cycle(sup, k, 0.005 * k, values={'IMU': CODEC.decode(fid, frames[k]).values})
    before = sup.frames_ok
    corrupted = bytearray(frames[4])
    corrupted[3] ^= 0x10
    assert sup.on_frame(fid, bytes(corrupted), 0.0201) == []
    assert sup.on_frame(fid, frames[3], 0.0202) == []          # replayed
    assert sup.on_frame(fid, frames[1], 0.0203) == []          # out of order (older)
    assert sup.counts['bad_crc'] == 1
    assert sup.counts['repeated'] == 1
    assert sup.counts['out_of_order'] == 1
    assert sup.frames_ok == before
    sup.on_frame(fid, frames[4], 0.0204)                       # the genuine next one
    assert sup.frames_ok == before + 1


def test_a_missing_frame_makes_its_signals_nan_and_is_counted_stale():
    sup = InputSupervisor(CODEC, 0.005)
    for k in range(3):
        _cycle(sup, k, 0.005 * k)
    out = _cycle(sup, 3, 0.015, skip=('MotorStatus_RL',))
    out += _cycle(sup, 4, 0.020)                      # (b) closes the incomplete cycle
    assert len(out) == 2
    s = out[0]
    assert s.missing == ('MotorStatus_RL',)
    assert math.isnan(s.omega_radps[2]) and np.all(np.isfinite(s.omega_radps[[0, 1, 3]]))
    assert sup.counts['stale_MotorStatus_RL'] == 1
    assert out[1].complete


def test_out_of_range_signal_is_nan_and_counted():
    sup = InputSupervisor(CODEC, 0.005)
    msg = CODEC.by_name['VehicleSpeed']
    raw = bytearray(msg.encode({'CRC': 0, 'Counter': 0, 'Vx': 0.0, 'Vy': 0.0}))
    raw[2:4] = (32000).to_bytes(2, 'little')           # 64 m/s: outside [-60, 60]
    from cantools.autosar.end_to_end import apply_profile2_crc
    raw = bytes(apply_profile2_crc(bytes(raw), data_id(msg.frame_id, 0)))
    sup.on_frame(msg.frame_id, raw, 0.0)
    assert sup.counts['out_of_range'] == 1
    assert math.isnan(sup.latest['VehicleSpeed'][1]['Vx'])


def test_a_gap_is_counted_with_its_length_and_poll_closes_the_last_cycle():
    sup = InputSupervisor(CODEC, 0.005)
    out = []
    for k in range(5):
        out += _cycle(sup, k, 0.005 * k, skip=('IMU',) if k == 4 else ())
    assert len(out) == 4
    out += sup.poll(0.0205)
    assert len(out) == 4
    out += sup.poll(0.030)                              # open > 0.8 period: closed
    assert len(out) == 5 and out[-1].missing == ('IMU',)
    for k in range(25, 28):                            # 0.1 s later
        out += _cycle(sup, k, 0.005 * k)
    assert sup.counts['gap'] == 1
    assert sup.last_gap_s == pytest.approx(0.125 - 0.030)


def test_command_path_timeout_ramps_to_zero_and_authority_alarm_holds_then_ramps():
    path = CommandPath(0.0, 300.0, command_timeout_s=0.05, ramp_nm_per_s=2000.0, hold_s=0.05)
    assert path.tick(0.0, alarm=False) is None          # never commanded: send nothing
    np.testing.assert_allclose(path.command([100, 400, -5, 50], 1.0), [100, 300, 0, 50])
    assert path.tick(1.04, alarm=False) is None
    np.testing.assert_allclose(path.tick(1.06, False), [80, 280, 0, 30], atol=1e-9)
    np.testing.assert_allclose(path.tick(1.30, False), [0, 0, 0, 0])
    path.command([100, 100, 100, 100], 2.0)
    np.testing.assert_allclose(path.tick(2.001, True), [100] * 4)   # hold
    np.testing.assert_allclose(path.tick(2.061, True), [80] * 4)    # 0.01 s into the ramp
    assert path.safe_reason == 'authority alarm'


def test_authority_alarm_on_a_second_publisher_and_clear():
    a = Authority('/controller_node', clear_s=1.0)
    a.update(['/controller_node'], 0.0)
    assert a.accept(1, 0.0)
    assert not a.accept(2, 0.1) and a.alarm and a.alarms == 1     # matched count first
    a.update(['/controller_node', '/rogue'], 0.2)
    assert a.others == ('/rogue',) and not a.accept(1, 0.3)
    a.update(['/controller_node'], 0.4)
    assert not a.accept(1, 0.9)
    a.update(['/controller_node'], 1.5)
    assert a.accept(1, 1.5) and not a.alarm and a.refused == 3
    a.update(['/impostor'], 2.0)                                  # one publisher, wrong name
    assert not a.accept(1, 2.0)
    a.update(['/controller_node', '/controller_node'], 5.0)       # two of the same name
    assert a.alarm


def test_command_encoder_frames_decode_with_rolling_counters():
    enc = CommandEncoder(CODEC)
    checks = [CounterCheck() for _ in range(4)]
    for k in range(40):
        frames = enc.frames([10.0 * k, -1.0, 999.0, 0.04])
        for i, (fid, payload) in enumerate(frames):
            dec = CODEC.decode(fid, payload)
            assert checks[i].check(dec.counter, 0.005 * k)[0]
            assert dec.values['TorqueCmd'] == pytest.approx(
                [min(10.0 * k, 500), -1.0, 500.0, 0.0][i], abs=0.05)


def test_status_frames_name_the_executed_command_and_the_encoder_knows_its_torque():
    """What was applied on CAN: the inverter echoes the counter of the command it executed; the
    bridge's encoder gives the torque it sent with that counter (quantised as the inverter
    decodes it), NaN for no command, an unknown counter or one too old to be executed."""
    enc = CommandEncoder(CODEC)
    for k in range(3):
        enc.frames([10.0 * k + 0.04, 20.0, 30.0, 40.0], t_s=1.0 + 0.005 * k)
    # the third frame of each wheel went out with counter 2 at 1.01 s: 20.04 N m -> 20.0
    assert enc.sent_torque(0, 2, 1.02) == pytest.approx(20.0, abs=1e-9)
    assert enc.sent_torque(0, 0, 1.02) == pytest.approx(0.0, abs=1e-9)
    assert enc.sent_torque(3, 1, 1.02) == pytest.approx(40.0, abs=1e-9)
    assert math.isnan(enc.sent_torque(0, 2, 1.2))       # too old to be what ran
    assert math.isnan(enc.sent_torque(0, 7, 1.02))      # never sent
    assert math.isnan(enc.sent_torque(0, None, 1.02))   # the inverter ran no command
    # 16 frames later counter 2 comes round again: a status frame that came before that send
    # still names the earlier frame, one that came after names the new one
    for k in range(3, 19):
        enc.frames([99.0] * 4, t_s=1.0 + 0.005 * k)
    assert enc.sent_torque(0, 2, 1.05) == pytest.approx(20.0, abs=1e-9)
    assert enc.sent_torque(0, 2, 1.095) == pytest.approx(99.0, abs=1e-9)
    sup = InputSupervisor(CODEC, 0.005)
    status = {n: {**random_values(n), 'TorqueCmdCounter': 2.0, 'TorqueCmdExecuted': 1.0}
              for n in SAMPLE_FRAMES if n.startswith('MotorStatus')}
    status['MotorStatus_RR']['TorqueCmdExecuted'] = 0.0
    samples = []
    for k in range(3):
        samples += _cycle(sup, k, 0.005 * k, values=status)
    assert samples[-1].executed_counter == (2, 2, 2, None)
    samples = _cycle(sup, 3, 0.015, skip=('MotorStatus_FR',), values=status) + sup.poll(0.03)
    assert samples[-1].executed_counter == (2, None, 2, None)


def test_samples_count_the_vehicle_cycles_between_them_lost_and_wrapped_too():
    sup = InputSupervisor(CODEC, 0.005)
    got = []
    for k in list(range(5)) + [7, 8] + [30, 31]:     # 2 cycles lost, then 22 (a wrap)
        got += _cycle(sup, k, 0.005 * k)
    assert [s.cycles for s in got] == [1, 1, 1, 1, 1, 3, 1, 22, 1]


def test_a_silent_sender_gap_is_measured_on_the_cycle_stamps_not_on_a_late_arrival():
    """The vehicle silent for 20 cycles (its counters stop), the last cycle before it received
    9 ms late: the gap between the stamps is the silence (21 periods), where the receive times
    alone said 96 ms."""
    sup = InputSupervisor(CODEC, 0.005)
    got = []
    t0 = 10**12
    for k in range(12):
        late = 9_000_000 if k == 9 else 300_000
        counter = k if k < 10 else k      # frozen during the silence: 9 then 10
        cycle_t_ns = t0 + 5_000_000 * (k if k < 10 else k + 20) + late
        for name in ('DriverInput',) + SAMPLE_FRAMES:
            got += sup.on_frame(CODEC.frame_id(name), CODEC.encode(
                name, random_values(name), counter), cycle_t_ns * 1e-9, cycle_t_ns)
    stamps = [s.stamp_ns for s in got]
    assert [s.cycles for s in got][-2:] == [21, 1]
    assert sup.counts.get('gap') == 1
    assert sup.max_gap_s == pytest.approx(0.105, abs=1e-6)
    assert (got[-2].receive_ns - got[-3].receive_ns) * 1e-9 == pytest.approx(0.0963, abs=1e-6)
    assert np.all(np.diff(stamps)[:8] == 5_000_000)


def test_sample_clock_advances_one_period_per_cycle_within_the_receive_time():
    """Receive times jitter by a delay >= 0; the stamps follow the least delayed arrivals and
    advance by whole periods, so their differences are the vehicle's, not the jitter."""
    period, rng = 5_000_000, np.random.default_rng(3)
    clock = SampleClock(period, 15_000_000)
    true_ns = 10**12 + period * np.arange(400)
    delay = 200_000 + rng.exponential(1_500_000, 400)
    delay[100] += 25_000_000                          # one spike beyond max_lag
    received = [int(t + d) for t, d in zip(true_ns, delay)]
    stamps = [clock.stamp(r) for r in received]
    # never after the receive time, unless that is before the previous stamp (after a spike)
    assert all(s <= max(r, p + 1) for s, r, p in zip(stamps[1:], received[1:], stamps))
    steps = np.diff(stamps)
    assert np.all(steps > 0)
    exact = np.mean(np.abs(steps - period) < 1000)    # within 1 us of the period
    raw = np.mean(np.abs(np.diff(true_ns + delay) - period) < 1000)
    print(f'stamp steps within 1 us of the period: cycle clock {exact:.2f}, receive time '
          f'{raw:.2f}')
    assert exact > 0.9 and raw < 0.1
    # lost cycles: the stamp moves by as many periods
    later = int(true_ns[-1] + 3 * period + 300_000)
    assert clock.stamp(later, cycles=3) == stamps[-1] + 3 * period


def _start_and_wait_up(link: BusLink) -> None:
    link.start()
    deadline = time.monotonic() + 5
    while not link.up and time.monotonic() < deadline:
        time.sleep(0.01)


def test_bus_link_over_the_virtual_bus_filters_own_frames():
    got = []
    channel = f'fourwia-test-{time.monotonic_ns()}'
    a = BusLink(lambda: can.Bus(interface='virtual', channel=channel),
                lambda fid, data, t, stamp: got.append(('a', fid, data)), own_ids=[0x100])
    b = can.Bus(interface='virtual', channel=channel)
    _start_and_wait_up(a)
    try:
        payload = CODEC.encode('IMU', random_values('IMU'), 0)
        b.send(can.Message(arbitration_id=0x130, data=payload, is_extended_id=False))
        b.send(can.Message(arbitration_id=0x100, data=b'\0' * 4, is_extended_id=False))
        assert a.send(0x101, b'\1\2\3\4')
        rx = b.recv(timeout=2.0)
        assert rx is not None and rx.arbitration_id == 0x101
        deadline = time.monotonic() + 5
        while len(got) < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.1)
        assert got == [('a', 0x130, payload)] and a.counts.get('own_frame') == 1
    finally:
        a.stop()
        b.shutdown()


class _FlakyBus:
    def __init__(self, fail_recv: int) -> None:
        self.fail_recv = fail_recv

    def recv(self, timeout=None):
        if self.fail_recv > 0:
            self.fail_recv -= 1
            raise can.CanOperationError('bus-off')
        time.sleep(0.01)
        return None

    def send(self, msg, timeout=None):
        raise can.CanOperationError('tx failed')

    def shutdown(self):
        pass


def test_bus_link_reconnects_with_back_off_after_faults():
    opened = []

    def open_bus():
        opened.append(time.monotonic())
        if len(opened) == 2:
            raise OSError('interface down')
        return _FlakyBus(fail_recv=1 if len(opened) == 1 else 0)

    link = BusLink(open_bus, lambda *a: None, backoff_min_s=0.05, backoff_max_s=0.2)
    link.start()
    try:
        deadline = time.monotonic() + 5
        while len(opened) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(opened) >= 3 and link.up
        assert link.counts['bus_exception'] == 1 and link.counts['open_failed'] == 1
        assert opened[2] - opened[1] >= 0.04                  # waited the back-off
        assert not link.send(0x100, b'\0' * 4) and link.counts['send_error'] == 1
    finally:
        link.stop()
    assert link.reconnects >= 1


def test_driver_input_goes_stale_after_missing_its_cycles_not_wall_time():
    sup = InputSupervisor(CODEC, 0.005)
    out = []
    for k in range(12):
        skip = ('DriverInput',) if k % 2 or k > 2 else ()
        out += _cycle(sup, k, 1.0 * k, skip=skip)   # one cycle per second: late, not stale
    fresh = ['DriverInput' not in s.missing for s in out]
    # stale after missing 2.5 of its own 5 ms cycles, counted in sample cycles
    assert fresh[:5] == [True] * 5 and not any(fresh[5:])
    assert math.isnan(out[-1].desired_speed_mps) and not math.isnan(out[3].desired_speed_mps)


def test_inverter_fault_bits_and_derating_reach_the_motor_report():
    sup = InputSupervisor(CODEC, 0.005)
    values = {n: random_values(n) for n in SAMPLE_FRAMES}
    for n in ('MotorStatus_FL', 'MotorStatus_RR'):
        values[n].update(FaultOverCurrent=0, FaultOverTemp=0, FaultDcLink=0, Derating=0)
    values['MotorStatus_FL'].update(Derating=1)
    values['MotorStatus_RR'].update(FaultOverTemp=1, FaultDcLink=1, Temperature=160.0)
    _cycle(sup, 0, 0.0, values=values)
    fl, rr = sup.motors[0], sup.motors[3]
    assert fl.derating and fl.faults == ()
    assert rr.faults == ('FaultOverTemp', 'FaultDcLink') and not rr.derating
    assert rr.temperature_c == pytest.approx(160.0, abs=0.5)


def _burst_stamps(max_lag_s):
    """A vehicle that keeps its 5 ms schedule (catch-up) stalls for 40 ms and then sends its
    eight late cycles in one burst, 0.3 ms apart: the stamps of the bridge's samples."""
    sup = InputSupervisor(CODEC, 0.005, stamp_max_lag_s=max_lag_s)
    got = []
    t0, period = 10**12, 5_000_000
    sent = [t0 + period * k + 300_000 for k in range(6)]              # on time
    sent += [sent[-1] + 40_000_000 + 300_000 * j for j in range(8)]   # cycles 6..13: burst
    sent += [t0 + period * k + 300_000 for k in range(14, 20)]        # on time again
    for k, t_ns in enumerate(sent):
        for name in ('DriverInput',) + SAMPLE_FRAMES:
            got += sup.on_frame(CODEC.frame_id(name), CODEC.encode(name, random_values(name), k),
                                t_ns * 1e-9, t_ns)
    return got


def test_a_catch_up_burst_is_stamped_one_period_per_cycle_within_the_max_lag():
    """The stamps' steps are the vehicle's periods through the burst (the estimators integrate
    over them), and its samples' cycles are counted from the counters although their stamps
    lag their receive times; with a 10 ms bound the burst's stamps were squeezed to 0.3 ms."""
    got = _burst_stamps(0.1)
    assert [s.cycles for s in got] == [1] * len(got)
    assert np.all(np.diff([s.stamp_ns for s in got]) == 5_000_000)
    lag = [(s.receive_ns - s.stamp_ns) * 1e-9 for s in got]
    assert max(lag) == pytest.approx(0.035, abs=1e-6)     # the first of the burst: its true age
    squeezed = np.diff([s.stamp_ns for s in _burst_stamps(0.01)]) * 1e-6
    assert min(squeezed) < 0.5 and max(squeezed) > 25.0


def test_bus_link_polled_takes_every_frame_the_interface_holds_in_the_callers_thread():
    got = []
    channel = f'fourwia-poll-{time.monotonic_ns()}'
    opened = []

    def open_bus():
        opened.append(time.monotonic())
        if len(opened) == 1:
            raise OSError('interface down')
        return can.Bus(interface='virtual', channel=channel)
    link = BusLink(open_bus, lambda fid, data, t, stamp: got.append(fid), own_ids=[0x100],
                   backoff_min_s=0.05)
    b = can.Bus(interface='virtual', channel=channel)
    try:
        assert link.poll() == 0 and not link.up and link.counts['open_failed'] == 1
        assert link.poll() == 0 and len(opened) == 1          # back-off: no attempt yet
        time.sleep(0.06)
        assert link.poll() == 0 and link.up                   # reopened, nothing there yet
        for k in range(20):
            b.send(can.Message(arbitration_id=0x101 if k % 5 else 0x100, data=bytes([k]),
                               is_extended_id=False))
        assert link.poll() == 20                              # all of them, at once
        assert got == [0x101] * 16 and link.counts['own_frame'] == 4
        assert link.poll() == 0 and link._thread is None
    finally:
        link.stop()
        b.shutdown()


def test_bus_link_thread_calls_on_idle_only_when_no_frame_came_for_idle_s():
    channel = f'fourwia-idle-{time.monotonic_ns()}'
    events = []
    link = BusLink(lambda: can.Bus(interface='virtual', channel=channel),
                   lambda fid, data, t, stamp: events.append('frame'),
                   on_idle=lambda: events.append('idle'), idle_s=0.2)
    b = can.Bus(interface='virtual', channel=channel)
    _start_and_wait_up(link)
    try:
        time.sleep(0.3)
        events.clear()
        for _ in range(10):                   # a frame every 10 ms: never idle for 0.2 s
            b.send(can.Message(arbitration_id=0x130, data=bytes(8), is_extended_id=False))
            time.sleep(0.01)
        busy = list(events)
        time.sleep(0.3)
        assert busy.count('frame') == 10 and 'idle' not in busy[1:-1], busy
        assert 'idle' in events[len(busy):]
    finally:
        link.stop()
        b.shutdown()


def test_bus_link_polled_over_udp_multicast_takes_frames_behind_filtered_ones():
    """python-can's software receive filter makes recv(timeout=0) return None for a frame it
    dropped (here the link's own frames echoed back, and an id outside the filter): poll goes
    on while the socket holds more, so no command frame is left behind them."""
    from fourwia_can.link import bus_factory
    port = 47000 + os.getpid() % 1000
    got = []
    link = BusLink(bus_factory('udp_multicast', '239.74.163.2', 500000, [0x100, 0x101], port),
                   lambda fid, data, t, stamp: got.append((fid, stamp)))
    try:
        link.poll()
        if not link.up:
            pytest.skip(f'no udp_multicast here: {link.counts}')
        other = can.Bus(interface='udp_multicast', channel='239.74.163.2', port=port)
    except (OSError, can.CanError) as err:
        link.stop()
        pytest.skip(f'no udp_multicast here: {err}')
    try:
        for k in range(30):
            link.send(0x110, bytes(8))                       # echoed back, filtered out
            other.send(can.Message(arbitration_id=0x100 + k % 2, data=bytes(4),
                                   is_extended_id=False))
            other.send(can.Message(arbitration_id=0x130, data=bytes(4), is_extended_id=False))
        time.sleep(0.1)
        before = time.time()
        taken = link.poll()
        assert taken == 30 and len(got) == 30, (taken, len(got), got[:4], link.counts)
        late = [(fid, stamp * 1e-9) for fid, stamp in got if not 0 < stamp * 1e-9 <= before]
        assert not late, (before, late[:4])                  # kernel receive times
    finally:
        link.stop()
        other.shutdown()


# ---------------------------------------------------------------- the GNSS/INS pose

def _motion(vx=10.0, vy=0.0, r=0.0):
    return {'VehicleSpeed': {'Vx': vx, 'Vy': vy}, 'IMU': {'YawRate': r, 'Ax': 0.0, 'Ay': 0.0}}


def test_ins_frames_round_trip_at_their_resolution_and_wrap_range():
    """Position 1 mm over +-8 km, heading 1e-4 rad over +-pi; beyond the range refused to
    encode (the ECU clips or sends PoseValid 0), a raw value beyond it decoded as NaN."""
    assert CODEC.cycle_s('InsPosition') == CODEC.cycle_s('InsHeading') == 0.005
    for x, y, psi in ((7999.9994, -7999.9996, math.pi), (0.0004, -0.0006, -math.pi),
                      (1234.5678, 0.0, 1e-4)):
        p = CODEC.decode(CODEC.frame_id('InsPosition'), CODEC.encode(
            'InsPosition', {'PosX': x, 'PosY': y, 'PoseValid': 1.0}, 5))
        h = CODEC.decode(CODEC.frame_id('InsHeading'), CODEC.encode(
            'InsHeading', {'Heading': psi}, 5))
        assert abs(p.values['PosX'] - x) <= 5e-4 + 1e-9 and abs(p.values['PosY'] - y) <= 5e-4 \
            + 1e-9 and abs(h.values['Heading'] - psi) <= 5e-5 + 1e-9
        assert p.values['PoseValid'] == 1.0 and not p.bad and not h.bad
    with pytest.raises(FrameError) as err:
        CODEC.encode('InsPosition', {'PosX': 8000.5, 'PosY': 0.0, 'PoseValid': 1.0}, 0)
    assert err.value.kind == 'out_of_range'
    msg = CODEC.by_name['InsPosition']
    raw = bytearray(msg.encode({'CRC': 0, 'Counter': 0, 'PoseValid': 1, 'PosX': 0.0,
                                'PosY': 0.0}))
    raw[2:5] = (8_100_000).to_bytes(3, 'little')         # 8100 m: outside [-8000, 8000]
    from cantools.autosar.end_to_end import apply_profile2_crc
    raw = bytes(apply_profile2_crc(bytes(raw), data_id(msg.frame_id, 0)))
    dec = CODEC.decode(msg.frame_id, raw)
    assert dec.bad == ('PosX',) and math.isnan(dec.values['PosX'])


def test_samples_carry_the_ins_pose_of_their_cycle():
    sup = InputSupervisor(CODEC, 0.005)
    out = []
    for k in range(5):
        out += _cycle(sup, k, 0.005 * k, values=_motion())
    assert [s.pose_source for s in out] == ['ins'] * 5 and all(s.pose_valid for s in out)
    assert (out[-1].x_m, out[-1].y_m) == pytest.approx((2.0, -1.0), abs=1e-9)
    assert out[-1].psi_rad == pytest.approx(0.04, abs=1e-9)
    assert sup.samples_ins == 5 and 'stale_InsPose' not in sup.counts


def test_ins_refuses_corrupted_replayed_and_out_of_order_frames_and_counts_each():
    """A refused INS frame completes no epoch: the sample is dead-reckoned, not given the
    replayed (older) pose or a corrupted one."""
    sup = InputSupervisor(CODEC, 0.005)
    fid = CODEC.frame_id('InsPosition')
    for k in range(4):
        _cycle(sup, k, 0.005 * k, values=_motion())
    cases = {'bad_crc': None, 'repeated': 3, 'out_of_order': 1}
    for k, (kind, replay) in enumerate(cases.items(), start=4):
        if replay is None:
            bad = bytearray(CODEC.encode('InsPosition', {'PosX': 99.0, 'PosY': 99.0,
                                                         'PoseValid': 1.0}, k))
            bad[4] ^= 0x01
        else:
            bad = CODEC.encode('InsPosition', _pose_values(replay)['InsPosition'], replay)
        sup.on_frame(fid, bytes(bad), 0.005 * k - 1e-4)
        out = _cycle(sup, k, 0.005 * k, skip=('InsPosition',), values=_motion())
        assert sup.counts[kind] == 1, (kind, sup.counts)
        s = out[-1]
        assert s.pose_source == 'dead_reckoned', kind
        assert s.pose_valid == (k < 6), kind          # stale after 2.5 INS cycles
        # 10 m/s straight on from the last good epoch (counter 3: x 1.5 m), 5 ms a cycle
        assert s.x_m == pytest.approx(1.5 + 0.05 * (k - 3), abs=2e-3), kind
    out = _cycle(sup, 7, 0.035, values=_motion())
    assert out[-1].pose_source == 'ins' and out[-1].x_m == pytest.approx(3.5)


def test_position_and_heading_of_different_epochs_or_an_invalid_solution_make_no_pose():
    sup = InputSupervisor(CODEC, 0.005)
    for k in range(3):
        _cycle(sup, k, 0.005 * k, values=_motion())
    # heading of epoch 3 lost, position of epoch 3 with heading of epoch 4 never pair up
    out = _cycle(sup, 3, 0.015, skip=('InsHeading',), values=_motion())
    assert out[-1].pose_source == 'dead_reckoned'
    no_fix = {**_motion(), 'InsPosition': {'PosX': 0.0, 'PosY': 0.0, 'PoseValid': 0.0}}
    out = _cycle(sup, 4, 0.020, values=no_fix)          # the INS says: no solution
    assert out[-1].pose_source == 'dead_reckoned' and sup.counts['ins_invalid'] == 1
    assert out[-1].x_m == pytest.approx(1.0 + 0.1, abs=2e-3)   # not the (0, 0) it sent
    out = _cycle(sup, 5, 0.025, values=_motion())
    assert out[-1].pose_source == 'ins'


def test_a_stale_ins_pose_is_dead_reckoned_then_marked_invalid_and_counted():
    """No INS frame from cycle 10 on: the pose is dead-reckoned on the samples' speeds and yaw
    rate (a quarter circle at 10 m/s, 1 rad/s), valid for 2.5 INS cycles, then marked not valid
    and counted every sample; the first epoch after the outage is the pose again."""
    sup = InputSupervisor(CODEC, 0.005)
    out = []
    for k in range(10):
        out += _cycle(sup, k, 0.005 * k, values=_motion())
    x0, y0, psi0 = out[-1].x_m, out[-1].y_m, out[-1].psi_rad
    turn = _motion(vx=10.0, r=1.0)
    n = 314                                                  # 1.57 s: a quarter turn
    dr = []
    for k in range(10, 10 + n):
        dr += _cycle(sup, k, 0.005 * k, skip=INS_FRAMES, values=turn)
    assert len(dr) == n and all(s.pose_source == 'dead_reckoned' for s in dr)
    assert [s.pose_valid for s in dr[:3]] == [True, True, False]      # 2.5 INS cycles
    assert sup.counts['stale_InsPose'] == n - 2
    assert all(np.isfinite([s.x_m, s.y_m, s.psi_rad]).all() for s in dr)
    # radius 10 m about (x0, y0 + 10) from heading psi0 = 0.09 (YawRate quantised 2e-4)
    end = dr[-1]
    assert end.psi_rad == pytest.approx(psi0 + n * 0.005, abs=1e-6)
    assert end.x_m == pytest.approx(x0 + 10 * (math.sin(psi0 + 1.57) - math.sin(psi0)),
                                    abs=1e-3)
    assert end.y_m == pytest.approx(y0 - 10 * (math.cos(psi0 + 1.57) - math.cos(psi0)),
                                    abs=1e-3)
    back = _cycle(sup, 10 + n, 0.005 * (10 + n), values=turn)
    assert back[-1].pose_source == 'ins' and back[-1].pose_valid
    assert back[-1].x_m == pytest.approx(0.5 * (10 + n), abs=1e-9)


def test_without_the_ins_the_pose_is_dead_reckoned_from_the_origin_never_valid():
    sup = InputSupervisor(CODEC, 0.005, pose_from_ins=False)
    out = []
    for k in range(4):
        out += _cycle(sup, k, 0.005 * k, values=_motion())
    assert [s.pose_source for s in out] == ['dead_reckoned'] * 4
    assert not any(s.pose_valid for s in out) and 'stale_InsPose' not in sup.counts
    assert out[0].x_m == 0.0 and out[-1].x_m == pytest.approx(0.15, abs=1e-3)
