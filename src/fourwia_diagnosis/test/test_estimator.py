"""Unit tests of the diagnoser core: discretisation, config, mu_bar, validation, decision rules.

The observer and the friction law are exercised on the synthetic four-treadmill bench of
wheel_model.py (no vehicle model), so each behaviour is checked in isolation.
"""

import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
from wheel_model import SimilarityTire, nominal_params, run_bench, stack

from fourwia_diagnosis import conditioning, decision, estimator, friction, gain, observer
from fourwia_diagnosis.config import (
    DiagnosisConfig,
    config_from_parameters,
    default_config_path,
    load_diagnosis_config,
)
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_diagnosis.friction import select_mu_bar
from fourwia_diagnosis.observer import discretise_observer


def make(cfg=None, **changes):
    cfg = cfg or DiagnosisConfig()
    if changes:
        cfg = cfg.replace(**changes)
    return FaultDiagnoser(nominal_params(), SimilarityTire(), cfg, 0.005)


# ------------------------------------------------------------------ discretisation (eq. 13/17/18)
def test_discrete_poles_are_exp_of_the_eq18_poles():
    i_w, l_gain, gamma, dt = 3.0, 90.0, 675.0, 0.005
    ad, _ = discretise_observer(i_w, l_gain, gamma, dt)
    cont = np.roots([i_w, l_gain, gamma])          # eq. 18 characteristic polynomial
    expected = np.sort_complex(np.exp(cont * dt))
    got = np.sort_complex(np.linalg.eigvals(ad).astype(complex))
    assert np.allclose(got, expected, atol=1e-9)


def test_discretisation_matches_fine_euler_integration():
    i_w, l_gain, gamma, dt = 3.0, 90.0, 675.0, 0.005
    ad, bd = discretise_observer(i_w, l_gain, gamma, dt)
    x = np.array([10.0, 2.0])
    w = np.array([5.0, 12.0])                       # b (N m), measured omega (rad/s)
    y = x.copy()
    h = dt / 20000
    for _ in range(20000):
        dw = (-l_gain * y[0] + y[1] + w[0] + l_gain * w[1]) / i_w
        dphi = gamma * (w[1] - y[0])
        y = y + h * np.array([dw, dphi])
    assert np.allclose(ad @ x + bd @ w, y, rtol=1e-4, atol=1e-6)


def test_discretisation_stable_even_for_a_long_step():
    ad, _ = discretise_observer(3.0, 90.0, 675.0, 1.0)     # 200x the sample period
    assert max(abs(np.linalg.eigvals(ad))) < 1.0


def test_discretisation_rejects_bad_values():
    with pytest.raises(ValueError, match='dt_s'):
        discretise_observer(3.0, 90.0, 675.0, 0.0)
    with pytest.raises(ValueError, match='l_nms_per_rad'):
        discretise_observer(3.0, float('nan'), 675.0, 0.005)


def test_configured_gains_give_wn_15_and_critical_damping():
    cfg = load_diagnosis_config()
    assert cfg.observer_natural_frequency(3.0) == pytest.approx(15.0)
    assert cfg.observer_damping(3.0) == pytest.approx(1.0)


# ------------------------------------------------------------------ configuration
def test_yaml_is_a_ros_parameter_file_for_diagnosis_node():
    import yaml
    with open(default_config_path(), encoding='utf-8') as handle:
        doc = yaml.safe_load(handle)
    assert list(doc) == ['/**']
    params = doc['/**']['ros__parameters']
    assert params['observer']['l_nms_per_rad'] == 90.0
    assert os.path.isfile(default_config_path())


def test_config_overrides_and_validation():
    cfg = load_diagnosis_config(overrides={'d0_n': 40.0, 'decision.latch': False})
    assert cfg.d0_n == 40.0 and cfg.latch is False
    with pytest.raises(ValueError, match='unknown parameter'):
        config_from_parameters({'observer.l_gain': 1.0})
    with pytest.raises(ValueError, match='mu_min < mu_max'):
        DiagnosisConfig(mu_min=1.0, mu_max=0.5, mu_init=0.7, mu_known=0.7)
    with pytest.raises(ValueError, match='gamma_nm_per_rad'):
        DiagnosisConfig(gamma_nm_per_rad=-1.0)
    with pytest.raises(ValueError, match='finite'):
        DiagnosisConfig(d0_n=float('nan'))
    with pytest.raises(ValueError, match='true/false'):
        config_from_parameters({'decision.latch': 1.0})


# ------------------------------------------------------------------ mu_bar (eq. 33)
def test_mu_bar_takes_the_agreeing_three_and_their_largest_slip():
    mu_bar, ref = select_mu_bar([0.41, 0.39, 1.2, 0.40], [0.010, 0.012, 0.004, 0.011])
    assert ref == 1 and mu_bar == 0.39
    # the outlier has the largest slip: it is still excluded
    mu_bar, ref = select_mu_bar([0.2, 0.8, 0.79, 0.81], [0.05, 0.01, 0.02, 0.015])
    assert ref == 2 and mu_bar == 0.79


# ------------------------------------------------------------------ input validation
def sample(**changes):
    values = dict(t_s=0.005, omega_radps=np.full(4, 33.0), vx_mps=11.0, vy_mps=0.0,
                  yaw_rate_radps=0.0, ax_mps2=0.0, ay_mps2=0.0, delta_rad=0.0)
    values.update(changes)
    return SimpleNamespace(**values)


def test_bad_samples_raise_value_error():
    from fourwia_model.params import load_vehicle_params
    from fourwia_model.tire import load_tire_model
    diag = FaultDiagnoser(load_vehicle_params(), load_tire_model(), DiagnosisConfig(), 0.005)
    u = [3.0] * 4
    with pytest.raises(ValueError, match='omega_radps.*non-finite'):
        diag.update(sample(omega_radps=[33.0, math.nan, 33.0, 33.0]), u)
    with pytest.raises(ValueError, match='expected 4'):
        diag.update(sample(omega_radps=[33.0] * 3), u)
    with pytest.raises(ValueError, match='vx_mps'):
        diag.update(sample(vx_mps=math.inf), u)
    with pytest.raises(ValueError, match='u: expected 4'):
        diag.update(sample(), [3.0] * 5)
    with pytest.raises(ValueError, match='u: non-finite'):
        diag.update(sample(), [3.0, 3.0, math.nan, 3.0])
    first = diag.update(sample(), u)
    assert diag.update(sample(), u) is first              # held sample: nothing new
    with pytest.raises(ValueError, match='must increase'):
        diag.update(sample(t_s=0.001), u)
    with pytest.raises(ValueError, match='mu0'):
        diag.reset(mu0=math.nan)


def test_float_kinematics_match_the_shared_kinematics_module():
    from fourwia_model import kinematics
    from fourwia_model.params import load_vehicle_params
    from fourwia_model.tire import load_tire_model
    p = load_vehicle_params()
    cfg = DiagnosisConfig(input_filter_tau_s=0.0, speed_fusion_tau_s=0.0)
    diag = FaultDiagnoser(p, load_tire_model(), cfg, 0.005)
    smp = sample(omega_radps=np.array([34.0, 35.0, 33.5, 34.2]), vx_mps=11.0, vy_mps=0.3,
                 yaw_rate_radps=0.25, ax_mps2=1.0, ay_mps2=2.5, delta_rad=0.05)
    out = diag.update(smp, [3.0] * 4)
    v_long, _ = kinematics.wheel_velocities(p, 11.0, 0.3, 0.25, 0.05)
    slip = kinematics.slip_ratios(smp.omega_radps, v_long, p.r_eff_m)
    assert np.allclose(out.slip, slip, rtol=1e-12, atol=1e-15)


# ------------------------------------------------------------------ observer and friction law
def test_known_mu_phi_converges_to_the_lost_torque():
    diag = make(known_mu=True, mu_known=0.4)
    diag.reset(phi0=5.0)                       # the paper's Fig. 3 starts with phi nonzero
    log = run_bench(diag, mu=0.4, fault_factor=0.6, fz_n=[1743, 1743, 2083, 2083])
    phi = stack(log, 'phi_nm')
    assert abs(phi[int(0.25 / 0.005), 0]) < 5.0 * 0.2     # initial phi decays
    end = phi[-1]
    assert end[2] == pytest.approx(-36.0, abs=0.5)           # (k - k0) u = -12 * 3
    assert np.all(np.abs(end[[0, 1, 3]]) < 0.1)
    k_hat = stack(log, 'k_hat')[-1]
    assert k_hat[2] == pytest.approx(18.0, abs=0.2)


def test_unknown_mu_converges_on_healthy_wheels_and_departs_on_the_faulty_one():
    from fourwia_model.tire import load_tire_model
    tire = load_tire_model()
    diag = FaultDiagnoser(nominal_params(), tire, DiagnosisConfig(), 0.005)
    log = run_bench(diag, mu=0.4, fault_factor=0.6, fz_n=[1743, 1743, 2083, 2083], tire=tire)
    mu_hat = stack(log, 'mu_hat')
    before = mu_hat[int(2.95 / 0.005)]
    assert np.all(np.abs(before - 0.4) < 0.02)
    after = mu_hat[-1]
    assert after[2] > 0.8 and np.all(np.abs(after[[0, 1, 3]] - 0.4) < 0.02)
    out = log.outputs[-1]
    assert out.isolated_wheel == 2 and out.faulty.tolist() == [False, False, True, False]
    assert 3.0 < out.detection_time_s < 3.4
    assert out.k_hat[2] == pytest.approx(18.0, rel=0.03)


def test_friction_law_sign_is_right_when_braking():
    from fourwia_model.tire import load_tire_model
    tire = load_tire_model()
    diag = FaultDiagnoser(nominal_params(), tire, DiagnosisConfig(mu_init=0.3), 0.005)
    log = run_bench(diag, mu=0.5, u=-6.0, v_mps=10.0, fz_n=1900.0, tire=tire, duration_s=3.0)
    assert np.all(np.abs(stack(log, 'mu_hat')[-1] - 0.5) < 0.03)
    assert not stack(log, 'faulty').any()


def test_mu_hat_stays_in_bounds():
    from fourwia_model.tire import load_tire_model
    tire = load_tire_model()
    diag = FaultDiagnoser(nominal_params(), tire, DiagnosisConfig(mu_max=0.9), 0.005)
    log = run_bench(diag, mu=0.4, fault_factor=0.6, duration_s=4.5, tire=tire)
    mu_hat = stack(log, 'mu_hat')
    assert mu_hat.min() >= 0.05 and mu_hat.max() <= 0.9
    assert mu_hat[-1, 2] == 0.9                       # the faulty wheel sits on the clamp


# ------------------------------------------------------------------ decision rules
def test_no_excitation_means_cannot_tell():
    diag = make()
    log = run_bench(diag, mu=0.4, u=0.0, fault_factor=0.0, duration_s=4.0)
    assert not stack(log, 'excited').any()
    assert not stack(log, 'faulty').any()
    assert log.outputs[-1].isolated_wheel == -1 and math.isnan(log.outputs[-1].detection_time_s)


def test_thresholds_are_eq36_and_eq39():
    diag = make(d0_n=30.0)
    log = run_bench(diag, mu=0.4, u=3.0, duration_s=1.0)
    out = log.outputs[-1]
    assert np.allclose(out.threshold, 2 * 0.33 * 30.0 / 90.0)
    assert np.allclose(out.detectability, 4 * 0.33 * 30.0 / 90.0)


def test_latching_and_clearing():
    for latch in (True, False):
        diag = make(known_mu=True, mu_known=0.4, latch=latch, clear_s=0.3)
        first = run_bench(diag, mu=0.4, fault_factor=0.0, fault_t_s=2.0, duration_s=2.6)
        assert first.outputs[-1].faulty[2]
        # the fault disappears (gain healthy again from 2.6 s on)
        later = run_bench(diag, mu=0.4, fault_factor=1.0, duration_s=1.5, start_t_s=2.6)
        if latch:
            assert all(o.faulty[2] for o in later.outputs)
            assert later.outputs[-1].detection_time_s == first.outputs[-1].detection_time_s
        else:
            assert not later.outputs[-1].faulty[2]
            assert later.outputs[-1].isolated_wheel == -1


def test_debounce_ignores_a_short_excursion():
    diag = make(known_mu=True, mu_known=0.4, debounce_s=0.3)
    log = run_bench(diag, mu=0.4, fault_factor=0.0, fault_t_s=2.0, fault_end_s=2.2,
                    duration_s=3.5)
    ratio = np.abs(stack(log, 'e_k')[:, 2]) / stack(log, 'threshold')[:, 2]
    assert ratio.max() > 1.5                               # it did exceed ...
    assert not stack(log, 'faulty').any()                  # ... but not for 0.3 s


def test_single_fault_isolates_the_largest_and_reports_the_other():
    # two simultaneous faults break the paper's single-fault assumption (single_fault=True):
    # the plain eq. 36 test (no common-slip rejection) shows which wheels exceed
    plain = dict(known_mu=True, mu_known=0.4, common_slip_rejection=False)
    diag = make(single_fault=True, **plain)
    log = run_bench(diag, mu=0.4, fault_wheel=(1, 2), fault_factor=(0.3, 0.0), duration_s=4.0)
    out = log.outputs[-1]
    assert out.isolated_wheel == 2                      # the larger fault
    assert out.faulty.tolist() == [False, False, True, False]
    assert out.exceeding.tolist() == [False, True, True, False]
    diag = make(single_fault=False, **plain)
    log = run_bench(diag, mu=0.4, fault_wheel=(1, 2), fault_factor=(0.3, 0.0), duration_s=4.0)
    assert log.outputs[-1].faulty.tolist() == [False, True, True, False]
    # the defaults (rejection without the flagged wheels, several faults): both found, the
    # larger one isolated first
    diag = make(known_mu=True, mu_known=0.4)
    log = run_bench(diag, mu=0.4, fault_wheel=(1, 2), fault_factor=(0.3, 0.0), duration_s=4.0)
    assert log.outputs[-1].isolated_wheel == 2
    assert log.outputs[-1].faulty.tolist() == [False, True, True, False]
    # the paper's single-fault rule with the rejection: the larger fault only
    diag = make(known_mu=True, mu_known=0.4, single_fault=True)
    log = run_bench(diag, mu=0.4, fault_wheel=(1, 2), fault_factor=(0.3, 0.0), duration_s=4.0)
    assert log.outputs[-1].faulty.tolist() == [False, False, True, False]


def test_common_slip_offset_is_rejected_but_a_single_fault_is_not():
    from fourwia_model.tire import load_tire_model
    tire = load_tire_model()
    runs = {}
    for reject in (False, True):
        # loss_only off: the offset makes every wheel look stronger (a gain), which the
        # loss-only rule alone would already ignore
        cfg = DiagnosisConfig(known_mu=True, mu_known=0.4, common_slip_rejection=reject,
                              loss_only=False)
        diag = FaultDiagnoser(nominal_params(), tire, cfg, 0.005)
        # a speed error of -8 mm/s at 4.2 m/s: all four slips +0.002 from 2 s on
        runs[reject] = run_bench(diag, mu=0.4, slip_offset=0.002, slip_offset_t_s=2.0,
                                 duration_s=3.5, tire=tire)
    assert runs[False].outputs[-1].isolated_wheel >= 0          # plain eq. 36 test: false alarm
    assert not stack(runs[True], 'faulty').any()                 # rejected
    assert stack(runs[True], 'decision_ratio')[-1].max() < 0.2
    cfg = DiagnosisConfig(known_mu=True, mu_known=0.4)
    diag = FaultDiagnoser(nominal_params(), tire, cfg, 0.005)
    log = run_bench(diag, mu=0.4, slip_offset=0.002, slip_offset_t_s=2.0, fault_factor=0.6,
                    fault_t_s=2.5, duration_s=3.5, tire=tire)
    assert log.outputs[-1].isolated_wheel == 2 and log.outputs[-1].detection_time_s > 2.5


def test_warmup_says_cannot_tell():
    diag = make(warmup_s=0.5)
    log = run_bench(diag, mu=0.4, duration_s=1.0)
    exc = stack(log, 'excited')
    assert not exc[log.t < 0.5].any()


def test_estimator_imports_no_rclpy_and_no_plant_truth():
    for module in (estimator, conditioning, decision, friction, gain, observer):
        src = open(module.__file__, encoding='utf-8').read()
        assert 'rclpy' not in src, module.__name__
        for forbidden in ('.truth(', 'fourwia_plant', 'last_fx'):
            assert forbidden not in src, (module.__name__, forbidden)
