"""No-false-alarm and detection grids (issue 4), plant core + default sensor noise."""

import math

import pytest

from fourwia_eval.runner import detection_grid, no_false_alarm_grid


@pytest.fixture(scope='module')
def healthy_rows():
    return no_false_alarm_grid()


@pytest.fixture(scope='module')
def fault_rows():
    return detection_grid()


def test_no_false_alarm_over_friction_speed_and_torque(healthy_rows):
    assert len(healthy_rows) == 36
    assert {r['mu'] for r in healthy_rows} == {0.3, 0.5, 0.8, 1.0}
    assert {r['v_kmh'] for r in healthy_rows} == {15.0, 50.0, 100.0}
    alarms = [r for r in healthy_rows if r['false_alarm']]
    assert alarms == []
    # the grid is not vacuous: most runs were excited long enough to decide
    assert sum(r['excited_share'] > 0.5 for r in healthy_rows) >= 30


def test_faults_above_the_eq39_bound_are_all_detected_and_isolated(fault_rows):
    assert len(fault_rows) == 32
    assert not any(r['early_alarm'] for r in fault_rows)
    guaranteed = [r for r in fault_rows if r['guaranteed']]
    assert len(guaranteed) >= 16
    assert all(r['detected'] and r['isolated_ok'] for r in guaranteed)
    assert max(r['delay_s'] for r in guaranteed) < 0.5


def test_every_detection_isolates_the_right_wheel(fault_rows):
    detected = [r for r in fault_rows if r['detected']]
    assert all(r['isolated_ok'] for r in detected)
    assert all(r['delay_s'] > 0.0 for r in detected)
    # x0.3 and x0 faults are caught everywhere, x0.6 too
    big = [r for r in fault_rows if r['factor'] <= 0.6]
    assert all(r['detected'] for r in big)
    assert not any(math.isnan(r['delay_s']) for r in big)
