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


ISSUE15_KEYS = (
    'floor_split_200hz_p99_ms', 'floor_composed_500hz_p99_ms', 'floor_composed_1000hz_p99_ms',
    'realtime_200hz_split_p99_ms', 'realtime_200hz_split_missed_fraction',
    'realtime_200hz_split_loaded_missed_fraction', 'realtime_500hz_composed_p99_ms',
    'realtime_500hz_composed_missed_fraction', 'realtime_1000hz_composed_p99_ms',
    'realtime_1000hz_composed_missed_fraction', 'lockstep_realtime_factor_200hz_composed',
    'cpu_us_per_step_graph', 'cpu_us_per_step_floor', 'realtime_200hz_split_worst_age_ms',
    'realtime_200hz_split_loaded_worst_age_ms', 'realtime_500hz_composed_rate_fraction',
    'realtime_1000hz_composed_rate_fraction', 'floor_composed_1000hz_missed_fraction',
    'floor_composed_1000hz_rate_fraction')


def test_issue15_keys_are_all_there_without_any_part():
    keys = bench.headline({})
    for key in ISSUE15_KEYS:
        assert key in keys, key
        assert math.isnan(keys[key]), key


def test_issue15_keys_come_from_their_runs():
    from benchmarks import realtime

    def run(p99, missed, rate, cpu, age):
        return {'latency_ms': {'p99': p99}, 'missed_fraction': missed, 'rate_fraction': rate,
                'cpu_us_per_step_nodes': cpu, 'worst_age_ms': age}

    fig = {'graph': {'200hz_split': run(3.0, 0.01, 0.99, 2000.0, 8.0),
                     '200hz_split_loaded': run(4.0, 0.02, 0.98, 2100.0, 15.0),
                     '1000hz_composed': run(5.0, 0.5, 0.6, 900.0, 30.0)},
           'floor': {'200hz_split': run(2.0, 0.0, 1.0, 1000.0, math.nan),
                     '1000hz_composed': run(1.5, 0.1, 0.9, 500.0, math.nan)}}
    keys = realtime.headline(fig)
    assert keys['realtime_200hz_split_p99_ms'] == 3.0
    assert keys['realtime_200hz_latency_p99_ms'] == 3.0         # the earlier key, same run
    assert keys['realtime_200hz_split_loaded_missed_fraction'] == 0.02
    assert keys['realtime_200hz_split_loaded_worst_age_ms'] == 15.0
    assert keys['floor_split_200hz_p99_ms'] == 2.0
    assert keys['floor_composed_1000hz_rate_fraction'] == 0.9
    assert keys['realtime_1000hz_composed_rate_fraction'] == 0.6
    assert keys['cpu_us_per_step_graph'] == 2000.0 and keys['cpu_us_per_step_floor'] == 1000.0
    assert math.isnan(keys['realtime_500hz_composed_p99_ms'])   # that run did not happen


def test_rate_fraction_counts_samples_per_wall_second():
    # 11 samples over 20 ms at a nominal 1 ms: the plant ran at half its rate
    samples = [(k * 2 * MS, k * 2 * MS + 1000) for k in range(11)]
    fig = latency_figures(samples, [], 1e-3)
    assert fig['rate_fraction'] == pytest.approx(0.5)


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
