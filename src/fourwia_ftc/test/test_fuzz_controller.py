"""Property-based fuzzing (hypothesis) of the controller core and the allocator: random and
extreme inputs never raise anything but ValueError for bad input, and every command is finite and
within the motor range."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from fourwia_ftc.allocation import ControlAllocator
from fourwia_ftc.config import load_controller_config
from fourwia_ftc.controller import FaultTolerantController
from fourwia_model.contracts import DiagnosisOutput, SensorSample
from fourwia_model.params import load_vehicle_params
from fourwia_model.tire import load_tire_model

FUZZ = settings(max_examples=100, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])
PARAMS = load_vehicle_params()
TIRE = load_tire_model()
CONFIG = load_controller_config()
K0 = PARAMS.k0


def four(lo, hi):
    return st.lists(st.floats(lo, hi), min_size=4, max_size=4)


samples = st.builds(
    lambda omega, vx, vy, r, ax, ay, delta: SensorSample(
        t_s=0.0, omega_radps=np.array(omega), vx_mps=vx, vy_mps=vy, yaw_rate_radps=r,
        ax_mps2=ax, ay_mps2=ay, delta_rad=delta),
    four(-400.0, 400.0), st.floats(-100.0, 100.0), st.floats(-100.0, 100.0),
    st.floats(-5.0, 5.0), st.floats(-30.0, 30.0), st.floats(-30.0, 30.0),
    st.floats(-0.7, 0.7))

diagnoses = st.one_of(st.none(), st.builds(
    lambda mu, k, faulty, excited, iso: DiagnosisOutput(
        t_s=0.0, mu_hat=np.array(mu), k_hat=np.array(k), phi_nm=np.zeros(4), e_k=np.zeros(4),
        threshold=np.full(4, 0.2), faulty=np.array(faulty), excited=np.array(excited),
        omega_hat_radps=np.zeros(4), isolated_wheel=iso, detection_time_s=1.0,
        mu_bar=float(mu[0])),
    four(0.0, 2.0), four(-10 * K0, 10 * K0), st.lists(st.booleans(), min_size=4, max_size=4),
    st.lists(st.booleans(), min_size=4, max_size=4), st.integers(-1, 3)))

steps = st.tuples(samples, st.floats(-100.0, 100.0), st.floats(-0.7, 0.7), diagnoses)


@pytest.mark.parametrize('mode', ['ftc', 'no-reconfig', 'open-loop'])
@FUZZ
@given(stream=st.lists(steps, min_size=1, max_size=12))
def test_controller_commands_are_finite_and_in_range(mode, stream):
    ctrl = FaultTolerantController(PARAMS, TIRE, CONFIG, 0.005, mode=mode)
    for k, (sample, v_des, delta, diag) in enumerate(stream):
        sample.t_s = 0.005 * k
        out = ctrl.update(sample, v_des, delta, diag)
        u = np.asarray(out.u, dtype=float)
        assert u.shape == (4,) and np.all(np.isfinite(u))
        assert np.all(u >= ctrl.u_min - 1e-9) and np.all(u <= ctrl.u_max + 1e-9), u
        assert np.allclose(out.torque_cmd_nm, K0 * u)
        assert np.all(np.isfinite(out.v)) and np.all(np.isfinite(out.achieved))
        assert np.all(np.isfinite(out.gains_used))


@FUZZ
@given(samples, st.integers(0, 8), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_controller_input_is_a_value_error(sample, which, bad):
    ctrl = FaultTolerantController(PARAMS, TIRE, CONFIG, 0.005)
    args = [15.0, 0.0]
    if which == 0:
        sample.omega_radps = np.array([1.0, bad, 1.0, 1.0])
    elif which <= 6:
        name = ('vx_mps', 'vy_mps', 'yaw_rate_radps', 'ax_mps2', 'ay_mps2', 'delta_rad')[which - 1]
        setattr(sample, name, bad)
    else:
        args[which - 7] = bad
    with pytest.raises(ValueError):
        ctrl.update(sample, *args, None)
    safe = ctrl.safe_output(0.0, 'test')
    assert safe.safe_mode and list(safe.torque_cmd_nm) == [0.0] * 4


@FUZZ
@given(v=st.lists(st.one_of(st.floats(-1e6, 1e6), st.floats(-50.0, 50.0)), min_size=3,
                  max_size=3),
       delta=st.floats(-0.7, 0.7), gains=four(0.0, 2 * K0), lo=four(-10.0, 10.0),
       width=four(-1.0, 20.0))
def test_allocator_stays_in_its_bounds_for_any_demand(v, delta, gains, lo, width):
    alloc = ControlAllocator(PARAMS, CONFIG)
    b = alloc.effectiveness_matrix(delta, np.array(gains))
    u_lo = np.array(lo)
    u_hi = u_lo + np.array(width)           # below u_lo sometimes: raised to u_lo
    res = alloc.allocate(np.array(v), b, u_lo, u_hi)
    hi = np.maximum(u_hi, u_lo)
    assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.achieved))
    assert np.all(res.u >= u_lo - 1e-9) and np.all(res.u <= hi + 1e-9)
    assert math.isfinite(res.residual)


@FUZZ
@given(which=st.integers(0, 2), bad=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_allocator_non_finite_demand_falls_back_within_bounds(which, bad):
    alloc = ControlAllocator(PARAMS, CONFIG)
    b = alloc.effectiveness_matrix(0.0, np.full(4, K0))
    v = np.array([0.5, 0.0, 0.1])
    v[which] = bad
    res = alloc.allocate(v, b, np.zeros(4), np.full(4, 10.0))
    assert res.fallback is not None
    assert np.all(np.isfinite(res.u)) and np.all((res.u >= 0.0) & (res.u <= 10.0))
