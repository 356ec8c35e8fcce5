"""Grids of the diagnosis beyond the paper's accurate model (issue: tire mismatch, two faults,
sensor faults, honest friction), in-process with the default sensor noise.

The full grids (other wheels and severities) are marked slow; scripts/robustness.py prints and
plots every grid.
"""

import pytest

from fourwia_eval import robustness as rb

DELAY_TOLERANCE_S = 0.5


def _fault_wheels(row):
    return sorted(f.split(':')[0] for f in row['faults'].split(';') if f != 'none')


def _check_mismatch(rows):
    """Never a false alarm or a wrong wheel; the fault found within the tolerance of the
    accurate-model run's delay wherever that run found it (where it did not, the fault was
    below what the torques make detectable, eq. 39, and a miss is no error)."""
    bad = []
    for r in rows:
        wheels = _fault_wheels(r)
        ok = set(r['detected']) <= set(wheels) and not r['false_alarms']
        if r['plant_tire'] == 'nominal' or r.get('nominal_detection_s') is not None:
            ok = ok and sorted(r['detected']) == wheels
        if r['plant_tire'] != 'nominal' and r.get('nominal_detection_s') is not None:
            d = r.get('delay_vs_nominal_s')
            ok = ok and d is not None and d <= DELAY_TOLERANCE_S
        if not ok:
            bad.append((r['scenario'], r['faults'], r['plant_tire'], r['detected'],
                        r['false_alarms'], r.get('delay_vs_nominal_s')))
    assert not bad, bad


@pytest.fixture(scope='module')
def paper_mismatch():
    return rb.mismatch_grid()


def test_paper_faults_under_tire_mismatch(paper_mismatch):
    # the paper's three fault cases x B, C, D at 0.8 and 1.2 one at a time and combined
    assert len(paper_mismatch) == 3 * (1 + len(rb.MISMATCHES))
    _check_mismatch(paper_mismatch)


def test_stiffness_factor_follows_the_plant(paper_mismatch):
    # straight line: the stiffness error is seen by the factor, not by mu (where slip is small)
    row = {(r['scenario'], r['plant_tire']): r for r in paper_mismatch}
    assert row[('straight-line', 'B=1.2,C=1.2,D=1.2')]['stiffness_factor'] > 1.4
    assert abs(row[('straight-line', 'nominal')]['stiffness_factor'] - 1.0) < 0.05


@pytest.mark.slow
def test_other_wheels_and_severities_under_tire_mismatch():
    rows = rb.mismatch_grid(mismatches=('B=0.8', 'B=1.2', 'D=1.2', 'B=1.2,C=1.2,D=1.2',
                                        'B=0.8,C=0.8,D=0.8'),
                            wheels=('fl', 'fr', 'rl'), factors=(0.0, 0.5))
    _check_mismatch(rows)


@pytest.mark.parametrize('seed', [0, pytest.param(1, marks=pytest.mark.slow)])
def test_no_false_alarm_on_the_healthy_grid_under_mismatch(seed):
    rows = rb.healthy_grid(seeds=(seed,))
    assert len(rows) == 3 * (1 + len(rb.MISMATCHES))
    alarms = [(r['scenario'], r['plant_tire'], r['false_alarms']) for r in rows
              if r['false_alarms'] or r['detected']]
    assert not alarms, alarms


def test_two_faults_all_pairs():
    rows = rb.two_fault_grid()
    assert len(rows) == 2 * 6 * 2
    bad = [(r['scenario'], r['faults'], r['detected'], r['false_alarms']) for r in rows
           if sorted(r['detected']) != _fault_wheels(r) or r['false_alarms']]
    assert not bad, bad


@pytest.mark.parametrize('wheels', [('rr', 'fl'), pytest.param(('fr', 'rl'),
                                                                marks=pytest.mark.slow)])
def test_sensor_faults_are_not_motor_faults(wheels):
    rows = rb.sensor_fault_grid(scenarios=('straight-line', 'j-turn'), wheels=wheels)
    bad = []
    for r in rows:
        wheel = r['sensor_faults'].split(':')[0]
        # found on that wheel, no motor fault anywhere, and the controller keeps the path (it
        # drives the wheel on its free-rolling speed instead of the faulty reading)
        if r['sensor_found'].keys() != {wheel} or r['false_alarms'] or r['detected'] or \
                r['lateral_error_max_m'] > 0.2:
            bad.append((r['scenario'], r['sensor_faults'], r['sensor_found'],
                        r['false_alarms'], r['lateral_error_max_m']))
    assert not bad, bad


def test_friction_is_reported_observable_only_when_right():
    rows = rb.friction_grid()
    seen = False
    for r in rows:
        for err in r['mu_error_observable_max']:
            if err is not None:
                seen = True
                assert err <= 0.05, (r['scenario'], r['mu'], r['mu_error_observable_max'])
    assert seen                                  # some case does observe mu (the j-turn)
    # the constant-torque case at small slip: a confident number is never given
    for r in rows:
        if r['scenario'] == 'diag-unknown-mu':
            assert max(r['mu_observable_fraction']) == 0.0, r
