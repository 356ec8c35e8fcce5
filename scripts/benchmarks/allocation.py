"""Part allocation: the onboard OSQP allocation against the exact oracle (fourwia_eval.active_set).

* closed loop: the allocation problems of one closed-loop j-turn (benchmarks.loop; each cycle's
  demand, effectiveness with the gains used, bounds and axis weights, from its ControlOutput)
  re-solved by a fresh ControlAllocator.allocate (OSQP, set up once and warm-started: onboard),
  its OSQP solve alone (fourwia_ftc.allocation.BoxQPSolver on the same QP), and the oracle
  warm- and cold-started; the largest |u| differences to the oracle; the oracle against OSQP at
  eps 1e-9 + polish, set up per problem (a reference independent of both); the oracle's KKT
  residual;
* random: 10,000 feasible problems of fourwia_eval.active_set.random_case (seed 8): the oracle
  cold, the onboard OSQP solve, the 3^4 enumeration (first 300 / 1,000), the same differences.

Times are the best of 3 passes per problem on the closed-loop sequence (warm starts kept in
order), one pass on the random set.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any, Callable

from . import inprocess, loop
from .common import dig, quiet_stdout, say, stats_us

RANDOM_CASES = 10_000
REFERENCE_SETTINGS = dict(verbose=False, polishing=True, warm_starting=False, eps_abs=1e-9,
                          eps_rel=1e-9, max_iter=200_000)


def osqp_reference(h, f, lo, hi):
    """OSQP set up for this one problem at eps 1e-9 with polish: (u clipped, iterations,
    status). The halves (0.5 h, 0.5 f) go in: same minimiser, OSQP's 0.5 x'Px + q'x."""
    import numpy as np
    import osqp
    from scipy import sparse

    solver = osqp.OSQP()
    solver.setup(sparse.csc_matrix(np.triu(h)), f, sparse.identity(len(f), format='csc'), lo,
                 hi, **REFERENCE_SETTINGS)
    res = solver.solve(raise_error=False)
    x = res.x if res.x is not None else np.full(len(f), np.nan)
    return np.minimum(np.maximum(x, lo), hi), int(res.info.iter), str(res.info.status)


def timed(fn: Callable, items: list, reps: int = 3) -> tuple[list, list]:
    """Per-item minimum time over reps passes (in order), and the answers of the last pass."""
    pc = time.perf_counter
    best = [math.inf] * len(items)
    answers: list = []
    for _ in range(reps):
        answers = []
        for i, it in enumerate(items):
            t0 = pc()
            a = fn(*it)
            dt = pc() - t0
            if dt < best[i]:
                best[i] = dt
            answers.append(a)
    return best, answers


def maxdiff(a, b) -> float:
    import numpy as np

    return float(max(np.max(np.abs(np.asarray(x) - np.asarray(y))) for x, y in zip(a, b)))


def closed_loop_problems(rec: loop.LoopRecord, allocator: Any) -> list[tuple]:
    """(v, b_mat, u_lo, u_hi, weights) of each solved cycle, rebuilt from its ControlOutput."""
    out = []
    for (sample, _v_des, _delta, _diag), o in zip(rec.inputs, rec.outputs):
        if o.fallback is not None or o.status == 'open-loop':
            continue
        b_mat = allocator.effectiveness_matrix(float(sample.delta_rad), o.gains_used)
        out.append((o.v, b_mat, o.u_lo, o.u_hi, o.axis_weights))
    return out


def oracle_problem(allocator: Any, b_mat, result: Any, u_lo, u_hi) -> tuple:
    """The box QP (0.5 u'Hu + f'u, halves of eq. 46 expanded) that allocate solved for this
    result, in the allocator's normalised units: B and the clipped demand (result.v_used)
    scaled by axis_scale / g0 (fourwia_ftc.allocation module doc), result.weights, b."""
    import numpy as np

    from fourwia_eval.active_set import wls_problem

    tn = allocator.axis_scale / allocator.g0
    h, f = wls_problem(tn[:, None] * b_mat, result.weights, allocator.b, tn * result.v_used)
    return 0.5 * h, 0.5 * f, np.asarray(u_lo, dtype=float), np.maximum(u_hi, u_lo)


def run(quick: bool, results: dict[str, Any]) -> dict[str, Any]:
    import numpy as np

    from fourwia_eval.active_set import (
        ActiveSetSolver,
        kkt_violation,
        random_case,
        solve_box_qp,
        solve_box_qp_enumerate,
    )
    from fourwia_ftc.allocation import BoxQPSolver, ControlAllocator, upper_triangle

    rec = loop.recorded(inprocess.duration(quick))
    cfg = rec.config
    problems = closed_loop_problems(rec, ControlAllocator(rec.params, cfg))
    say(f'allocation: {len(problems)} closed-loop problems x 3 passes per solver')
    used = ControlAllocator(rec.params, cfg)
    t_used, r_used = timed(lambda v, b, lo, hi, w: used.allocate(v, b, lo, hi, weights=w),
                           problems)
    qps = [oracle_problem(used, p[1], r, p[2], p[3]) for p, r in zip(problems, r_used)]
    solo = BoxQPSolver(cfg)
    t_solo, r_solo = timed(lambda h, f, lo, hi: solo.solve(upper_triangle(h), f, lo, hi), qps)
    warm = ActiveSetSolver()
    t_warm, r_warm = timed(warm.solve, qps)
    t_cold, r_cold = timed(lambda h, f, lo, hi: solve_box_qp(h, f, lo, hi), qps)
    exact = [r.u for r in r_cold]
    with quiet_stdout():
        ref = [osqp_reference(*q) for q in qps]
    iters_warm = [r.iterations for r in r_warm]

    def clipped(answers, items):
        return [np.minimum(np.maximum(a[2], q[2]), q[3]) for a, q in zip(answers, items)]

    out: dict[str, Any] = {'closed_loop_problems': len(qps),
                           'osqp_as_used_settings': dict(solo.settings),
                           'osqp_reference_settings': REFERENCE_SETTINGS}
    out['closed_loop'] = {
        'allocate_as_used_us': stats_us(t_used),
        'allocate_solver_as_used': 'osqp',
        'allocate_with_osqp_us': stats_us(t_used),         # the same figure: allocate is OSQP
        'osqp_as_configured_us': stats_us(t_solo),
        'active_set_warm_us': stats_us(t_warm),
        'active_set_cold_us': stats_us(t_cold),
        'osqp_as_configured_iterations_mean': statistics.fmean(r[1] for r in r_solo),
        'allocate_iterations_mean': statistics.fmean(r.iterations for r in r_used),
        'allocate_fallbacks': sum(r.fallback is not None for r in r_used),
        'osqp_reference_not_solved': sum(r[2] != 'solved' for r in ref),
        'active_set_warm_solves_mean': statistics.fmean(iters_warm),
        'active_set_warm_solves_max': max(iters_warm),
        'max_diff_allocate_vs_active_set': maxdiff([r.u for r in r_used], exact),
        'max_diff_allocate_osqp_vs_active_set': maxdiff([r.u for r in r_used], exact),
        'osqp_as_configured_not_solved': sum(isinstance(r, str) or r[0] != 1 for r in r_solo),
        'max_diff_osqp_as_configured_vs_active_set': maxdiff(clipped(r_solo, qps), exact),
        'max_diff_active_set_vs_osqp_reference': maxdiff(exact, [r[0] for r in ref]),
        'max_diff_warm_vs_cold_active_set': maxdiff([r.u for r in r_warm], exact),
        'active_set_max_kkt_residual': max(kkt_violation(*q, u) for q, u in zip(qps, exact)),
    }
    say(f'allocation: {RANDOM_CASES} random feasible problems, oracle vs onboard OSQP')
    rng = np.random.default_rng(8)
    cases = []
    for _ in range(RANDOM_CASES):
        h, f, lo, hi = random_case(rng)
        cases.append((0.5 * h, 0.5 * f, lo, hi))      # the halves, as the allocator hands OSQP
    t_as, r_as = timed(lambda h, f, lo, hi: solve_box_qp(h, f, lo, hi), cases, reps=1)
    onboard = BoxQPSolver(cfg)
    t_ob, r_ob = timed(lambda h, f, lo, hi: onboard.solve(upper_triangle(h), f, lo, hi), cases,
                       reps=1)
    with quiet_stdout():
        r_ref = [osqp_reference(*c) for c in cases]
    ex = [r.u for r in r_as]
    ok = [k for k, r in enumerate(r_ref) if r[2] == 'solved']
    n_enum = 300 if quick else 1000
    t_en, r_en = timed(lambda h, f, lo, hi: solve_box_qp_enumerate(h, f, lo, hi),
                       cases[:n_enum], reps=1)
    out['random'] = {
        'cases': RANDOM_CASES,
        'active_set_cold_us': stats_us(t_as),
        'osqp_as_configured_us': stats_us(t_ob),
        'enumeration_us': stats_us(t_en),
        'enumeration_cases': n_enum,
        'max_diff_active_set_vs_osqp_reference': maxdiff([ex[k] for k in ok],
                                                         [r_ref[k][0] for k in ok]),
        'max_diff_active_set_vs_osqp_reference_all': maxdiff(ex, [r[0] for r in r_ref]),
        'osqp_reference_not_solved': len(cases) - len(ok),
        'osqp_as_configured_not_solved': sum(isinstance(r, str) or r[0] != 1 for r in r_ob),
        'max_diff_osqp_as_configured_vs_active_set': maxdiff(clipped(r_ob, cases), ex),
        'max_diff_enumeration_vs_active_set': maxdiff([r.u for r in r_en], ex[:n_enum]),
        'active_set_max_kkt_residual': max(kkt_violation(*c, u) for c, u in zip(cases, ex)),
    }
    cl, rd = out['closed_loop'], out['random']
    say(f'   allocate p50 {cl["allocate_as_used_us"]["p50"]:.1f} us; max |u - oracle| closed '
        f'loop {cl["max_diff_allocate_vs_active_set"]:.1e}, random '
        f'{rd["max_diff_osqp_as_configured_vs_active_set"]:.1e}')
    return out


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    cl, rd = fig.get('closed_loop', {}), fig.get('random', {})
    allocate_p50 = dig(cl, 'allocate_as_used_us', 'p50')
    return {'allocation_us_p50': allocate_p50,
            'allocation_solver': cl.get('allocate_solver_as_used'),
            'allocation_osqp_allocate_us_p50': allocate_p50,
            'allocation_osqp_us_p50': dig(cl, 'osqp_as_configured_us', 'p50'),
            'allocation_active_set_us_p50': dig(cl, 'active_set_warm_us', 'p50'),
            'allocation_max_diff_random': dig(rd, 'max_diff_active_set_vs_osqp_reference'),
            'allocation_max_diff_onboard_vs_oracle_random':
                dig(rd, 'max_diff_osqp_as_configured_vs_active_set'),
            'allocation_max_diff_onboard_vs_oracle_closed_loop':
                dig(cl, 'max_diff_allocate_vs_active_set')}


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    cl, rd = fig['closed_loop'], fig['random']
    base = cl['allocate_as_used_us']['p50']
    n = fig['closed_loop_problems']
    d_loop = cl['max_diff_allocate_vs_active_set']
    d_rand = rd['max_diff_osqp_as_configured_vs_active_set']
    out = []
    for key, name in (('allocate_as_used_us', 'ControlAllocator.allocate as used (OSQP)'),
                      ('osqp_as_configured_us', 'OSQP solve alone, as configured'),
                      ('active_set_warm_us', 'oracle active-set, warm start'),
                      ('active_set_cold_us', 'oracle active-set, cold start')):
        st = cl[key]
        out.append((f'allocation: {name}, us p50 / p99 ({n} closed-loop problems)',
                    f'{st["p50"]:.1f} / {st["p99"]:.1f}', f'allocate {base:.1f}',
                    f'{st["p50"] / base:.2f}'))
    out += [
        (f'allocation, {rd["cases"]} random feasible cases, us p50: oracle cold / onboard OSQP',
         f'{rd["active_set_cold_us"]["p50"]:.1f} / {rd["osqp_as_configured_us"]["p50"]:.1f}',
         f'enumeration of 3^4 patterns {rd["enumeration_us"]["p50"]:.0f}', ''),
        ('max abs u difference, onboard OSQP vs oracle: closed loop (allocate) / random',
         f'{d_loop:.2e} / {d_rand:.2e}', 'target 1e-4', f'{max(d_loop, d_rand) / 1e-4:.2f}'),
        (f'max abs u difference over {rd["cases"]} random cases: oracle vs OSQP eps 1e-9 + '
         f'polish ({rd["osqp_reference_not_solved"]} not solved by OSQP)',
         f'{rd["max_diff_active_set_vs_osqp_reference"]:.2e}', '', ''),
        ('oracle KKT residual, max (closed loop / random)',
         f'{cl["active_set_max_kkt_residual"]:.1e} / {rd["active_set_max_kkt_residual"]:.1e}',
         '', ''),
    ]
    return out
