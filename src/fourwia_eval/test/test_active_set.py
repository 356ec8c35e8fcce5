"""The active-set allocation solver against OSQP, the KKT conditions and exhaustive enumeration."""

import contextlib
import io
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import osqp
import pytest
from scipy import sparse

from fourwia_eval.active_set import (
    ActiveSetSolver,
    kkt_violation,
    random_case,
    solve_box_qp,
    solve_box_qp_enumerate,
    solve_wls,
    wls_problem,
)

N_CASES = 10_000


def osqp_tight(h, f, lo, hi) -> np.ndarray:
    solver = osqp.OSQP()
    with contextlib.redirect_stdout(io.StringIO()):  # polish prints even when verbose is off
        solver.setup(sparse.csc_matrix(np.triu(h)), f, sparse.identity(4, format='csc'), lo, hi,
                     verbose=False, eps_abs=1e-9, eps_rel=1e-9, polishing=True,
                     max_iter=200_000)
        res = solver.solve(raise_error=False)
    assert res.info.status == 'solved', res.info.status
    return res.x


def test_against_osqp_and_kkt_10000_cases(record_property):
    """Active-set meets KKT to rounding; OSQP (eps 1e-9, polish) agrees within its own accuracy.

    Where OSQP's polish does not land on the exact active set, its answer is only eps-accurate
    in the gradient, so off in u by up to (1 + lambda_max) / lambda_min times its KKT residual;
    that bound is what each case is held to, beside a lower-or-equal objective for the
    active-set.
    """
    rng = np.random.default_rng(20261212)
    max_diff = max_kkt = max_kkt_osqp = 0.0
    n_zero_width = n_dead = n_loose = 0
    for _ in range(N_CASES):
        h, f, lo, hi = random_case(rng)
        n_zero_width += int(np.any(lo == hi))
        n_dead += int(np.any(np.all(h == np.diag(np.diag(h)), axis=0)))
        res = solve_box_qp(h, f, lo, hi)
        u = res.u
        assert np.all(u >= lo) and np.all(u <= hi)
        scale = 1.0 + np.max(np.abs(f)) + np.max(np.abs(h)) * np.max(np.abs(u))
        kkt = kkt_violation(h, f, lo, hi, u) / scale
        max_kkt = max(max_kkt, kkt)
        x = np.clip(osqp_tight(h, f, lo, hi), lo, hi)
        kkt_x = kkt_violation(h, f, lo, hi, x)
        max_kkt_osqp = max(max_kkt_osqp, kkt_x / scale)
        diff = float(np.max(np.abs(u - x)))
        max_diff = max(max_diff, diff)
        j_u, j_x = 0.5 * u @ h @ u + f @ u, 0.5 * x @ h @ x + f @ x
        assert j_u <= j_x + 1e-12 * scale * (1.0 + np.max(np.abs(x)))
        if diff > 1e-7:
            n_loose += 1
            lam = np.linalg.eigvalsh(h)
            assert diff <= 1e-7 + (1.0 + lam[-1]) / lam[0] * kkt_x
    print(f'\n{N_CASES} cases ({n_zero_width} with a zero-width box, {n_dead} with a dead '
          f'wheel): largest |u_as - u_osqp| {max_diff:.3e} ({n_loose} cases above 1e-7, each '
          f'within the error bound of OSQP); largest scaled KKT residual: active-set '
          f'{max_kkt:.3e}, OSQP {max_kkt_osqp:.3e}')
    record_property('max_abs_diff_vs_osqp', max_diff)
    record_property('max_kkt_violation', max_kkt)
    assert n_zero_width > 500 and n_dead > 500
    assert max_kkt < 1e-12
    assert max_diff < 1e-4
    assert n_loose < N_CASES // 100


def test_enumeration_and_warm_start_agree():
    rng = np.random.default_rng(7)
    warm = ActiveSetSolver()
    prev = None
    for k in range(1500):
        if prev is not None and k % 3:
            # a nearby problem, as from one control cycle to the next
            h, f, lo, hi = prev
            f = f + rng.normal(scale=0.05, size=4)
        else:
            h, f, lo, hi = random_case(rng)
        prev = (h, f, lo, hi)
        cold = solve_box_qp(h, f, lo, hi)
        hot = warm.solve(h, f, lo, hi)
        enum = solve_box_qp_enumerate(h, f, lo, hi)
        assert np.max(np.abs(cold.u - enum.u)) < 1e-10
        assert np.max(np.abs(hot.u - enum.u)) < 1e-10
        assert cold.method == hot.method == 'active-set'


def test_warm_start_from_correct_set_needs_one_solve():
    rng = np.random.default_rng(3)
    for _ in range(200):
        h, f, lo, hi = random_case(rng)
        first = solve_box_qp(h, f, lo, hi)
        again = solve_box_qp(h, f, lo, hi, active=first.active)
        assert again.iterations <= 1
        assert np.array_equal(again.u, first.u) or np.max(np.abs(again.u - first.u)) < 1e-12


def test_wls_problem_is_eq46():
    rng = np.random.default_rng(11)
    b_mat, q, b_reg, v = rng.normal(size=(3, 4)), rng.uniform(0.1, 3, 3), 0.01, rng.normal(size=3)
    h, f = wls_problem(b_mat, q, b_reg, v)
    for _ in range(5):
        u = rng.normal(size=4)
        e = v - b_mat @ u
        j_eq46 = e @ (q * e) + b_reg * u @ u
        assert 0.5 * u @ h @ u + f @ u + v @ (q * v) == pytest.approx(j_eq46, rel=1e-12)


def test_solve_wls_matches_box_qp_of_eq46():
    rng = np.random.default_rng(5)
    warm = ActiveSetSolver()
    for _ in range(2000):
        b_mat = rng.normal(size=(3, 4))
        if rng.random() < 0.2:
            b_mat[:, rng.integers(4)] = 0.0
        w = rng.uniform(0.0, 5.0, 3)
        b_reg = 10.0 ** rng.uniform(-3.0, 0.0)
        v = rng.normal(size=3) * 3.0
        lo = rng.uniform(-1.0, 0.5, 4)
        hi = lo + rng.uniform(0.0, 2.0, 4) * (rng.random(4) > 0.125)
        ref = solve_box_qp(*wls_problem(b_mat, w, b_reg, v), lo, hi)
        assert np.max(np.abs(solve_wls(b_mat, w, b_reg, v, lo, hi).u - ref.u)) < 1e-10
        assert np.max(np.abs(warm.solve_wls(b_mat, w, b_reg, v, lo, hi).u - ref.u)) < 1e-10


@pytest.mark.parametrize('bad', [
    dict(b_mat=np.full((3, 4), np.nan)), dict(w=np.array([1.0, -1.0, 1.0])), dict(b_reg=0.0),
    dict(v=np.zeros(2)), dict(lo=np.ones(4)), dict(b_mat=np.ones((3, 3))),
])
def test_solve_wls_bad_input_raises(bad):
    args = dict(b_mat=np.ones((3, 4)), w=np.ones(3), b_reg=0.01, v=np.zeros(3), lo=np.zeros(4),
                hi=np.full(4, 0.5))
    args.update(bad)
    with pytest.raises(ValueError):
        solve_wls(**args)


def test_unconstrained_and_fixed_cases():
    h = np.diag([2.0, 4.0, 1.0, 1.0])
    f = np.array([-2.0, -4.0, 1.0, 0.0])
    res = solve_box_qp(h, f, [-10.0] * 4, [10.0] * 4)
    assert np.allclose(res.u, [1.0, 1.0, -1.0, 0.0]) and res.active == (0, 0, 0, 0)
    res = solve_box_qp(h, f, [0.0, 0.0, 0.0, 0.5], [0.5, 2.0, 1.0, 0.5])
    assert np.allclose(res.u, [0.5, 1.0, 0.0, 0.5])
    res = solve_box_qp(h, f, [-math.inf] * 4, [math.inf] * 4)
    assert np.allclose(res.u, [1.0, 1.0, -1.0, 0.0])


@pytest.mark.parametrize('bad', [
    dict(h=np.full((4, 4), np.nan)),
    dict(f=np.array([0.0, np.inf, 0.0, 0.0])),
    dict(lo=np.array([1.0, 0.0, 0.0, 0.0])),           # above hi
    dict(lo=np.array([np.nan, 0.0, 0.0, 0.0])),
    dict(h=np.eye(3)),
    dict(h=-np.eye(4)),                                 # not positive definite
    dict(f=np.zeros(3)),
])
def test_bad_input_raises(bad):
    args = dict(h=np.eye(4), f=np.zeros(4), lo=np.zeros(4), hi=np.full(4, 0.5))
    args.update(bad)
    with pytest.raises(ValueError):
        solve_box_qp(args['h'], args['f'], args['lo'], args['hi'])


def test_wls_problem_rejects_non_positive_b():
    with pytest.raises(ValueError):
        wls_problem(np.ones((3, 4)), np.ones(3), 0.0, np.zeros(3))


_finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(b_flat=st.lists(_finite, min_size=12, max_size=12),
       q=st.lists(st.floats(0.0, 1e2), min_size=3, max_size=3),
       b_reg=st.floats(1e-6, 1e2), v=st.lists(_finite, min_size=3, max_size=3),
       lo=st.lists(st.floats(-1e2, 1e2), min_size=4, max_size=4),
       width=st.lists(st.one_of(st.just(0.0), st.floats(0.0, 1e2)), min_size=4, max_size=4),
       active=st.one_of(st.none(), st.lists(st.sampled_from((-1, 0, 1)), min_size=4,
                                            max_size=4)))
def test_fuzz(b_flat, q, b_reg, v, lo, width, active):
    h, f = wls_problem(np.reshape(b_flat, (3, 4)), q, b_reg, v)
    lo = np.array(lo)
    hi = lo + np.array(width)
    res = solve_box_qp(h, f, lo, hi, active=active)
    u = res.u
    assert np.all(np.isfinite(u))
    assert np.all(u >= lo) and np.all(u <= hi)
    scale = 1.0 + np.max(np.abs(f)) + np.max(np.abs(h)) * np.max(np.abs(u))
    assert kkt_violation(h, f, lo, hi, u) <= 1e-9 * scale
