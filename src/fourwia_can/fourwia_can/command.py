"""The bridge's command side: who may command the motors, and what is sent when nobody does.

Pure code (no rclpy, no python-can).

* :class:`Authority`: the one expected publisher of ``wheel_torque_cmd``. rclpy here gives no
  publisher id with a message, so a message cannot be told apart by its sender: while a second
  publisher is on the topic the alarm is up and no command is forwarded at all, not even the
  expected one's; one publisher of another name is refused too.
* :class:`CommandPath`: the torques of the four command frames. A good command is clipped to
  the motor range and sent at once. Without one for ``command_timeout_s``, or while the
  authority alarm is up, the bridge itself sends the safe command (fourwia_model.actuators
  .SafeRamp): the last good torques held (for ``hold_s`` after an alarm; the timeout is the
  hold otherwise), then ramped to zero at ``ramp_nm_per_s``, then zero.
* :class:`CommandEncoder`: torques -> the four E2E-protected frames with their counters; it
  remembers, per wheel and counter, the torque each frame carried (as the inverter decodes it,
  quantised) and when it was sent, so that a status frame naming the counter of the command its
  inverter executed tells the bridge what was applied (:meth:`CommandEncoder.sent_torque`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
from typing import Iterable

import numpy as np

from fourwia_can.codec import COMMAND_FRAMES, CanCodec
from fourwia_model.actuators import SAFE_HOLD_S, SAFE_RAMP_NM_PER_S, SafeRamp


@dataclass
class Authority:
    """Command authority over ``wheel_torque_cmd``.

    Two views of who publishes: the ROS graph (node names, :meth:`update`, polled) and the
    subscription's matched writers (DDS, :meth:`accept`, checked with every message: a writer
    is matched before any of its data can arrive, so the first message of a second publisher
    already sees two). The alarm is raised when the graph shows a publisher other than
    ``expected`` or two of it, or more than one writer is matched; it clears once both views
    have shown the one expected publisher for ``clear_s``.

    :param expected: fully qualified node name of the one publisher allowed.
    :param clear_s: quiet time before the alarm clears, s.
    """

    expected: str = '/controller_node'
    clear_s: float = 1.0
    others: tuple = ()
    alarm: bool = False
    alarms: int = 0
    refused: int = 0
    _graph_clean: bool = True
    _matched_clean: bool = True
    _clean_since: float = -math.inf

    def update(self, publishers: Iterable[str], t_s: float) -> bool:
        """The node names publishing on the topic now (one entry per publisher); returns True
        when this raised the alarm."""
        pubs = list(publishers)
        self.others = tuple(sorted(n for n in pubs if n != self.expected))
        self._graph_clean = not self.others and pubs.count(self.expected) <= 1
        return self._judge(t_s)

    def matched(self, matched: int, t_s: float) -> bool:
        """The subscription has ``matched`` writers now; returns True when this raised the
        alarm."""
        self._matched_clean = matched <= 1
        return self._judge(t_s)

    def accept(self, matched: int, t_s: float) -> bool:
        """A message arrived while ``matched`` writers were matched: may it be forwarded?
        (refusals counted)"""
        self.matched(matched, t_s)
        if self.alarm:
            self.refused += 1
            return False
        return True

    def _judge(self, t_s: float) -> bool:
        if not (self._graph_clean and self._matched_clean):
            raised = not self.alarm
            if raised:
                self.alarms += 1
            self.alarm = True
            self._clean_since = math.inf
            return raised
        if self.alarm:
            if self._clean_since == math.inf:
                self._clean_since = t_s
            if t_s - self._clean_since >= self.clear_s:
                self.alarm = False
        return False


@dataclass
class CommandPath:
    """What the command frames carry (N m per wheel, fl fr rl rr).

    :param t_min_nm: lower motor torque limit, N m (k0 u_min).
    :param t_max_nm: upper motor torque limit, N m (k0 u_max).
    :param command_timeout_s: no good command for this long: the safe command, s.
    :param ramp_nm_per_s: safe ramp rate, N m/s.
    :param hold_s: after an authority alarm, hold the last good command this long, s.
    """

    t_min_nm: float
    t_max_nm: float
    command_timeout_s: float = 0.05
    ramp_nm_per_s: float = SAFE_RAMP_NM_PER_S
    hold_s: float = SAFE_HOLD_S
    last_good: np.ndarray = field(default_factory=lambda: np.zeros(4))
    last_good_t: float = -math.inf
    safe_since: float = math.inf
    safe_reason: str = ''
    safe_entries: int = 0

    def __post_init__(self) -> None:
        if not self.t_min_nm < self.t_max_nm:
            raise ValueError(f'torque range [{self.t_min_nm}, {self.t_max_nm}] is empty')
        if not self.command_timeout_s > 0:
            raise ValueError(f'command_timeout_s must be > 0, got {self.command_timeout_s}')
        self._timeout_ramp = SafeRamp(self.ramp_nm_per_s, self.command_timeout_s)
        self._alarm_ramp = SafeRamp(self.ramp_nm_per_s, self.hold_s)

    @property
    def safe(self) -> bool:
        return self.safe_since != math.inf

    def command(self, torque_nm, t_s: float) -> np.ndarray:
        """A good command from the controller at t_s: the torques to send (clipped)."""
        torque = np.clip(np.asarray(torque_nm, dtype=float), self.t_min_nm, self.t_max_nm)
        if torque.shape != (4,) or not np.all(np.isfinite(torque)):
            raise ValueError(f'command must be 4 finite torques, got {torque_nm!r}')
        self.last_good = torque
        self.last_good_t = t_s
        self.safe_since = math.inf
        self.safe_reason = ''
        return torque

    def tick(self, t_s: float, alarm: bool) -> np.ndarray | None:
        """Periodic check: the safe torques to send now, or None while commands are good (or
        before the first command ever: then nothing is sent and the vehicle's own timeout
        holds)."""
        if self.last_good_t == -math.inf and not alarm:
            return None
        timed_out = t_s - self.last_good_t > self.command_timeout_s
        if not (alarm or timed_out):
            return None
        if not self.safe:
            self.safe_since = t_s
            self.safe_entries += 1
            self.safe_reason = 'authority alarm' if alarm else 'no command'
        if self.safe_reason == 'authority alarm':
            return self._alarm_ramp.torque_after(self.last_good, t_s - self.safe_since)
        return self._timeout_ramp.torque_after(self.last_good, t_s - self.last_good_t)


class CommandEncoder:
    """Four torques -> the four E2E-protected command frames (each its own counter).

    :param max_age_s: a counter named by a status frame is looked up among the frames sent
        within this long before that frame came (s; the same clock for both: the system
        clock of the interface's receive times): an older frame cannot be what the inverter
        executed (its own timeout, 0.05 s from its receive, plus its step and the ways there
        and back). The newest frame with the counter sent before the status frame came is
        taken: a frame sent later cannot have been executed, and 16 frames after the one
        executed the counter repeats (80 ms at one frame per 5 ms cycle).
    """

    HISTORY = 48
    """Frames remembered per wheel (time, counter, torque)."""

    def __init__(self, codec: CanCodec, max_age_s: float = 0.1) -> None:
        self.codec = codec
        self.ids = [codec.frame_id(n) for n in COMMAND_FRAMES]
        self.counters = [0] * 4
        self.ranges = [codec.signal_range(n, 'TorqueCmd') for n in COMMAND_FRAMES]
        self.max_age_s = max_age_s
        # per wheel, newest last: (send time s, counter, torque as the inverter decodes it N m)
        self.sent: list[deque] = [deque(maxlen=self.HISTORY) for _ in COMMAND_FRAMES]

    def frames(self, torque_nm, t_s: float = -math.inf) -> list[tuple[int, bytes]]:
        """The four frames for these torques (N m), remembered as sent at t_s (s)."""
        out = []
        for i, name in enumerate(COMMAND_FRAMES):
            lo, hi = self.ranges[i]
            value = min(max(float(torque_nm[i]), lo), hi)
            counter = self.counters[i]
            payload = self.codec.encode(name, {'TorqueCmd': value}, counter)
            out.append((self.ids[i], payload))
            executed = self.codec.decode(self.ids[i], payload).values['TorqueCmd']
            self.sent[i].append((t_s, counter, executed))
            self.counters[i] = (counter + 1) % 16
        return out

    def sent_torque(self, wheel: int, counter: int | None, t_s: float) -> float:
        """The torque (N m) of the newest frame sent to ``wheel`` with ``counter`` before t_s
        (s, the clock of :meth:`frames`: when the status frame naming it came), NaN when
        unknown: no counter (the inverter ran no command), or none within max_age_s."""
        if counter is None:
            return math.nan
        for sent_s, sent_counter, torque in reversed(self.sent[wheel]):
            if sent_s > t_s:
                continue
            if t_s - sent_s > self.max_age_s:
                break
            if sent_counter == counter:
                return torque
        return math.nan
