"""Pair messages by header stamp (never by arrival order): a tiny exact-time synchronizer.

message_filters is not installable here; this is the part of it the nodes need. Pure Python.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Sequence


class StampSync:
    """Collect named parts per integer-nanosecond stamp; hand out a set once it is complete.

    Sets older than the newest complete one, or beyond ``max_pending`` open sets, are dropped
    and counted in ``dropped`` (they can never complete in order).

    :param parts: the part names that make a complete set, e.g. ('wheel_states', 'odom', 'imu').
    :param max_pending: open (incomplete) stamps kept at most.
    """

    def __init__(self, parts: Sequence[str], max_pending: int = 64) -> None:
        if not parts:
            raise ValueError('StampSync needs at least one part')
        self.parts = tuple(parts)
        self.max_pending = int(max_pending)
        self._open: OrderedDict[int, dict[str, Any]] = OrderedDict()
        self.last_complete_ns: int | None = None
        self.dropped = 0

    def add(self, part: str, t_ns: int, value: Any) -> dict[str, Any] | None:
        """Add one part; return the complete set for ``t_ns`` when this part completed it.

        :raises KeyError: for a part name not in ``parts``.
        """
        if part not in self.parts:
            raise KeyError(f'unknown part {part!r}; expected one of {self.parts}')
        if self.last_complete_ns is not None and t_ns <= self.last_complete_ns:
            self.dropped += 1
            return None
        entry = self._open.get(t_ns)
        if entry is None:
            entry = self._open[t_ns] = {}
            while len(self._open) > self.max_pending:
                self._open.popitem(last=False)
                self.dropped += 1
        entry[part] = value
        if len(entry) < len(self.parts):
            return None
        del self._open[t_ns]
        # Older open sets can no longer complete in order.
        for old in [s for s in self._open if s < t_ns]:
            del self._open[old]
            self.dropped += 1
        self.last_complete_ns = t_ns
        return entry

    def reset(self) -> None:
        """Forget everything (e.g. after the clock jumped back)."""
        self._open.clear()
        self.last_complete_ns = None
