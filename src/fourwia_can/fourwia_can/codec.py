"""The vehicle CAN: the DBC (``fourwia.dbc``), frame encode/decode and end-to-end protection.

Pure code (cantools, no rclpy, no python-can): used by the bridge onboard and by the simulated
vehicle ECU on the bench alike, so both sides speak exactly the same frames.

End-to-end protection in the style of AUTOSAR E2E profile 2 (cantools.autosar.end_to_end):
byte 0 is a CRC-8H2F over bytes 1.. plus a data id, the low nibble of byte 1 a 4-bit alive
counter. The data id depends on the frame and the counter (:func:`data_id`), so a frame copied
into another id, or a counter forged without its CRC, fails the check. :class:`CounterCheck`
is the receiver's sequence check (repeated, lost, out of order, resynchronised).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Mapping

import cantools
from cantools.autosar.end_to_end import apply_profile2_crc, check_profile2_crc

DBC_PATH = Path(__file__).resolve().with_name('fourwia.dbc')
WHEEL_CODES = ('FL', 'FR', 'RL', 'RR')          # wheel order fl, fr, rl, rr as fourwia_model
COMMAND_FRAMES = tuple(f'MotorTorqueCmd_{w}' for w in WHEEL_CODES)
STATUS_FRAMES = tuple(f'MotorStatus_{w}' for w in WHEEL_CODES)
SAMPLE_FRAMES = STATUS_FRAMES + ('SteeringAngle', 'IMU', 'VehicleSpeed')
"""The frames of one sensor sample (every control period): a sample is complete with all."""
INS_FRAMES = ('InsPosition', 'InsHeading')
"""The GNSS/INS pose of one epoch: both frames with the same alive counter."""
INPUT_FRAMES = SAMPLE_FRAMES + ('DriverInput',) + INS_FRAMES
"""What the bridge receives (the vehicle ECU sends these, the bridge sends COMMAND_FRAMES)."""
FAULT_BITS = ('FaultOverCurrent', 'FaultOverTemp', 'FaultDcLink')
E2E_SIGNALS = ('CRC', 'Counter')
COUNTER_MODULO = 16


class FrameError(ValueError):
    """A frame refused; ``kind`` names the rule (bad_length, bad_crc, unknown_id,
    out_of_range, non_finite)."""

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f'{kind}: {detail}')
        self.kind = kind
        self.detail = detail


def data_id(frame_id: int, counter: int) -> int:
    """The E2E data id of a frame at a counter value (profile 2 keeps 16 per frame), 0..255."""
    return ((frame_id & 0xFF) + 17 * (counter & 0xF) + (frame_id >> 8)) & 0xFF


def load_database(path: str | Path | None = None) -> cantools.database.can.Database:
    """The DBC (default: the packaged ``fourwia.dbc``)."""
    return cantools.database.load_file(str(path or DBC_PATH), strict=True)


@dataclass(frozen=True)
class Decoded:
    """One decoded frame: values in physical units, ``bad`` the signals outside the DBC range
    (their value is NaN in ``values``)."""

    name: str
    counter: int
    values: dict
    bad: tuple = ()


class CanCodec:
    """Encode and decode the frames of the DBC with E2E protection."""

    def __init__(self, db: cantools.database.can.Database | None = None) -> None:
        self.db = db or load_database()
        self.by_name = {m.name: m for m in self.db.messages}
        self.by_id = {m.frame_id: m for m in self.db.messages}
        self._ranges = {m.name: {s.name: (s.minimum, s.maximum) for s in m.signals
                                 if s.name not in E2E_SIGNALS} for m in self.db.messages}

    def frame_id(self, name: str) -> int:
        return self.by_name[name].frame_id

    def cycle_s(self, name: str) -> float:
        """The frame's cycle time from the DBC (GenMsgCycleTime), s."""
        return self.by_name[name].cycle_time * 1e-3

    def signal_range(self, name: str, signal: str) -> tuple[float, float]:
        return self._ranges[name][signal]

    def encode(self, name: str, values: Mapping[str, float], counter: int) -> bytes:
        """The payload of frame ``name`` with these physical values, counter and CRC.

        :raises FrameError: a value non-finite or outside the DBC range (the caller clips).
        """
        msg = self.by_name[name]
        data = {}
        for sig, (lo, hi) in self._ranges[name].items():
            v = float(values[sig])
            if not math.isfinite(v):
                raise FrameError('non_finite', f'{name}.{sig} = {v}')
            if lo is not None and not lo <= v <= hi:
                raise FrameError('out_of_range', f'{name}.{sig} = {v:g} outside [{lo}, {hi}]')
            data[sig] = v
        data['CRC'] = 0
        data['Counter'] = counter % COUNTER_MODULO
        raw = msg.encode(data, scaling=True, strict=False)   # ranges checked above
        return bytes(apply_profile2_crc(raw, data_id(msg.frame_id, counter)))

    def decode(self, frame_id: int, payload: bytes) -> Decoded:
        """Check and decode one received frame.

        :raises FrameError: unknown id, wrong length, CRC mismatch.
        """
        msg = self.by_id.get(frame_id)
        if msg is None:
            raise FrameError('unknown_id', f'frame id 0x{frame_id:X} is not in the DBC')
        if len(payload) != msg.length:
            raise FrameError('bad_length', f'{msg.name}: {len(payload)} bytes, DBC says '
                             f'{msg.length}')
        counter = payload[1] & 0xF
        if not check_profile2_crc(payload, data_id(frame_id, counter)):
            raise FrameError('bad_crc', f'{msg.name}: CRC 0x{payload[0]:02X} does not match')
        values = msg.decode(payload, decode_choices=False, scaling=True)
        bad = []
        for sig, (lo, hi) in self._ranges[msg.name].items():
            v = float(values[sig])
            if lo is not None and not lo <= v <= hi:
                bad.append(sig)
                v = math.nan
            values[sig] = v
        del values['CRC'], values['Counter']
        return Decoded(msg.name, counter, values, tuple(bad))


class CounterCheck:
    """The receiver's alive-counter check of one frame (AUTOSAR E2E profile 2 style).

    ``check(counter, t_s)`` returns (accept, kind): kind None (next in sequence), 'lost'
    (1..max_delta - 1 frames lost: accepted), 'resync' (first frame, or after a silence longer
    than ``resync_after_s``, or the second of two consecutive frames after a wrong sequence:
    accepted), 'repeated' (same counter as the last accepted: a replay or a stuck sender,
    refused) or 'out_of_order' (a jump beyond max_delta, e.g. an older frame: refused).
    """

    def __init__(self, max_delta: int = 3, resync_after_s: float = 0.02) -> None:
        if not 1 <= max_delta < COUNTER_MODULO - 1:
            raise ValueError(f'max_delta must be in 1..{COUNTER_MODULO - 2}, got {max_delta}')
        self.max_delta = max_delta
        self.resync_after_s = resync_after_s
        self.last: int | None = None
        self.last_t_s = -math.inf
        self.candidate: int | None = None
        self.lost = 0

    def check(self, counter: int, t_s: float) -> tuple[bool, str | None]:
        counter &= 0xF
        if self.last is None or t_s - self.last_t_s > self.resync_after_s:
            return self._accept(counter, t_s, 'resync')
        delta = (counter - self.last) % COUNTER_MODULO
        if delta == 0:
            return False, 'repeated'
        if delta <= self.max_delta:
            self.lost += delta - 1
            return self._accept(counter, t_s, 'lost' if delta > 1 else None)
        if self.candidate is not None and counter == (self.candidate + 1) % COUNTER_MODULO:
            return self._accept(counter, t_s, 'resync')
        self.candidate = counter
        return False, 'out_of_order'

    def _accept(self, counter: int, t_s: float, kind: str | None) -> tuple[bool, str | None]:
        self.last, self.last_t_s, self.candidate = counter, t_s, None
        return True, kind
