"""fourwia_ros.timing: periods, stalls and GC pauses as the nodes report them."""

from __future__ import annotations

import gc

import pytest

from fourwia_ros.diagnostics import timing_values
from fourwia_ros.timing import GcWatch, PeriodWatch, gc_watch, nan_to_none, settle_gc


def test_period_watch_keeps_the_worst_period_and_counts_stalls():
    w = PeriodWatch(0.005)
    for t in (0.0, 0.005, 0.010, 0.030, 0.035, 0.0501):   # a 20 ms gap, then a 15.1 ms one
        w.tick(t)
    v = w.values()
    assert v['ticks'] == 6 and v['stalls'] == 2          # both above 3 x 5 ms
    assert v['period_worst_s'] == pytest.approx(0.020) and v['period_worst_at_tick'] == 4
    w.pause()                                             # e.g. the run ended: not a stall
    w.tick(10.0)
    assert w.values()['stalls'] == 2
    w.age(0.012)
    w.age(0.004)
    assert w.values()['input_age_worst_s'] == pytest.approx(0.012)


def test_period_watch_refuses_a_bad_period():
    with pytest.raises(ValueError):
        PeriodWatch(0.0)
    with pytest.raises(ValueError):
        PeriodWatch(0.005, stall_factor=1.0)


def test_gc_watch_times_collections_and_settle_freezes_the_heap():
    w = GcWatch()
    try:
        junk = [[i] for i in range(1000)]
        gc.collect()
        v = w.values()
        assert v['gc_full_collections'] >= 1 and v['gc_pause_max_s'] > 0.0
        del junk
        settle_gc(threshold0=12_345)
        assert gc.get_freeze_count() > 0 and gc.get_threshold()[0] == 12_345
        w.reset()
        assert w.values()['gc_collections'] == 0
    finally:
        gc.callbacks.remove(w._callback)
        gc.unfreeze()
        gc.set_threshold(700, *gc.get_threshold()[1:])


def test_diagnostics_carry_the_period_and_gc_figures():
    values = timing_values(PeriodWatch(0.002).values())
    for key in ('period_worst_s', 'stalls', 'missed_deadlines', 'commands_late',
                'input_age_worst_s', 'gc_collections', 'gc_pause_max_s'):
        assert key in values
    assert gc_watch() is gc_watch()
    assert nan_to_none({'a': float('nan'), 'b': 1.0}) == {'a': None, 'b': 1.0}
