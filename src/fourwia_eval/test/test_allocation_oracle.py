"""The onboard allocation QP solver (OSQP as configured) against the exact active-set oracle.

The issue's acceptance figure: within 1e-4 (max |u| difference) on the 10,000-case random set
(active_set.random_case) and on the QPs the controller builds in closed loop.
"""

import numpy as np

from fourwia_eval.active_set import random_case, solve_box_qp
from fourwia_eval.closed_loop import run_scenario
from fourwia_ftc.allocation import BoxQPSolver, upper_triangle
from fourwia_ftc.config import load_controller_config

N_CASES = 10_000
TOL = 1e-4


def _max_diff(solver: BoxQPSolver, cases) -> float:
    worst = 0.0
    for h, f, lo, hi in cases:
        got = solver.solve(upper_triangle(h), f, lo, hi)
        assert not isinstance(got, str), got
        status, _, x = got
        assert status in (1, 2), status         # solved (inaccurate): accepted onboard
        x = np.clip(x, lo, hi)
        worst = max(worst, float(np.max(np.abs(x - solve_box_qp(h, f, lo, hi).u))))
    return worst


def test_osqp_as_configured_matches_oracle_on_10000_random_cases(record_property):
    rng = np.random.default_rng(20261212)
    cases = [random_case(rng) for _ in range(N_CASES)]
    cfg = load_controller_config()
    warm = _max_diff(BoxQPSolver(cfg), cases)                     # as onboard: set up once
    cold = _max_diff(BoxQPSolver(cfg, setup_once=False), cases[:2000])
    print(f'\nOSQP vs active-set oracle, max |du|: warm {warm:.2e} ({N_CASES} cases), '
          f'cold {cold:.2e} (2000 cases)')
    record_property('max_abs_diff_warm', warm)
    record_property('max_abs_diff_cold', cold)
    assert warm < TOL and cold < TOL


def test_osqp_matches_oracle_on_closed_loop_problems(monkeypatch):
    """Every QP of a faulted j-turn and lane-change (ftc and no-reconfig), solved by both."""
    seen = []
    original = BoxQPSolver.solve

    def recording(self, px, lin, lo, hi):
        got = original(self, px, lin, lo, hi)
        seen.append((px.copy(), lin.copy(), lo.copy(), hi.copy(), got))
        return got
    monkeypatch.setattr(BoxQPSolver, 'solve', recording)
    for scenario, mode in (('j-turn', 'ftc'), ('lane-change', 'ftc'), ('j-turn', 'no-reconfig')):
        _, summary = run_scenario(scenario, mode, duration_s=4.0, reference_path=None)
        assert summary['performance']['fallbacks'] == 0
    assert len(seen) >= 2400
    rows = np.array([0, 0, 1, 0, 1, 2, 0, 1, 2, 3])
    cols = np.array([0, 1, 1, 2, 2, 2, 3, 3, 3, 3])
    worst = 0.0
    n_active = 0
    for px, lin, lo, hi, (status, _, x) in seen:
        assert status == 1
        h = np.zeros((4, 4))
        h[rows, cols] = px
        h[cols, rows] = px
        exact = solve_box_qp(h, lin, lo, hi)
        n_active += int(np.any(exact.active))
        worst = max(worst, float(np.max(np.abs(np.clip(x, lo, hi) - exact.u))))
    print(f'\n{len(seen)} closed-loop QPs ({n_active} with an active bound): '
          f'max |u_osqp - u_exact| {worst:.2e}')
    assert n_active > 100          # the set exercises the bounds, not only interior optima
    assert worst < TOL
