"""The paper's three diagnosis cases (Sec. 5.1, Figs. 3-5), in-process on the plant core.

Sensors are 'perfect' here, as the paper assumes accurate measurements (Sec. 2.1); the grids in
test_grids.py use the plant's default sensor noise.
"""

import numpy as np
import pytest

from fourwia_eval.runner import run_diagnosis

HEALTHY = [0, 1, 3]
RL = 2


@pytest.fixture(scope='module')
def known():
    # the paper's Fig. 3 starts from nonzero phi
    return run_diagnosis('diag-known-mu', sensors='perfect', phi0=5.0)


@pytest.fixture(scope='module')
def unknown():
    return run_diagnosis('diag-unknown-mu', sensors='perfect')


@pytest.fixture(scope='module')
def model_error():
    return run_diagnosis('diag-model-error', sensors='perfect')


def test_known_mu_phi_rl_settles_at_minus_36_within_1s(known):
    assert known.fault_onset_s == 3.0 and known.fault_wheel == RL and known.mu == 0.8
    after = known.window(4.0, 99.0)                       # from 1 s after the fault
    assert np.all(np.abs(known.phi_nm[after, RL] + 36.0) <= 3.6)
    # the settling is reached within the second, not only at its end
    first_inside = known.t_s[(known.t_s >= 3.0) & (np.abs(known.phi_nm[:, RL] + 36.0) <= 3.6)][0]
    assert first_inside - 3.0 < 1.0


def test_known_mu_other_phi_stay_near_zero(known):
    settled = known.window(1.0, 99.0)                     # after the nonzero initial phi decays
    assert np.abs(known.phi_nm[settled][:, HEALTHY]).max() <= 3.0
    assert abs(known.phi_nm[0, 0]) > 3.0                  # it did start away from 0


def test_known_mu_isolates_rl(known):
    assert known.isolated_wheel == RL
    assert 3.0 < known.detection_time_s < 3.5
    assert known.first_alarm_s == known.detection_time_s


def test_unknown_mu_healthy_estimates_reach_0p4_before_the_fault(unknown):
    assert unknown.mu == 0.4 and unknown.mu_hat[0].max() <= 0.1   # started at the lower bound
    before = unknown.window(2.5, 3.0)
    assert np.all(np.abs(unknown.mu_hat[before] - 0.4) <= 0.05)


def test_unknown_mu_faulty_estimate_departs_and_rl_is_isolated(unknown):
    late = unknown.window(4.0, 99.0)
    others = unknown.mu_hat[late][:, HEALTHY]
    assert np.all(np.abs(others - 0.4) <= 0.05)
    gap = unknown.mu_hat[late, RL] - others.max(axis=1)
    assert gap.min() > 0.3
    assert unknown.isolated_wheel == RL and 3.0 < unknown.detection_time_s < 3.5


def test_model_error_k_hat_rl_reaches_18(model_error):
    late = model_error.window(4.0, 99.0)
    k_rl = model_error.k_hat[late, RL]
    # settled value within 10 % of 0.6 k0 = 18 (the disturbance on rl itself moves each sample)
    assert abs(k_rl.mean() - 18.0) <= 1.8
    # each sample within the eq. 38 band |e_k - (k - k0)/k0| <= 2 R d0 / T0, d0 = 25 N
    assert np.abs(model_error.e_k[late, RL] + 0.4).max() <= 2 * 0.33 * 25.0 / 90.0
    assert model_error.isolated_wheel == RL


def test_model_error_healthy_e_k_inside_eq36(model_error):
    run = model_error
    exc = run.excited[:, HEALTHY]
    ratio = np.abs(run.e_k[:, HEALTHY]) / run.threshold[:, HEALTHY]
    assert exc.mean() > 0.5
    assert ratio[exc].max() < 1.0
    # also against the scenario's own disturbance bound d0 = 25 N (2 R d0 / T0 = 0.183)
    assert np.abs(run.e_k[:, HEALTHY][exc]).max() < 2 * 0.33 * 25.0 / 90.0
