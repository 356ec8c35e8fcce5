import math

import pytest

from fourwia_plant.scenarios import SCENARIO_NAMES, list_scenarios, load_scenario

KMH = 1 / 3.6


def test_all_six_load():
    assert set(list_scenarios()) == set(SCENARIO_NAMES)
    for name in SCENARIO_NAMES:
        sc = load_scenario(name)
        assert sc.name == name and sc.duration_s > 0.0


def test_unknown_name_lists_known():
    with pytest.raises(ValueError, match='straight-line'):
        load_scenario('moon-landing')


@pytest.mark.parametrize('name, mu, v0_kmh, fault', [
    ('diag-known-mu', 0.8, 40, 'rl:0.6@3'), ('diag-unknown-mu', 0.4, 15, 'rl:0.6@3'),
    ('diag-model-error', 0.8, 50, 'rl:0.6@3'), ('j-turn', 0.8, 25, 'rr:0.3@2.3'),
    ('lane-change', 0.5, 80, 'rr:0@2.3'), ('straight-line', 0.8, 90, 'rr:0@2')])
def test_paper_values(name, mu, v0_kmh, fault):
    sc = load_scenario(name)
    assert sc.mu == mu
    assert sc.v0_mps == pytest.approx(v0_kmh * KMH, rel=1e-4)
    assert sc.faults.to_string() == fault


def test_diag_details():
    assert load_scenario('diag-known-mu').known_mu is True
    assert load_scenario('diag-unknown-mu').known_mu is False
    for name in ('diag-known-mu', 'diag-unknown-mu', 'diag-model-error'):
        assert load_scenario(name).constant_torque_nm == 90.0
    me = load_scenario('diag-model-error')
    assert me.k0_override == 30.0 and me.tire_force_disturbance is not None
    assert load_scenario('j-turn').constant_torque_nm is None


def test_profiles():
    jt = load_scenario('j-turn')
    assert jt.desired_speed(0.0) == pytest.approx(25 * KMH, rel=1e-4)
    assert jt.desired_speed(10.0) == pytest.approx(44 * KMH, rel=1e-4)
    assert jt.desired_accel(5.0) == pytest.approx(19 * KMH / 10, rel=1e-3)
    assert jt.steering(0.5) == 0.0 and jt.steering(5.0) == pytest.approx(math.radians(3), rel=1e-3)
    lc = load_scenario('lane-change')
    assert lc.steering(1.0) == 0.0 and lc.steering(2.25) > 0.0 and lc.steering(3.75) < 0.0
    assert lc.steering(4.6) == 0.0
    sl = load_scenario('straight-line')
    assert sl.desired_speed(10.0) == pytest.approx(103 * KMH, rel=1e-4)
    assert sl.driver['tau1_s'] == 0.02 and sl.driver['tau2_s'] == 0.02


def test_bad_file(tmp_path):
    p = tmp_path / 'x.yaml'
    p.write_text('/**:\n  ros__parameters:\n    scenario:\n      name: x\n      mu: 0.5\n'
                 '      v0_mps: 1.0\n      duration_s: -1.0\n')
    with pytest.raises(ValueError):
        load_scenario(str(p))
