"""scripts/bench.py: the headline keys stay, and the latency / missed-deadline definitions hold.

No benchmark runs here (they take minutes): the figure functions get synthetic stamps, and the
front's headline is built from no parts at all (every key present, nan).
"""

from __future__ import annotations

import math
from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'scripts'))

import bench  # noqa: E402
from benchmarks.common import pct  # noqa: E402
from benchmarks.graph import latency_figures, turnaround_figures  # noqa: E402

MS = 1_000_000  # ns


def test_headline_keys_are_all_there_without_any_part():
    keys = bench.headline({})
    for key in ('inprocess_realtime_factor', 'lockstep_realtime_factor_200hz',
                'realtime_1000hz_latency_p99_ms', 'realtime_1000hz_missed_fraction',
                'pingpong_rtt_p99_ms', 'allocation_us_p50', 'diagnosis_update_us_p50',
                'controller_update_us_p50', 'graph_ready_s_median',
                'realtime_1000hz_latency_p99_over_pingpong_p99'):
        assert key in keys
        assert math.isnan(keys[key])


def test_latency_and_missed_deadlines():
    # 5 samples 1 ms apart; commands: on time, late (after the next stamp), none, on time
    samples = [(k * MS, k * MS + 100_000) for k in range(5)]
    commands = [(0, 500_000), (1 * MS, 2 * MS + 1), (3 * MS, 3 * MS + 200_000),
                (3 * MS, 3 * MS + 900_000)]      # a duplicate: the first receipt counts
    fig = latency_figures(samples, commands, 1e-3)
    assert fig['samples'] == 5 and fig['commands'] == 3
    assert fig['missed'] == 2 and fig['missed_no_command'] == 1     # stamp 1 late, 2 none
    assert fig['missed_fraction'] == pytest.approx(2 / 4)
    assert fig['latency_ms']['max'] == pytest.approx(1.000001)
    assert fig['latency_ms']['p50'] == pytest.approx(0.5)
    assert fig['sample_period_ms']['p50'] == pytest.approx(1.0)


def test_turnaround_splits_the_step():
    samples = [(k, k * 10 * MS) for k in range(3)]
    commands = [(k, k * 10 * MS + 4 * MS) for k in range(3)]
    fig = turnaround_figures(samples, commands)
    assert fig['sample_to_command_ms']['p50'] == pytest.approx(4.0)
    assert fig['command_to_next_sample_ms']['p50'] == pytest.approx(6.0)
    assert fig['step_ms']['mean'] == pytest.approx(10.0)
    assert fig['share_of_time_in_steps_over_5ms'] == pytest.approx(1.0)


def test_percentile_interpolates():
    assert pct([1.0, 2.0, 3.0, 4.0], 50) == pytest.approx(2.5)
    assert math.isnan(pct([], 99))
