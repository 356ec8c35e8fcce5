"""Pair messages by header stamp (never by arrival order): a tiny exact-time synchronizer.

message_filters is not installable here; this is the part of it the nodes need. Pure Python.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Sequence


def _same(a: Any, b: Any) -> bool:
    """Equal values; NaN equal to NaN (a bad part is often bad by holding NaN)."""
    return a is b or a == b or repr(a) == repr(b)


class StampSync:
    """Collect named parts per integer-nanosecond stamp; hand out a set once it is complete.

    Sets older than the newest complete one, or beyond ``max_pending`` open sets, are dropped
    and counted in ``dropped`` (they can never complete in order).

    A part may be added as invalid (``valid=False``: it failed its checks). Within a stamp a
    valid part is never replaced (a later duplicate or a bad copy of it is ignored and counted
    in ``duplicates``); an invalid one is replaced by a valid one. A set completes when every
    part is valid, or when every part is there and each invalid one has come twice, equal
    (``==``) both times (the sender re-sent the same bad sample: it will not get better); it
    is then handed out with
    the invalid parts named in ``invalid_parts``, so that the sample is answered. A single bad
    copy arriving before the good part therefore never spoils a sample.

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
        self.duplicates = 0
        self.invalid_parts: tuple[str, ...] = ()
        self._invalid: dict[int, dict[str, int]] = {}   # stamp -> invalid part -> times seen

    def add(self, part: str, t_ns: int, value: Any, valid: bool = True) -> dict[str, Any] | None:
        """Add one part; return the complete set for ``t_ns`` when this part completed it.

        :param valid: False for a part that failed its checks (see the class docstring).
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
                old, _ = self._open.popitem(last=False)
                self._invalid.pop(old, None)
                self.dropped += 1
        bad = self._invalid.get(t_ns)
        if part in entry:
            if bad is not None and part in bad:
                if valid:
                    del bad[part]          # a valid part replaces an invalid one
                elif _same(value, entry[part]):
                    bad[part] += 1         # the same bad part again: re-sent
                else:
                    self.duplicates += 1
                    return None
            else:
                self.duplicates += 1
                return None
        elif not valid:
            bad = self._invalid.setdefault(t_ns, {})
            bad[part] = 1
        if valid or part not in entry:
            entry[part] = value
        if len(entry) < len(self.parts) or (bad and min(bad.values()) < 2):
            return None
        del self._open[t_ns]
        bad = self._invalid.pop(t_ns, None)
        self.invalid_parts = tuple(sorted(bad)) if bad else ()
        # Older open sets can no longer complete in order.
        for old in [s for s in self._open if s < t_ns]:
            del self._open[old]
            self._invalid.pop(old, None)
            self.dropped += 1
        self.last_complete_ns = t_ns
        return entry

    def reset(self) -> None:
        """Forget everything (e.g. after the clock jumped back)."""
        self._open.clear()
        self._invalid.clear()
        self.invalid_parts = ()
        self.last_complete_ns = None
