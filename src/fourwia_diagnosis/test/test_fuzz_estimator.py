"""Property-based fuzzing (hypothesis) of FaultDiagnoser.update: random and extreme samples and
commands never raise anything but ValueError for bad input, and every output is finite and within
its bounds."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from fourwia_diagnosis.config import load_diagnosis_config
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_model.contracts import SensorSample
from fourwia_model.params import load_vehicle_params
from fourwia_model.tire import load_tire_model

FUZZ = settings(max_examples=100, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])
PARAMS = load_vehicle_params()
TIRE = load_tire_model()
CONFIG = load_diagnosis_config()


def wheels(lo, hi):
    return st.lists(st.floats(lo, hi), min_size=4, max_size=4)


# One step: time advance (s), the sample's signals (the plausibility limits of the nodes and
# beyond), the command (control-signal units, within and beyond the motor range).
steps = st.tuples(
    st.one_of(st.just(0.005), st.floats(1e-4, 2.0)),
    wheels(-400.0, 400.0), st.floats(-100.0, 100.0), st.floats(-100.0, 100.0),
    st.floats(-5.0, 5.0), st.floats(-30.0, 30.0), st.floats(-30.0, 30.0),
    st.floats(-0.7, 0.7), wheels(-20.0, 20.0))


def sample(t, omega, vx, vy, r, ax, ay, delta) -> SensorSample:
    return SensorSample(t_s=t, omega_radps=np.array(omega), vx_mps=vx, vy_mps=vy,
                        yaw_rate_radps=r, ax_mps2=ax, ay_mps2=ay, delta_rad=delta)


def check_output(out, cfg) -> None:
    for name in ('mu_hat', 'k_hat', 'phi_nm', 'e_k', 'omega_hat_radps'):
        arr = np.asarray(getattr(out, name), dtype=float)
        assert arr.shape == (4,) and np.all(np.isfinite(arr)), (name, arr)
    assert np.all(out.mu_hat >= cfg.mu_min - 1e-12) and np.all(out.mu_hat <= cfg.mu_max + 1e-12)
    assert np.all(np.asarray(out.threshold) >= 0.0)        # inf where the torque is zero
    assert out.faulty.dtype == bool and out.excited.dtype == bool
    assert -1 <= out.isolated_wheel <= 3
    assert out.faulty.sum() <= 1                            # single-fault decision
    if out.isolated_wheel >= 0:
        assert out.faulty[out.isolated_wheel] and math.isfinite(out.detection_time_s)


@FUZZ
@given(st.lists(steps, min_size=1, max_size=25), st.booleans())
def test_random_streams_give_finite_bounded_estimates(stream, known_mu):
    import dataclasses

    cfg = dataclasses.replace(CONFIG, known_mu=known_mu)
    diag = FaultDiagnoser(PARAMS, TIRE, cfg, 0.005)
    t = 0.0
    for dt, omega, vx, vy, r, ax, ay, delta, u in stream:
        t += dt
        out = diag.update(sample(t, omega, vx, vy, r, ax, ay, delta), u)
        check_output(out, cfg)


bad_float = st.sampled_from([math.nan, math.inf, -math.inf])


@FUZZ
@given(st.integers(0, 9), bad_float, st.lists(steps, min_size=3, max_size=3))
def test_non_finite_input_is_a_value_error_and_changes_nothing(which, bad, stream):
    diag = FaultDiagnoser(PARAMS, TIRE, CONFIG, 0.005)
    dt, omega, vx, vy, r, ax, ay, delta, u = stream[0]
    diag.update(sample(dt, omega, vx, vy, r, ax, ay, delta), u)
    before = diag.last_output
    dt, omega, vx, vy, r, ax, ay, delta, u = stream[1]
    fields = [2 * dt, list(omega), vx, vy, r, ax, ay, delta, list(u)]
    if which < 8:
        if isinstance(fields[which], list):
            fields[which][1] = bad
        else:
            fields[which] = bad
    else:
        fields[8] = [1.0, 2.0, 3.0] if which == 8 else [1.0] * 5   # wrong number of wheels
    with pytest.raises(ValueError):
        diag.update(sample(*fields[:8]), fields[8])
    assert diag.last_output is before
    # Time going backwards is refused too; a repeated stamp returns the previous output.
    t1 = stream[0][0]
    with pytest.raises(ValueError):
        diag.update(sample(t1 * 0.5, omega, vx, vy, r, ax, ay, delta), u)
    assert diag.update(sample(t1, *stream[0][1:8]), u) is before
    dt3, omega, vx, vy, r, ax, ay, delta, u = stream[2]
    check_output(diag.update(sample(t1 + dt3, omega, vx, vy, r, ax, ay, delta), u), CONFIG)
