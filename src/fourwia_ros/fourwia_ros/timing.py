"""Deadline accounting of a node: period per sample, stalls, missed deadlines, late commands,
and the garbage collector's pauses. Pure Python (no rclpy): the nodes feed it their wall times
and report its figures on ``/diagnostics`` (:func:`fourwia_ros.diagnostics.timing_values`) and
in the timing line they print at exit (:data:`TIMING_MARKER`).

Terms (one control period T = 1 / rate_hz):

* *period*: wall time between two consecutive events of the node's loop (the plant's sample
  ticks, the diagnosis' and the controller's complete samples); the worst one is kept;
* *stall*: a period longer than ``stall_factor`` x T (default 3: more than two periods without
  the loop running);
* *missed deadline*: the answer of sample k was not there before sample k+1 (the plant counts
  it when it publishes k+1 without a command for k; the controller when its answer leaves more
  than T after the sample's stamp);
* *late command*: a command that arrived after the sample following the one it answers (the
  plant) or that a sample had to wait for (the diagnosis).
"""

from __future__ import annotations

import gc
import math
import time
from typing import Any

TIMING_MARKER = 'FOURWIA_TIMING'
"""Prefix of the stdout line (JSON) in which each node reports its deadline figures at exit."""

STALL_FACTOR = 3.0


class PeriodWatch:
    """Periods of one loop: worst, count above ``stall_factor`` x the nominal period.

    :param period_s: nominal period T, s.
    :param stall_factor: a period above stall_factor x T counts as a stall.
    """

    def __init__(self, period_s: float, stall_factor: float = STALL_FACTOR) -> None:
        if not period_s > 0.0 or not stall_factor > 1.0:
            raise ValueError(f'period_s {period_s} must be > 0 and stall_factor {stall_factor} '
                             '> 1')
        self.period_s = float(period_s)
        self.stall_s = stall_factor * self.period_s
        self.last_s: float | None = None
        self.ticks = 0
        self.stalls = 0
        self.worst_s = 0.0
        self.worst_at_tick = 0
        self.missed = 0
        self.late = 0
        self.worst_age_s = 0.0

    def tick(self, now_s: float) -> float:
        """One event of the loop at wall time now_s; return the period since the last (0 for
        the first)."""
        self.ticks += 1
        last, self.last_s = self.last_s, now_s
        if last is None:
            return 0.0
        period = now_s - last
        if period > self.worst_s:
            self.worst_s, self.worst_at_tick = period, self.ticks
        if period > self.stall_s:
            self.stalls += 1
        return period

    def age(self, age_s: float) -> None:
        """The age of an input when it was used (the worst is kept)."""
        if age_s > self.worst_age_s:
            self.worst_age_s = age_s

    def pause(self) -> None:
        """The loop stops on purpose (run finished, waiting to start): the next tick starts a
        new count, so the pause is not taken for a stall."""
        self.last_s = None

    def values(self) -> dict[str, Any]:
        """Figures as /diagnostics key-values and the exit report."""
        return {'period_nominal_s': self.period_s, 'period_worst_s': self.worst_s,
                'period_worst_at_tick': self.worst_at_tick, 'stalls': self.stalls,
                'ticks': self.ticks, 'missed_deadlines': self.missed,
                'commands_late': self.late, 'input_age_worst_s': self.worst_age_s}


class GcWatch:
    """The garbage collector's pauses in this process (``gc.callbacks``): count and longest per
    generation. Installed once per process (:func:`gc_watch`)."""

    def __init__(self) -> None:
        self.count = [0, 0, 0]
        self.max_s = [0.0, 0.0, 0.0]
        self.total_s = 0.0
        self.frozen = 0          # objects moved to the permanent generation by settle_gc
        self._t0 = 0.0
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict) -> None:
        if phase == 'start':
            self._t0 = time.perf_counter()
            return
        gen = int(info.get('generation', 0))
        took = time.perf_counter() - self._t0
        self.count[gen] += 1
        self.total_s += took
        if took > self.max_s[gen]:
            self.max_s[gen] = took

    def reset(self) -> None:
        """Forget what was counted so far (set-up): the figures are the loop's."""
        self.count = [0, 0, 0]
        self.max_s = [0.0, 0.0, 0.0]
        self.total_s = 0.0

    def values(self) -> dict[str, Any]:
        return {'gc_collections': sum(self.count), 'gc_full_collections': self.count[2],
                'gc_pause_max_s': max(self.max_s), 'gc_pause_total_s': self.total_s,
                'gc_frozen_objects': self.frozen}


_GC_WATCH: GcWatch | None = None


def gc_watch() -> GcWatch:
    """The process's GcWatch (created on the first call)."""
    global _GC_WATCH
    if _GC_WATCH is None:
        _GC_WATCH = GcWatch()
    return _GC_WATCH


def settle_gc(threshold0: int = 10_000) -> None:
    """After set-up, before the loop: collect once, then move every object that survived
    (modules, messages types, the models) to the permanent generation (``gc.freeze``), and
    raise the young generation's threshold. A full collection then scans only what the loop
    made since, not the whole process (measured: tens of ms per full collection of a node's
    heap on this machine, i.e. several control periods; see scripts/bench.py)."""
    gc.collect()
    gc.freeze()
    _, t1, t2 = gc.get_threshold()
    gc.set_threshold(max(threshold0, 1), t1, t2)
    if _GC_WATCH is not None:
        _GC_WATCH.reset()
        # counted once here: gc.get_freeze_count() walks the permanent generation (measured
        # 5.6 ms per call in a composed graph: not for a 1 Hz status in the loop)
        _GC_WATCH.frozen = gc.get_freeze_count()


def nan_to_none(values: dict[str, Any]) -> dict[str, Any]:
    """For a JSON line: non-finite floats as None."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in values.items()}
