"""FaultTolerantController: modes, use of the diagnosis, input validation, configuration."""

import dataclasses
import os
from types import SimpleNamespace

import numpy as np
import pytest

from fourwia_ftc import FaultTolerantController, load_controller_config
from fourwia_ftc.config import ControllerConfig, config_from_dict
from fourwia_model.contracts import DiagnosisOutput


def make_sample(t_s=0.0, vx=20.0, vy=0.0, r=0.0, delta=0.0, slip=0.01, ax=0.0, ay=0.0):
    """A SensorSample-like object (attributes of fourwia_model.contracts.SensorSample)."""
    omega = np.full(4, vx * (1.0 + slip) / 0.33)
    return SimpleNamespace(t_s=t_s, omega_radps=omega, vx_mps=vx, vy_mps=vy, yaw_rate_radps=r,
                           ax_mps2=ax, ay_mps2=ay, delta_rad=delta, x_m=0.0, y_m=0.0, psi_rad=0.0)


def make_diag(faulty=(False,) * 4, k_hat=(30.0,) * 4, mu_hat=(0.8,) * 4, excited=(True,) * 4,
              mu_bar=float('nan')):
    """A DiagnosisOutput (the contract type)."""
    d = DiagnosisOutput(t_s=0.0, mu_hat=np.array(mu_hat), k_hat=np.array(k_hat),
                        phi_nm=np.zeros(4), e_k=np.zeros(4), threshold=np.full(4, 0.1),
                        faulty=np.array(faulty), excited=np.array(excited),
                        omega_hat_radps=np.zeros(4), isolated_wheel=-1,
                        detection_time_s=float('nan'), mu_bar=mu_bar)
    return d


def _run(ctrl, diag, n=20, delta=0.0, vd=20.5):
    out = None
    for i in range(n):
        out = ctrl.update(make_sample(t_s=i * 0.005, delta=delta), vd, delta, diag)
    return out


def test_healthy_straight_gives_equal_split_and_reports_solver(params, tire, config):
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    out = _run(ctrl, make_diag())
    assert out.fallback is None and out.status == 'solved'
    np.testing.assert_allclose(out.u, np.full(4, out.u.mean()), rtol=5e-3)
    assert out.v[0] > 0.0  # below the desired speed: accelerate
    np.testing.assert_allclose(out.torque_cmd_nm, params.k0 * out.u)
    assert out.iterations > 0 and out.solve_time_s > 0.0


def test_ftc_uses_flagged_gain_estimate_no_reconfig_does_not(params, tire, config):
    diag = make_diag(faulty=(False, False, False, True), k_hat=(30.0, 30.0, 30.0, 9.0))
    ftc = FaultTolerantController(params, tire, config, 0.005, mode='ftc')
    nor = FaultTolerantController(params, tire, config, 0.005, mode='no-reconfig')
    o_ftc = _run(ftc, diag)
    o_nor = _run(nor, diag)
    assert o_ftc.gains_used[3] == pytest.approx(9.0)
    np.testing.assert_allclose(o_ftc.gains_used[:3], 30.0)
    np.testing.assert_allclose(o_nor.gains_used, 30.0)
    # the healthy same-side wheel takes up the loss only when B knows about it
    assert o_ftc.u[1] > o_ftc.u[0] * 1.2
    assert o_nor.u[1] == pytest.approx(o_nor.u[0], rel=2e-2)


def test_unflagged_gain_estimates_are_ignored(params, tire, config):
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    out = _run(ctrl, make_diag(k_hat=(30.0, 30.0, 30.0, 5.0)))
    np.testing.assert_allclose(out.gains_used, 30.0)


def test_friction_from_diagnosis_only_when_enabled_and_excited(params, tire, config):
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    out = _run(ctrl, make_diag(mu_hat=(0.5,) * 4, mu_bar=0.5))
    assert out.mu_used == config.friction_mu_nominal  # default: diagnosis friction not used
    config = dataclasses.replace(config, friction_use_diagnosis=True)
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    out = _run(ctrl, make_diag(mu_hat=(0.3, 0.5, 0.5, 0.5), mu_bar=0.5))
    assert out.mu_used == config.friction_mu_nominal  # healthy estimates disagree
    out = _run(ctrl, make_diag(mu_hat=(0.5,) * 4, excited=(False,) * 4))
    assert out.mu_used == config.friction_mu_nominal
    out = _run(ctrl, make_diag(mu_hat=(0.5,) * 4, mu_bar=0.5))
    assert out.mu_used == pytest.approx(0.5)
    out = _run(ctrl, make_diag(mu_hat=(0.7,) * 4, excited=(False,) * 4))
    assert out.mu_used == pytest.approx(0.5)  # 'cannot tell' holds what was known


def test_friction_bounds_limit_the_wheel_torque(params, tire, config):
    config = dataclasses.replace(config, friction_use_diagnosis=True)
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    out = _run(ctrl, make_diag(mu_hat=(0.2,) * 4, mu_bar=0.2), vd=40.0)
    fz = params.mass_kg * params.g_mps2 / 4.0
    cap_u = params.r_eff_m * config.alloc_friction_margin * 0.2 * fz / params.k0
    assert np.all(out.u_hi <= cap_u * 1.01)
    assert np.all(out.u <= out.u_hi + 1e-9)


def test_open_loop_is_equal_split_without_yaw_control(params, tire, config):
    ctrl = FaultTolerantController(params, tire, config, 0.005, mode='open-loop')
    out = _run(ctrl, make_diag(faulty=(False, False, False, True)), delta=0.03)
    assert out.status == 'open-loop' and out.iterations == 0
    np.testing.assert_allclose(out.u, out.u[0])
    assert out.u[0] > 0.0


def test_bad_inputs_raise_value_error(params, tire, config):
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    s = make_sample()
    s.vx_mps = float('nan')
    with pytest.raises(ValueError, match='not finite'):
        ctrl.update(s, 20.0, 0.0, None)
    s = make_sample()
    s.omega_radps = np.ones(3)
    with pytest.raises(ValueError, match='4 entries'):
        ctrl.update(s, 20.0, 0.0, None)
    with pytest.raises(ValueError):
        ctrl.update(make_sample(), float('inf'), 0.0, None)
    with pytest.raises(ValueError):
        FaultTolerantController(params, tire, config, 0.005, mode='bogus')
    safe = ctrl.safe_output(1.0, 'stale sensor')
    assert safe.safe_mode and safe.fallback == 'stale sensor' and np.all(safe.u == 0.0)


def test_config_file_and_validation(tmp_path):
    cfg = load_controller_config()
    assert cfg.mode == 'ftc' and cfg.alloc_u_min == 0.0 and len(cfg.smc_k) == 3
    with pytest.raises(ValueError, match='unknown'):
        config_from_dict({'smc.k': [1, 1, 1], 'bogus.key': 1})
    with pytest.raises(ValueError, match='smc_phi'):
        dataclasses.replace(ControllerConfig(), smc_phi=(0.1, 0.0, 0.1))
    with pytest.raises(ValueError, match='mode'):
        ControllerConfig(mode='x')
    path = os.path.join(tmp_path, 'c.yaml')
    with open(path, 'w') as fh:
        fh.write('/**:\n  ros__parameters:\n    smc.k: [2.0, 0.5, 1.0]\n')
    assert load_controller_config(path).smc_k == (2.0, 0.5, 1.0)
    with open(path, 'w') as fh:
        fh.write('other: 1\n')
    with pytest.raises(ValueError, match='ros__parameters'):
        load_controller_config(path)


def test_config_types_are_checked():
    with pytest.raises(ValueError, match='alloc_b'):
        config_from_dict({'alloc.b': '1e-2'})
    with pytest.raises(ValueError, match='true or false'):
        config_from_dict({'smc.equivalent_control': 1})
    with pytest.raises(ValueError, match='integer'):
        config_from_dict({'alloc.osqp.max_iter': 2.5})


def test_regenerative_braking_is_an_option(params, tire, config):
    from fourwia_model.params import with_overrides
    # above the desired speed: paper bounds (u >= 0) can only cut the drive torque ...
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    out = _run(ctrl, make_diag(), vd=15.0)
    assert np.all(out.u >= 0.0) and np.all(out.u < 1e-3)
    # ... with regeneration allowed by both the vehicle and the controller it brakes
    regen = with_overrides(params, u_min=-10.0)
    cfg = dataclasses.replace(config, alloc_u_min=-10.0)
    ctrl = FaultTolerantController(regen, tire, cfg, 0.005)
    out = _run(ctrl, make_diag(), vd=15.0)
    assert np.all(out.u < 0.0) and out.achieved[0] < -0.5


def test_node_parameter_names_are_the_yaml_keys():
    """controller_node declares each config field under its controller.yaml key, so a
    --params-file of that YAML sets the node's values (dotted ROS names)."""
    import dataclasses
    import os

    from fourwia_ftc.config import ControllerConfig, parameter_name
    from fourwia_model.params import config_dir, read_param_file

    keys = set(read_param_file(os.path.join(config_dir('fourwia_ftc'), 'controller.yaml')))
    names = {parameter_name(f.name) for f in dataclasses.fields(ControllerConfig)
             if f.name != 'extra'}
    assert names == keys
    assert parameter_name('smc_k') == 'smc.k'
    assert parameter_name('alloc_osqp_rho') == 'alloc.osqp.rho'


def _diag2(faulty, k_hat, e_k, excited=(True,) * 4):
    d = make_diag(faulty=faulty, k_hat=k_hat, excited=excited)
    d.e_k = np.array(e_k, dtype=float)
    return d


def test_two_flagged_wheels_enter_b_with_their_estimates_and_both_get_the_probe(params, tire,
                                                                              config):
    """Both left motors flagged dead (what the diagnosis may now flag together): B has both
    estimates, both are probed, and the right wheels stop pushing (ax cannot be made without a
    yaw moment any more; yaw has priority)."""
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    diag = _diag2((True, False, True, False), (0.0, 30.0, 0.0, 30.0), (-1.0, 0.0, -1.0, 0.0))
    out = _run(ctrl, diag, n=40)
    np.testing.assert_allclose(out.gains_used, [0.0, 30.0, 0.0, 30.0], atol=1e-9)
    assert out.u_lo[0] == pytest.approx(config.diag_probe_u)
    assert out.u_lo[2] == pytest.approx(config.diag_probe_u)
    assert out.u_lo[1] == pytest.approx(0.0) and out.u_lo[3] == pytest.approx(0.0)
    assert out.u[1] < 0.05 and out.u[3] < 0.05
    assert abs(out.achieved[2]) < 1e-3                       # no yaw moment from the command
    # beyond the probe window the dead wheels are released too
    for i in range(40, int(40 + config.diag_probe_window_s / 0.005) + 5):
        out = ctrl.update(make_sample(t_s=i * 0.005), 20.5, 0.0, diag)
    assert np.all(out.u_lo == 0.0)


def test_probe_lets_go_of_a_wheel_the_diagnosis_calls_healthy(params, tire, config):
    """fr held flagged by the fault memory while the diagnosis sees it healthy (excited,
    |e_k| <= threshold): no probe floor on fr; the real fault rl keeps its probe."""
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    diag = _diag2((False, True, True, False), (30.0, 29.0, 3.0, 30.0), (0.0, -0.03, -0.9, 0.0))
    out = _run(ctrl, diag, n=10)
    assert out.u_lo[1] == 0.0 and out.u_lo[2] == pytest.approx(config.diag_probe_u)


def test_probe_yields_to_the_yaw_loop_and_comes_back_on_a_new_flag(params, tire, config):
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    diag = _diag2((False, False, False, True), (30.0, 30.0, 30.0, 3.0), (0.0, 0.0, 0.0, -0.9))
    out = _run(ctrl, diag, n=5)
    assert out.u_lo[3] == pytest.approx(config.diag_probe_u)
    # a yaw-rate error far outside the boundary layer (0.2 rad/s against Phi_3 = 0.05)
    ctrl.update(make_sample(t_s=0.03, r=0.2), 20.5, 0.0, diag)
    out = ctrl.update(make_sample(t_s=0.035), 20.5, 0.0, diag)
    assert out.u_lo[3] == 0.0
    for i in range(8, 30):                                  # stays released for this flag
        out = ctrl.update(make_sample(t_s=i * 0.005), 20.5, 0.0, diag)
    assert out.u_lo[3] == 0.0
    healthy = make_diag()
    ctrl.update(make_sample(t_s=0.15), 20.5, 0.0, healthy)   # flag withdrawn by the diagnosis
    out = ctrl.update(make_sample(t_s=0.155), 20.5, 0.0, diag)  # raised again: probed again
    assert out.u_lo[3] == pytest.approx(config.diag_probe_u)


def test_path_feedback_is_off_for_open_loop_and_refuses_a_non_finite_pose(params, tire,
                                                                          config):
    from types import SimpleNamespace
    ftc = FaultTolerantController(params, tire, config, 0.005)
    bad = SimpleNamespace(**{**vars(make_sample()), 'psi_rad': float('nan')})
    with pytest.raises(ValueError, match='pose'):
        ftc.update(bad, 20.5, 0.0, make_diag())
    ol = FaultTolerantController(params, tire, config, 0.005, mode='open-loop')
    assert ol.update(bad, 20.5, 0.0, make_diag()).path_correction_radps == 0.0
    off = FaultTolerantController(params, tire, dataclasses.replace(config, path_feedback=False),
                                  0.005)
    assert np.all(np.isfinite(off.update(bad, 20.5, 0.0, make_diag()).u))


def test_a_flagged_gain_estimate_falls_at_once_and_rises_through_the_filter(params, tire,
                                                                          config):
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    hi = _diag2((False, False, False, True), (30.0, 30.0, 30.0, 12.0), (0, 0, 0, -0.6))
    lo = _diag2((False, False, False, True), (30.0, 30.0, 30.0, 3.0), (0, 0, 0, -0.9))
    assert _run(ctrl, hi, n=3).gains_used[3] == pytest.approx(12.0)
    out = ctrl.update(make_sample(t_s=0.02), 20.5, 0.0, lo)
    assert out.gains_used[3] == pytest.approx(3.0)               # the fall is taken at once
    out = ctrl.update(make_sample(t_s=0.025), 20.5, 0.0, hi)
    a = 1.0 - np.exp(-0.005 / config.diag_k_filter_tau_s)
    assert out.gains_used[3] == pytest.approx(3.0 + a * 9.0)    # the rise is filtered
    slow = FaultTolerantController(params, tire, dataclasses.replace(config,
                                                                     diag_k_fall_tau_s=0.05),
                                   0.005)
    _run(slow, hi, n=3)
    assert slow.update(make_sample(t_s=0.02), 20.5, 0.0, lo).gains_used[3] > 10.0


def test_no_rise_of_a_flagged_gain_while_the_yaw_loop_is_out_of_its_layer(params, tire,
                                                                           config):
    ctrl = FaultTolerantController(params, tire, config, 0.005)
    lo = _diag2((True, False, True, False), (0.0, 30.0, 0.0, 30.0), (-1, 0, -1, 0))
    hi = _diag2((True, False, True, False), (15.0, 30.0, 15.0, 30.0), (-0.5, 0, -0.5, 0))
    _run(ctrl, lo, n=3)
    ctrl.update(make_sample(t_s=0.02, r=0.1), 20.5, 0.0, lo)    # the car turns away
    for i in range(5, 10):
        out = ctrl.update(make_sample(t_s=i * 0.005, r=0.1), 20.5, 0.0, hi)
        assert out.gains_used[0] == 0.0 and out.gains_used[2] == 0.0
    for i in range(10, 20):                                      # back in the layer
        out = ctrl.update(make_sample(t_s=i * 0.005), 20.5, 0.0, hi)
    assert out.gains_used[0] > 5.0


def test_a_wheel_with_a_faulty_speed_sensor_is_controlled_on_its_free_rolling_speed(
        params, tire, config):
    """The diagnosis says rr's speed sensor is faulty: a dead reading (0 rad/s) then gives the
    same command as a good one (the reading is replaced); without the flag it does not."""
    def run(reading, flag):
        ctrl = FaultTolerantController(params, tire, config, 0.005)
        diag = make_diag()
        diag.sensor_fault = np.array([False, False, False, flag])
        out = None
        for i in range(40):
            s = make_sample(t_s=i * 0.005, slip=0.0)
            if reading is not None and i >= 20:
                s.omega_radps = s.omega_radps.copy()
                s.omega_radps[3] = reading
            out = ctrl.update(s, 20.5, 0.0, diag)
        return out.torque_cmd_nm

    good = run(None, False)
    assert np.allclose(run(0.0, True), good, atol=1e-6)
    assert not np.allclose(run(0.0, False), good, atol=1.0)
