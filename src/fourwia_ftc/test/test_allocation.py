"""Control allocation (eq. 46) on OSQP: effectiveness, reallocation, priority, fallback, quiet
solves. The cross-check against the exact active-set oracle is in src/fourwia_eval/test."""

import dataclasses
import itertools

import numpy as np
import pytest

from fourwia_ftc.allocation import ControlAllocator
from fourwia_model import kinematics

K0 = 30.0


@pytest.fixture()
def alloc(params, config):
    return ControlAllocator(params, config)


def test_effectiveness_matches_plant_geometry(params, alloc):
    rng = np.random.default_rng(1)
    for _ in range(20):
        delta = rng.uniform(-0.4, 0.4)
        gains = rng.uniform(0.0, K0, 4)
        ours = alloc.effectiveness_matrix(delta, gains)
        plant = kinematics.effectiveness_matrix(params, delta, gains)
        np.testing.assert_allclose(ours, plant, rtol=1e-12, atol=1e-15)


def test_pure_yaw_couple_and_symmetric_push(params, alloc):
    b = alloc.effectiveness_matrix(0.0, np.full(4, K0))
    push = b @ np.ones(4)
    assert push[1] == 0.0 and push[2] == pytest.approx(0.0, abs=1e-15)
    couple = b @ np.array([-1.0, 1.0, -1.0, 1.0])  # right side pushes: CCW yaw
    assert couple[0] == pytest.approx(0.0, abs=1e-15)
    assert couple[2] == pytest.approx(4 * K0 / params.r_eff_m * params.l_s_m / params.i_z_kgm2)


def test_healthy_straight_demand_is_split_equally(alloc):
    b = alloc.effectiveness_matrix(0.0, np.full(4, K0))
    res = alloc.allocate(np.array([0.6, 0.0, 0.0]), b, np.zeros(4), np.full(4, 10.0))
    assert res.fallback is None and res.status == 'solved'
    np.testing.assert_allclose(res.u, np.full(4, res.u.mean()), rtol=1e-3)
    assert res.achieved[0] == pytest.approx(0.6, rel=5e-3)
    assert res.iterations > 0 and res.solve_time_s > 0.0


def test_rear_right_loss_moves_torque_to_front_right(alloc):
    v = np.array([0.6, 0.0, 0.0])
    b = alloc.effectiveness_matrix(0.0, np.array([K0, K0, K0, 0.0]))
    b_nom = alloc.effectiveness_matrix(0.0, np.full(4, K0))
    res = alloc.allocate(v, b, np.zeros(4), np.full(4, 10.0), b_nom)
    u = res.u
    assert u[1] > 1.8 * u[0]  # the healthy same-side wheel takes up the loss
    assert u[0] == pytest.approx(u[2], rel=1e-2)
    np.testing.assert_allclose(res.achieved, v, atol=1e-2)


def test_bounds_are_respected_and_regen_is_optional(params, config):
    alloc = ControlAllocator(params, config)
    b = alloc.effectiveness_matrix(0.0, np.full(4, K0))
    hi = np.array([10.0, 1.0, 10.0, 1.0])
    res = alloc.allocate(np.array([1.0, 0.0, 0.0]), b, np.zeros(4), hi)
    assert np.all(res.u <= hi + 1e-9) and np.all(res.u >= -1e-12)
    # braking demand: nothing with u_min = 0, negative signals with regeneration allowed
    res = alloc.allocate(np.array([-1.0, 0.0, 0.0]), b, np.zeros(4), np.full(4, 10.0))
    assert np.all(res.u < 1e-3)
    res = alloc.allocate(np.array([-1.0, 0.0, 0.0]), b, np.full(4, -10.0), np.full(4, 10.0))
    assert res.achieved[0] == pytest.approx(-1.0, rel=5e-3)
    assert np.all(res.u < 0.0)


def test_one_side_lost_stays_well_posed_and_keeps_yaw_first(alloc):
    """fr and rr lost: ax and yaw cannot be reached independently; yaw has priority."""
    b_nom = alloc.effectiveness_matrix(0.0, np.full(4, K0))
    b = alloc.effectiveness_matrix(0.0, np.array([K0, 0.0, K0, 0.0]))
    res = alloc.allocate(np.array([0.8, 0.0, 0.0]), b, np.zeros(4), np.full(4, 10.0), b_nom)
    assert res.fallback is None
    assert res.weights[0] < 0.01 * alloc.q[0]   # longitudinal given up before yaw
    assert res.weights[2] == alloc.q[2]
    assert abs(res.achieved[2]) < 0.01  # no yaw disturbance although ax is not served
    assert np.all(np.isfinite(res.u))


def test_front_axle_lost_gives_up_lateral_axis(alloc):
    b_nom = alloc.effectiveness_matrix(0.1, np.full(4, K0))
    b = alloc.effectiveness_matrix(0.1, np.array([0.0, 0.0, K0, K0]))
    w = alloc.axis_weights(alloc._to_norm[:, None] * b, alloc._to_norm[:, None] * b_nom)
    assert w[1] == 0.0 and w[0] == alloc.q[0] and w[2] == alloc.q[2]


def test_non_finite_demand_and_solver_failure_give_reported_fallback(params, config):
    alloc = ControlAllocator(params, config)
    b = alloc.effectiveness_matrix(0.0, np.full(4, K0))
    res = alloc.allocate(np.array([np.nan, 0.0, 0.0]), b, np.zeros(4), np.full(4, 10.0))
    assert res.fallback.startswith('non-finite') and 'equal split' in res.fallback
    assert np.all(np.isfinite(res.u))
    good = alloc.allocate(np.array([0.5, 0.0, 0.0]), b, np.zeros(4), np.full(4, 10.0))
    res = alloc.allocate(np.array([0.5, np.inf, 0.0]), b, np.zeros(4), np.full(4, 1.0))
    assert 'previous command clipped' in res.fallback
    np.testing.assert_allclose(res.u, np.minimum(good.u, 1.0))
    # OSQP that cannot converge in one iteration: status is not 'solved'
    tight = dataclasses.replace(config, alloc_osqp_max_iter=1,
                                alloc_osqp_check_termination=1,
                                alloc_osqp_eps_abs=1e-12, alloc_osqp_eps_rel=1e-12)
    alloc = ControlAllocator(params, tight)
    res = alloc.allocate(np.array([0.5, 0.0, 0.2]), b, np.zeros(4), np.full(4, 10.0))
    assert res.status == 'fallback' and 'osqp status' in res.fallback
    assert np.all((res.u >= 0.0) & (res.u <= 10.0))


def _exact_box_qp(h, g, lo, hi):
    """Exact minimiser of 0.5 x'Hx - g'x on a box by enumerating the active sets (4 variables)."""
    best = None
    for combo in itertools.product((0, 1, 2), repeat=4):
        c = np.array(combo)
        x = np.where(c == 0, lo, np.where(c == 2, hi, 0.0))
        free = c == 1
        if free.any():
            rhs = g[free] - h[np.ix_(free, ~free)] @ x[~free]
            x[free] = np.linalg.solve(h[np.ix_(free, free)], rhs)
        if np.any(x < lo - 1e-9) or np.any(x > hi + 1e-9):
            continue
        cost = 0.5 * x @ h @ x - g @ x
        if best is None or cost < best[0]:
            best = (cost, x)
    return best[1]


def test_osqp_error_gives_reported_fallback(params, config):
    alloc = ControlAllocator(params, config)
    b = alloc.effectiveness_matrix(0.0, np.full(4, K0))
    good = alloc.allocate(np.array([0.5, 0.0, 0.0]), b, np.zeros(4), np.full(4, 10.0))
    assert good.fallback is None and good.status == 'solved'

    class Broken:
        def update_data_mat(self, **kwargs):
            raise ValueError('P is not positive semidefinite')
    alloc.qp._core = Broken()
    res = alloc.allocate(np.array([0.5, 0.0, 0.0]), b, np.zeros(4), np.full(4, 1.0))
    assert res.status == 'fallback' and res.fallback.startswith('osqp raised')
    np.testing.assert_allclose(res.u, np.minimum(good.u, 1.0))


def test_solver_matches_exact_optimum_set_up_once_and_per_call(params, config):
    once = ControlAllocator(params, config, setup_once=True)
    each = ControlAllocator(params, config, setup_once=False)
    rng = np.random.default_rng(3)
    lo, hi = np.zeros(4), np.full(4, 10.0)
    for _ in range(40):
        gains = np.where(rng.random(4) < 0.2, 0.3 * K0, K0)
        b = once.effectiveness_matrix(rng.uniform(-0.1, 0.1), gains)
        v = rng.uniform([-0.2, -0.1, -0.5], [1.5, 0.1, 0.5])
        r1 = once.allocate(v, b, lo, hi)
        r2 = each.allocate(v, b, lo, hi)
        bn = once._to_norm[:, None] * b
        h = bn.T @ (once.q[:, None] * bn) + once.b * np.eye(4)
        g = bn.T @ (once.q * (once._to_norm * r1.v_used))
        x = _exact_box_qp(h, g, lo, hi)
        np.testing.assert_allclose(r1.u, x, atol=1e-4)     # OSQP as configured: within 1e-4
        np.testing.assert_allclose(r2.u, x, atol=1e-4)


def test_solves_print_nothing(params, config, capfd):
    """Polish is off, so OSQP writes nothing to stdout/stderr (C level included)."""
    alloc = ControlAllocator(params, config)
    cold = ControlAllocator(params, config, setup_once=False)
    rng = np.random.default_rng(8)
    for _ in range(50):
        b = alloc.effectiveness_matrix(rng.uniform(-0.3, 0.3), rng.uniform(0.0, K0, 4))
        v = rng.uniform([-1.0, -0.5, -1.0], [2.0, 0.5, 1.0])
        assert alloc.allocate(v, b, np.zeros(4), np.full(4, 10.0)).fallback is None
        assert cold.allocate(v, b, np.zeros(4), np.full(4, 10.0)).fallback is None
    out, err = capfd.readouterr()
    assert out == '' and err == ''
