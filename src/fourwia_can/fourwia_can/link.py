"""The CAN bus connection of a node: python-can, a receive thread, reconnection with back-off.

No rclpy: the node hands in ``on_frame(frame_id, payload, t_s, stamp_ns)`` (monotonic time of
the take, and the interface's receive time on the system clock) and calls :meth:`BusLink.send`
from its own thread. Two ways to receive:

* a receive thread (:meth:`BusLink.start`): ``on_frame`` is called on it as frames come, and
  ``on_idle`` (optional) whenever no frame has come for ``idle_s``: only then has every frame
  the interface received been taken (the can_bridge_node publishes a sample as soon as its
  cycle is complete, and closes an incomplete one on idle);
* polled (:meth:`BusLink.poll`, no thread): the caller takes every frame the interface holds,
  in its own thread (the simulated vehicle ECU, at each step: a receive thread that the
  step's own work starves of the CPU or the GIL would leave command frames, received in time,
  untaken at the step, and the inverters would time out on frames that were there).

Bus faults and their answers (counted in ``counts``):

* an error frame [``bus_error``]: counted; with the bus-off class bit set [``bus_off``] the bus
  is closed and reopened;
* an exception from receive or send (interface down, bus-off reported by the driver)
  [``bus_exception`` / ``send_error``]: the bus is closed and reopened;
* opening fails [``open_failed``]: retried with a back-off doubling from ``backoff_min_s`` to
  ``backoff_max_s``; frames sent while the bus is down are dropped [``send_dropped``] (the
  receiving side's counters and timeouts then answer for them);
* frames the node sent itself coming back (python-can's udp_multicast echoes them)
  [``own_frame``]: dropped; with receive filters they never reach the node anyway.
"""

from __future__ import annotations

import math
import select
import threading
import time
from typing import Any, Callable, Iterable

import can

CAN_ERR_BUSOFF = 0x40     # linux/can/error.h: error class 'bus off' in an error frame's id


def bus_factory(interface: str, channel: str, bitrate: int = 500000,
                receive_ids: Iterable[int] = (), port: int = 0) -> Callable[[], Any]:
    """A function opening the bus with these settings (hardware filters where the interface
    has them, python-can's software filter otherwise)."""
    filters = [{'can_id': i, 'can_mask': 0x7FF, 'extended': False} for i in receive_ids]

    def open_bus() -> Any:
        kwargs: dict[str, Any] = {'interface': interface, 'channel': channel,
                                  'can_filters': filters or None}
        if interface == 'udp_multicast':
            if port:
                kwargs['port'] = port
        elif interface not in ('virtual',):
            kwargs['bitrate'] = bitrate
        return can.Bus(**kwargs)
    return open_bus


class BusLink:
    """One bus, its receive thread and reconnection (see the module doc)."""

    def __init__(self, open_bus: Callable[[], Any],
                 on_frame: Callable[[int, bytes, float, int], None],
                 own_ids: Iterable[int] = (), backoff_min_s: float = 0.1,
                 backoff_max_s: float = 5.0, log: Callable[[str], None] | None = None,
                 on_idle: Callable[[], None] | None = None, idle_s: float = 0.1) -> None:
        self.open_bus = open_bus
        self.on_frame = on_frame
        self.on_idle = on_idle
        self.idle_s = idle_s
        self.own_ids = frozenset(own_ids)
        self.backoff_min_s = backoff_min_s
        self.backoff_max_s = backoff_max_s
        self.log = log or (lambda text: None)
        self.counts: dict[str, int] = {}
        self.bus: Any = None
        self.connected_once = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._backoff = backoff_min_s
        self._next_open = -math.inf          # polled: no open attempt before this (monotonic)
        self.reconnects = 0

    def count(self, kind: str) -> None:
        with self._lock:
            self.counts[kind] = self.counts.get(kind, 0) + 1

    @property
    def up(self) -> bool:
        return self.bus is not None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name='can-rx', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close()

    def _open(self) -> bool:
        """One attempt to open the bus; after a failure the next attempt waits the back-off
        (:attr:`_next_open`)."""
        try:
            bus = self.open_bus()
        except (can.CanError, OSError, ValueError) as err:
            self.count('open_failed')
            self.log(f'CAN bus open failed ({err}); retrying in {self._backoff:.2f} s')
            self._next_open = time.monotonic() + self._backoff
            self._backoff = min(self._backoff * 2.0, self.backoff_max_s)
            return False
        with self._lock:
            self.bus = bus
        if self.connected_once:
            self.reconnects += 1
            self.log('CAN bus reopened')
        self.connected_once = True
        self._backoff = self.backoff_min_s
        return True

    def _close(self) -> None:
        with self._lock:
            bus, self.bus = self.bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except (can.CanError, OSError):
                pass

    def _fail(self, kind: str, err: Exception | str) -> None:
        self.count(kind)
        self.log(f'CAN bus fault ({kind}: {err}): closing and reopening')
        self._close()

    def _run(self) -> None:
        while not self._stop.is_set():
            if self.bus is None:
                if self.on_idle is not None:
                    self.on_idle()
                wait = self._next_open - time.monotonic()
                if wait > 0:
                    self._stop.wait(min(wait, self.idle_s))
                else:
                    self._open()
                continue
            if not self._receive(self.idle_s) and self.on_idle is not None:
                self.on_idle()

    def poll(self, max_frames: int = 10000) -> int:
        """Polled use: take every frame the interface holds now, in the caller's thread
        (``on_frame`` for each); open or reopen the bus first when it is down and the back-off
        has passed. Returns the frames taken (error and own frames included)."""
        if self.bus is None:
            if time.monotonic() < self._next_open or not self._open():
                return 0
        taken = 0
        while taken < max_frames:
            if self._receive(0.0):
                taken += 1
            elif not self._readable():
                break      # nothing left (python-can returns None for a frame its software
                #            receive filter dropped, too: the socket says whether more wait)
        return taken

    def _readable(self) -> bool:
        """A frame waits in the interface (its file descriptor is readable); False when the
        interface has none to ask."""
        bus = self.bus
        try:
            fd = bus.fileno() if bus is not None else -1
        except (NotImplementedError, AttributeError, OSError, ValueError):
            return False
        if fd is None or fd < 0:
            return False
        try:
            return bool(select.select([fd], [], [], 0.0)[0])
        except (OSError, ValueError):
            return False

    def _receive(self, timeout: float) -> bool:
        """Receive at most one frame within timeout (s) and answer it; False when none came
        (or the bus failed)."""
        bus = self.bus
        if bus is None:
            return False
        try:
            msg = bus.recv(timeout=timeout)
        except (can.CanError, OSError, ValueError) as err:
            self._fail('bus_exception', err)
            return False
        if msg is None:
            return False
        if msg.is_error_frame:
            self.count('bus_error')
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self._fail('bus_off', 'error frame with the bus-off class')
            return True
        if msg.arbitration_id in self.own_ids:
            self.count('own_frame')
            return True
        # the interface's receive time (kernel timestamp on socketcan and udp_multicast),
        # system clock: the bridge stamps samples with it, so that a receive thread that
        # ran late does not make the data look younger than it is
        stamp = msg.timestamp if msg.timestamp > 1e9 else time.time()
        self.on_frame(msg.arbitration_id, bytes(msg.data), time.monotonic(),
                      int(stamp * 1e9))
        return True

    def send(self, frame_id: int, payload: bytes) -> bool:
        """Send one frame; False (counted) when the bus is down or the send failed."""
        bus = self.bus
        if bus is None:
            self.count('send_dropped')
            return False
        try:
            bus.send(can.Message(arbitration_id=frame_id, data=payload, is_extended_id=False),
                     timeout=0.01)
        except (can.CanError, OSError, ValueError) as err:
            self._fail('send_error', err)
            return False
        return True
